"""Tabular Q-learning with two sources of advice (the paper's Algorithm 1), read top to bottom.

This is the reference learner: it drives any Gymnasium environment of ours (grid or physics)
one step at a time, and any advice channel (a table, a live person). `learning.kernel` runs
the same algorithm compiled on the transition table; both call the step pieces of
`learning.algorithm`, and tests hold the two to identical results on identical draws.

Per step: pick a_t epsilon-greedily (random tie-breaking); with probability L_a the trainer's
advice replaces it; take a_t; with probability L_rho the trainer's evaluation replaces the
reward; update Q with the executed action and the delivered reward.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from dronecoach.channels import AdviceChannel
from dronecoach.core import draws
from dronecoach.core.actions import ACTION_NAMES, EVALUATION_NAMES, OUTCOME_NAMES, Outcome
from dronecoach.core.rewards import ShapingRewards
from dronecoach.learning.algorithm import choose_action, record, update
from dronecoach.learning.trainer import Advice, Trainer

OUTCOME_BY_NAME = {name: i for i, name in enumerate(OUTCOME_NAMES)}
N_ACTIONS, N_EVALUATIONS = len(ACTION_NAMES), len(EVALUATION_NAMES)


@dataclass(frozen=True)
class QLearningConfig:
    """Hyper-parameters of the paper (Section "Experimental Setup")."""

    alpha: float = 0.1
    gamma: float = 0.95
    epsilon: float = 0.1
    q_init: float = 0.0


# Confusion matrices: intended advice (rows) x delivered advice, last column "nothing arrived".
ACTION_CONFUSION = (N_ACTIONS, N_ACTIONS + 1)
EVALUATION_CONFUSION = (N_EVALUATIONS, N_EVALUATIONS + 1)


def _action_confusion() -> np.ndarray:
    return np.zeros(ACTION_CONFUSION, np.int64)


def _evaluation_confusion() -> np.ndarray:
    return np.zeros(EVALUATION_CONFUSION, np.int64)


@dataclass
class EpisodeStats:
    """What one episode did; advice counts are per kind (ps: actions, rs: evaluations).

    The confusion matrices count intended (rows) against delivered advice (columns; the last
    column: nothing arrived).
    """

    env_return: float = 0.0
    received_return: float = 0.0
    steps: int = 0
    collisions: int = 0
    reached: bool = False
    action_advice_intended: int = 0
    action_advice_delivered: int = 0
    action_advice_different: int = 0
    reward_advice_intended: int = 0
    reward_advice_delivered: int = 0
    reward_advice_different: int = 0
    action_confusion: np.ndarray = field(default_factory=_action_confusion)
    evaluation_confusion: np.ndarray = field(default_factory=_evaluation_confusion)

    @classmethod
    def from_record(
        cls,
        scalars: Sequence[float],
        actions: np.ndarray | None = None,
        evaluations: np.ndarray | None = None,
    ) -> EpisodeStats:
        """Build from the scalar fields in `STATS` order (a learner's stats vector or a stored
        row) and, if known, the two confusion matrices (they follow the scalars)."""
        if isinstance(scalars, np.ndarray):
            scalars = scalars.tolist()
        values = [cast(v) for cast, v in zip(_CASTS, scalars, strict=True)]
        if actions is None:
            return cls(*values)
        return cls(*values, actions, evaluations)


# The scalar fields of EpisodeStats, as slots of the stats vector both learners fill.
STATS: tuple[str, ...] = tuple(
    f.name for f in fields(EpisodeStats) if not f.name.endswith("_confusion")
)
RETURN, RECEIVED, STEPS, COLLISIONS, REACHED = (
    STATS.index(n) for n in ("env_return", "received_return", "steps", "collisions", "reached")
)
PS_ADVICE, RS_ADVICE = STATS.index("action_advice_intended"), STATS.index("reward_advice_intended")
_CASTS = tuple(
    {"float": float, "int": int, "bool": bool}[f.type]
    for f in fields(EpisodeStats)
    if f.name in STATS
)


def _received(advice: Advice | None) -> int:
    return draws.NOTHING if advice is None or advice.delivered is None else advice.delivered


def run_episode(
    env,
    q: np.ndarray,
    rng: np.random.Generator,
    max_steps: int,
    config: QLearningConfig,
    trainer: Trainer | None = None,
    channel: AdviceChannel | None = None,
    policy_shaping: float = 0.0,
    reward_shaping: float = 0.0,
    shaping: ShapingRewards | None = None,
) -> EpisodeStats:
    """One episode of Algorithm 1 on `env`, updating q in place; draws come from rng."""
    shaping_values = (shaping or ShapingRewards()).by_class()
    stats = np.zeros(len(STATS))
    act_conf, eval_conf = _action_confusion(), _evaluation_confusion()
    s, _ = env.reset()
    for t in range(max_steps):
        row = draws.step_draws(rng)
        a = choose_action(q, s, row, config.epsilon)
        if trainer is not None:
            advice = trainer.advise_action(s, row, policy_shaping, channel)
            if advice is not None:
                record(stats, PS_ADVICE, act_conf, advice.intended, _received(advice))
                if advice.delivered is not None:
                    a = advice.delivered
        s2, r, terminated, truncated, info = env.step(a)
        outcome = OUTCOME_BY_NAME[info["outcome"]]
        stats[RETURN] += r
        stats[COLLISIONS] += outcome == Outcome.COLLISION
        if trainer is not None:
            advice = trainer.advise_evaluation(s, a, outcome, row, reward_shaping, channel)
            if advice is not None:
                record(stats, RS_ADVICE, eval_conf, advice.intended, _received(advice))
                if advice.delivered is not None:
                    r = shaping_values[advice.delivered]
        stats[RECEIVED] += r
        update(q, s, a, r, s2, terminated, config.alpha, config.gamma)
        s = s2
        stats[STEPS] = t + 1
        if terminated:
            stats[REACHED] = 1
            break
        if truncated:
            break
    return EpisodeStats.from_record(stats, act_conf, eval_conf)
