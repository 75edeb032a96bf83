"""Tabular Q-learning with two sources of advice (the paper's Algorithm 1), read top to bottom.

This is the reference learner: it drives any Gymnasium environment of ours (grid or physics)
one step at a time. `dronecoach.learning.kernel` runs the same algorithm compiled, many agents at once,
on the transition table; tests hold the two to identical results on identical draws.

Per step: pick a_t epsilon-greedily (random tie-breaking); with probability L_a the trainer's
advice replaces it; take a_t; with probability L_rho the trainer's evaluation replaces the
reward; update Q with the executed action and the delivered reward.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dronecoach.channels import AdviceChannel
from dronecoach.core import draws
from dronecoach.core.actions import OUTCOME_NAMES, Outcome
from dronecoach.core.rewards import ShapingRewards
from dronecoach.learning.trainer import Trainer, greedy

OUTCOME_BY_NAME = {name: i for i, name in enumerate(OUTCOME_NAMES)}


@dataclass(frozen=True)
class QLearningConfig:
    """Hyper-parameters of the paper (Section "Experimental Setup")."""

    alpha: float = 0.1
    gamma: float = 0.95
    epsilon: float = 0.1
    q_init: float = 0.0


@dataclass
class EpisodeStats:
    """What one episode did; advice counts are per kind (ps: actions, rs: evaluations)."""

    env_return: float = 0.0
    received_return: float = 0.0
    steps: int = 0
    collisions: int = 0
    reached: bool = False
    ps_intended: int = 0
    ps_delivered: int = 0
    ps_different: int = 0
    rs_intended: int = 0
    rs_delivered: int = 0
    rs_different: int = 0
    action_confusion: np.ndarray = field(default_factory=lambda: np.zeros((9, 10), np.int64))
    evaluation_confusion: np.ndarray = field(default_factory=lambda: np.zeros((4, 5), np.int64))


def select_action(q_row: np.ndarray, u: np.ndarray, epsilon: float) -> int:
    """Epsilon-greedy with random tie-breaking, reading the step's draw row."""
    if u[draws.EXPLORE] < epsilon:
        return draws.pick(u[draws.RANDOM_ACTION], len(q_row))
    return greedy(q_row, u[draws.TIE_BREAK])


def run_episode(
    env,
    q: np.ndarray,
    rng: np.random.Generator,
    max_steps: int,
    config: QLearningConfig,
    trainer: Trainer | None = None,
    channel: AdviceChannel | None = None,
    l_a: float = 0.0,
    l_rho: float = 0.0,
    shaping: ShapingRewards | None = None,
) -> EpisodeStats:
    """One episode of Algorithm 1 on `env`, updating q in place; draws come from rng."""
    shaping_values = (shaping or ShapingRewards()).by_class()
    stats = EpisodeStats()
    s, _ = env.reset()
    for t in range(max_steps):
        row = draws.step_draws(rng)
        a = select_action(q[s], row, config.epsilon)
        if trainer is not None:
            advice = trainer.advise_action(s, row, l_a, channel)
            if advice is not None:
                stats.ps_intended += 1
                got = advice.delivered
                stats.action_confusion[advice.intended, 9 if got is None else got] += 1
                if got is not None:
                    stats.ps_delivered += 1
                    stats.ps_different += got != advice.intended
                    a = got
        s2, r, terminated, truncated, info = env.step(a)
        outcome = OUTCOME_BY_NAME[info["outcome"]]
        stats.env_return += r
        stats.collisions += outcome == Outcome.COLLISION
        if trainer is not None:
            advice = trainer.advise_evaluation(s, a, outcome, row, l_rho, channel)
            if advice is not None:
                stats.rs_intended += 1
                got = advice.delivered
                stats.evaluation_confusion[advice.intended, 4 if got is None else got] += 1
                if got is not None:
                    stats.rs_delivered += 1
                    stats.rs_different += got != advice.intended
                    r = shaping_values[got]
        stats.received_return += r
        target = r if terminated else r + config.gamma * q[s2].max()
        q[s, a] += config.alpha * (target - q[s, a])
        s = s2
        stats.steps = t + 1
        if terminated:
            stats.reached = True
            break
        if truncated:
            break
    return stats
