"""The fast engine: Algorithm 1 compiled with Numba, over the transition table.

Same algorithm, same draw layout (`dronecoach.core.draws`) and same channel semantics as the
reference loop in `dronecoach.learning.qlearning`; the table (`dronecoach.core.transitions`) replaces the
Gymnasium environment. One call runs one episode of one agent; `run_agent` loops over episodes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cache

import numpy as np
from numba import njit

from dronecoach.channels import ChannelTable
from dronecoach.core.draws import N_DRAWS
from dronecoach.core.rewards import ShapingRewards
from dronecoach.core.transitions import TransitionTable
from dronecoach.learning.qlearning import EpisodeStats, QLearningConfig
from dronecoach.learning.trainer import GREEDY_TOL, JUDGES, Trainer

# Slots of the per-episode statistics vector.
RET, RECV, STEPS, COLL, REACHED, PS_I, PS_D, PS_X, RS_I, RS_D, RS_X = range(11)
N_STATS = 11


@njit(cache=True, inline="always")
def _pick(u, n):
    k = int(u * n)
    return n - 1 if k >= n else k


@njit(cache=True)
def _greedy(q, s, u):
    n = q.shape[1]
    best = q[s, 0]
    for a in range(1, n):
        if q[s, a] > best:
            best = q[s, a]
    ties = 0
    for a in range(n):
        if q[s, a] >= best - GREEDY_TOL:
            ties += 1
    k = _pick(u, ties)
    for a in range(n):
        if q[s, a] >= best - GREEDY_TOL:
            if k == 0:
                return a
            k -= 1
    return n - 1


@njit(cache=True)
def _other(u, n, excluded):
    k = _pick(u, n - 1)
    return k if k < excluded else k + 1


@njit(cache=True)
def _judge(trainer_q, s, a, outcome, judge):
    if judge == 0 or outcome == 3:
        return outcome
    n = trainer_q.shape[1]
    best = trainer_q[s, 0]
    total = 0.0
    for b in range(n):
        best = max(best, trainer_q[s, b])
        total += trainer_q[s, b]
    if trainer_q[s, a] >= best - GREEDY_TOL:
        return 2
    return 1 if trainer_q[s, a] >= total / n else 0


@njit(cache=True)
def episode(
    q, next_state, reward, outcome, terminal, start, rng, max_steps,
    alpha, gamma, epsilon, l_a, l_rho, availability, accuracy,
    trainer_q, judge, shaping, act_tab, act_cnt, eval_tab, eval_cnt,
    stats, act_conf, eval_conf, e,
):  # fmt: skip
    """Episode e; q, stats[e] and the confusion counts [e] are updated in place."""
    n_actions = q.shape[1]
    n_classes = eval_cnt.shape[0]
    advised = l_a > 0.0 or l_rho > 0.0
    s = start
    row = np.empty(N_DRAWS)
    for t in range(max_steps):
        for k in range(N_DRAWS):
            row[k] = rng.random()
        if row[0] < epsilon:
            a = _pick(row[1], n_actions)
        else:
            a = _greedy(q, s, row[2])
        if advised and row[3] < l_a and row[4] < availability:
            intended = _greedy(trainer_q, s, row[13])
            if row[5] >= accuracy:
                intended = _other(row[6], n_actions, intended)
            got = act_tab[intended, _pick(row[7], act_cnt[intended])]
            stats[e, PS_I] += 1
            if got < 0:
                act_conf[e, intended, n_actions] += 1
            else:
                act_conf[e, intended, got] += 1
                stats[e, PS_D] += 1
                if got != intended:
                    stats[e, PS_X] += 1
                a = got
        s2 = next_state[s, a]
        r = reward[s, a]
        o = outcome[s, a]
        stats[e, RET] += r
        if o == 0:
            stats[e, COLL] += 1
        if advised and row[8] < l_rho and row[9] < availability:
            intended = _judge(trainer_q, s, a, o, judge)
            if row[10] >= accuracy:
                intended = _other(row[11], n_classes, intended)
            got = eval_tab[intended, _pick(row[12], eval_cnt[intended])]
            stats[e, RS_I] += 1
            if got < 0:
                eval_conf[e, intended, n_classes] += 1
            else:
                eval_conf[e, intended, got] += 1
                stats[e, RS_D] += 1
                if got != intended:
                    stats[e, RS_X] += 1
                r = shaping[got]
        stats[e, RECV] += r
        done = terminal[s2]
        if done:
            target = r
        else:
            best = q[s2, 0]
            for b in range(1, n_actions):
                best = max(best, q[s2, b])
            target = r + gamma * best
        q[s, a] += alpha * (target - q[s, a])
        s = s2
        stats[e, STEPS] = t + 1
        if done:
            stats[e, REACHED] = 1
            break


@njit(cache=True)
def run_episodes(
    q, next_state, reward, outcome, terminal, start, rng, max_steps,
    alpha, gamma, epsilon, l_a, l_rho, availability, accuracy,
    trainer_q, judge, shaping, act_tab, act_cnt, eval_tab, eval_cnt,
    stats, act_conf, eval_conf,
):  # fmt: skip
    """All episodes of one agent in one compiled call (a call costs ~12 us to dispatch)."""
    for e in range(stats.shape[0]):
        episode(
            q, next_state, reward, outcome, terminal, start, rng, max_steps,
            alpha, gamma, epsilon, l_a, l_rho, availability, accuracy,
            trainer_q, judge, shaping, act_tab, act_cnt, eval_tab, eval_cnt,
            stats, act_conf, eval_conf, e,
        )  # fmt: skip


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
    l_a: float = 0.0,
    l_rho: float = 0.0,
    shaping: ShapingRewards | None = None,
) -> AgentRun:
    """Train one agent for `episodes` episodes; every step draws from `rng` (see core.draws)."""
    if (l_a > 0 or l_rho > 0) and (trainer is None or channel is None):
        raise ValueError("advice needs a trainer and a channel table")
    q = np.full((table.n_states, table.n_actions), config.q_init, dtype=np.float64)
    trainer_q = trainer.q if trainer is not None else q
    judge = JUDGES.index(trainer.judge) if trainer is not None else 0
    availability = trainer.availability if trainer is not None else 1.0
    accuracy = trainer.accuracy if trainer is not None else 1.0
    tab = channel or _IDENTITY
    shaping_values = np.array((shaping or ShapingRewards()).by_class(), dtype=np.float64)
    stats = np.zeros((episodes, N_STATS))
    act_conf = np.zeros((episodes, 9, 10), np.int64)
    eval_conf = np.zeros((episodes, 4, 5), np.int64)
    t0 = time.perf_counter()
    run_episodes(
        q, table.next_state, table.reward, table.outcome, table.terminal,
        table.start_state, rng, max_steps, config.alpha, config.gamma, config.epsilon, l_a, l_rho,
        availability, accuracy, trainer_q, judge, shaping_values,
        tab.actions, tab.action_counts, tab.evaluations, tab.evaluation_counts,
        stats, act_conf, eval_conf,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    # One call runs every episode: split its wall time over episodes by their steps.
    walls = list(wall * stats[:, STEPS] / max(stats[:, STEPS].sum(), 1))
    out = [
        EpisodeStats(
            env_return=float(st[RET]),
            received_return=float(st[RECV]),
            steps=int(st[STEPS]),
            collisions=int(st[COLL]),
            reached=bool(st[REACHED]),
            ps_intended=int(st[PS_I]),
            ps_delivered=int(st[PS_D]),
            ps_different=int(st[PS_X]),
            rs_intended=int(st[RS_I]),
            rs_delivered=int(st[RS_D]),
            rs_different=int(st[RS_X]),
            action_confusion=act_conf[e],
            evaluation_confusion=eval_conf[e],
        )
        for e, st in enumerate(stats)
    ]
    return AgentRun(out, walls, q)


@cache
def warm_up() -> None:
    """Compile (or load from Numba's cache) the episode kernel, so timings exclude it."""
    from dronecoach.core.grid import GridMap
    from dronecoach.core.transitions import build_table

    tiny = build_table(GridMap(2, 1, (0, 0), (1, 0)))
    run_agent(tiny, np.random.default_rng(0), 1, 1, QLearningConfig())


def _identity_table() -> ChannelTable:
    from dronecoach.channels import DirectChannel

    return DirectChannel().table()


_IDENTITY = _identity_table()
