"""The fast learner: Algorithm 1 compiled with Numba, over the transition table.

Same step pieces (`learning.algorithm`), same draw layout (`core.draws`) and same channel
semantics as the reference loop in `learning.qlearning`; the table (`core.transitions`)
replaces the Gymnasium environment and a `ChannelTable` the channel object. One compiled call
runs every episode of one agent. Its arguments come in named groups, built once by
`run_agent`: the world, the learner's hyper-parameters, the advice settings, the channel and
the per-episode record.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

import numpy as np
from numba import njit

from dronecoach.channels import ChannelTable, DirectChannel
from dronecoach.channels.table import deliver
from dronecoach.core import draws
from dronecoach.core.actions import Outcome
from dronecoach.core.rewards import ShapingRewards
from dronecoach.core.transitions import TransitionTable
from dronecoach.learning.algorithm import choose_action, garble, greedy, judge, record, speaks
from dronecoach.learning.algorithm import update as q_update
from dronecoach.learning.qlearning import (
    ACTION_CONFUSION,
    COLLISIONS,
    EVALUATION_CONFUSION,
    PS_ADVICE,
    REACHED,
    RECEIVED,
    RETURN,
    RS_ADVICE,
    STATS,
    STEPS,
    EpisodeStats,
    QLearningConfig,
)
from dronecoach.learning.trainer import Trainer

COLLISION = int(Outcome.COLLISION)


class World(NamedTuple):
    next_state: np.ndarray
    reward: np.ndarray
    outcome: np.ndarray
    terminal: np.ndarray
    start: int


class Learner(NamedTuple):
    alpha: float
    gamma: float
    epsilon: float


class Advising(NamedTuple):
    policy_shaping: float  # L_a
    reward_shaping: float  # L_rho
    availability: float
    accuracy: float
    trainer_q: np.ndarray
    judge: int
    shaping: np.ndarray  # reward per evaluative class


class Channel(NamedTuple):
    actions: np.ndarray
    action_counts: np.ndarray
    evaluations: np.ndarray
    evaluation_counts: np.ndarray


class Record(NamedTuple):
    stats: np.ndarray  # (episodes, len(STATS))
    action_confusion: np.ndarray  # (episodes, 9, 10)
    evaluation_confusion: np.ndarray  # (episodes, 4, 5)


@njit(cache=True)
def episode(q, world, learner, advice, channel, out, rng, max_steps, e):
    """Episode e of Algorithm 1; q and out[e] are updated in place."""
    n_actions = q.shape[1]
    n_classes = channel.evaluation_counts.shape[0]
    advised = advice.policy_shaping > 0.0 or advice.reward_shaping > 0.0
    stats = out.stats[e]
    s = world.start
    row = np.empty(draws.N_DRAWS)
    for t in range(max_steps):
        for k in range(draws.N_DRAWS):
            row[k] = rng.random()
        a = choose_action(q, s, row, learner.epsilon)
        if advised and speaks(row, draws.POLICY, advice.policy_shaping, advice.availability):
            meant = greedy(advice.trainer_q, s, row[draws.TRAINER_TIE])
            said = garble(row, draws.POLICY, advice.accuracy, meant, n_actions)
            u = row[draws.POLICY + draws.CHANNEL]
            got = deliver(channel.actions, channel.action_counts, said, u)
            record(stats, PS_ADVICE, out.action_confusion[e], said, got)
            if got != draws.NOTHING:
                a = got
        s2 = world.next_state[s, a]
        r = world.reward[s, a]
        o = world.outcome[s, a]
        stats[RETURN] += r
        if o == COLLISION:
            stats[COLLISIONS] += 1
        if advised and speaks(row, draws.REWARD, advice.reward_shaping, advice.availability):
            meant = judge(advice.trainer_q, s, a, o, advice.judge)
            said = garble(row, draws.REWARD, advice.accuracy, meant, n_classes)
            u = row[draws.REWARD + draws.CHANNEL]
            got = deliver(channel.evaluations, channel.evaluation_counts, said, u)
            record(stats, RS_ADVICE, out.evaluation_confusion[e], said, got)
            if got != draws.NOTHING:
                r = advice.shaping[got]
        stats[RECEIVED] += r
        done = world.terminal[s2]
        q_update(q, s, a, r, s2, done, learner.alpha, learner.gamma)
        s = s2
        stats[STEPS] = t + 1
        if done:
            stats[REACHED] = 1
            break


@njit(cache=True)
def run_episodes(q, world, learner, advice, channel, out, rng, max_steps):
    """All episodes of one agent in one compiled call (a call costs ~12 us to dispatch)."""
    for e in range(out.stats.shape[0]):
        episode(q, world, learner, advice, channel, out, rng, max_steps, e)


@dataclass
class AgentRun:
    """Everything one agent's training produced."""

    episodes: list[EpisodeStats]
    wall_seconds: list[float]
    q: np.ndarray


def run_agent(
    table: TransitionTable,
    rng: np.random.Generator,
    episodes: int,
    max_steps: int,
    config: QLearningConfig,
    trainer: Trainer | None = None,
    channel: ChannelTable | None = None,
    policy_shaping: float = 0.0,
    reward_shaping: float = 0.0,
    shaping: ShapingRewards | None = None,
) -> AgentRun:
    """Train one agent for `episodes` episodes; every step draws from `rng` (see core.draws)."""
    if (policy_shaping > 0 or reward_shaping > 0) and (trainer is None or channel is None):
        raise ValueError("advice needs a trainer and a channel table")
    q = np.full((table.n_states, table.n_actions), config.q_init, dtype=np.float64)
    world = World(table.next_state, table.reward, table.outcome, table.terminal, table.start_state)
    learner = Learner(config.alpha, config.gamma, config.epsilon)
    shaping_values = np.array((shaping or ShapingRewards()).by_class(), dtype=np.float64)
    if trainer is None:
        advice = Advising(0.0, 0.0, 1.0, 1.0, q, 0, shaping_values)
    else:
        advice = Advising(
            policy_shaping, reward_shaping, trainer.availability, trainer.accuracy, trainer.q, trainer.judge_code,
            shaping_values,
        )  # fmt: skip
    tab = channel or _direct_table()
    wires = Channel(tab.actions, tab.action_counts, tab.evaluations, tab.evaluation_counts)
    out = Record(
        np.zeros((episodes, len(STATS))),
        np.zeros((episodes, *ACTION_CONFUSION), np.int64),
        np.zeros((episodes, *EVALUATION_CONFUSION), np.int64),
    )
    t0 = time.perf_counter()
    run_episodes(q, world, learner, advice, wires, out, rng, max_steps)
    wall = time.perf_counter() - t0
    # One call runs every episode: split its wall time over episodes by their steps.
    steps = out.stats[:, STEPS]
    walls = list(wall * steps / max(steps.sum(), 1))
    result = [
        EpisodeStats.from_record(*parts)
        for parts in zip(out.stats, out.action_confusion, out.evaluation_confusion, strict=True)
    ]
    return AgentRun(result, walls, q)


@cache
def _direct_table() -> ChannelTable:
    return DirectChannel().table()


@cache
def warm_up() -> None:
    """Compile (or load from Numba's cache) the episode kernel, so timings exclude it."""
    from dronecoach.core.grid import GridMap
    from dronecoach.core.transitions import build_table

    tiny = build_table(GridMap(2, 1, (0, 0), (1, 0)))
    run_agent(tiny, np.random.default_rng(0), 1, 1, QLearningConfig())
