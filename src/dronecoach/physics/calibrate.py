"""Calibration: the measured outcome distribution of every (state, action) under a wind level.

For each non-terminal state and action the drone is put where a settled action would leave it
in the state's cell (`ActionFlyer.place_settled`: the level's start offset, clear of walls and
pillars; calm: at rest at the centre, as the agreement sweep), at the state's heading and at an altitude level drawn per rollout (the three levels equally often: altitude is not in the state), the action is flown
with the level's disturbances, and the resulting (next state, outcome) is counted. The counts
become a transition file (`core.transition_file`) that the grid engine samples from.

Every pair has its own random stream, `SeedSequence(seed, spawn_key=(state, action))`, so the
file depends on the seed and the number of rollouts only, never on chunking or worker count.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from dronecoach.core.grid import GridMap
from dronecoach.core.transition_file import save_distribution
from dronecoach.core.transitions import TransitionTable, build_table, classify
from dronecoach.physics.agreement import all_pairs
from dronecoach.physics.disturbance import disturbance_level
from dronecoach.physics.executor import ALTITUDES, ActionFlyer

Pair = tuple[int, int]
PairCounts = dict[Pair, Counter]  # (state, action) -> Counter of (next_state, outcome)


@dataclass(frozen=True)
class CalibrationJob:
    """A chunk of pairs to fly (picklable: the unit an executor ships to a worker)."""

    grid: GridMap
    level: str
    seed: int
    rollouts: int
    pairs: tuple[Pair, ...]


@lru_cache(maxsize=4)
def _world(grid: GridMap, level: str) -> tuple[TransitionTable, ActionFlyer]:
    """One table and one MuJoCo arena per map and level in each process."""
    return build_table(grid), ActionFlyer(grid, disturbance=level)


def pair_rng(seed: int, state: int, action: int) -> np.random.Generator:
    """The random stream of one (state, action)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(state, action)))


def fly_pair(
    table: TransitionTable, flyer: ActionFlyer, state: int, action: int, rollouts: int, rng
) -> Counter:
    """Counter of (next_state, outcome) over `rollouts` flights of one pair."""
    level = flyer.disturbance
    x, y, h = table.pose(state)
    at = table.level(state)  # a map with heights: the state's own level
    counts: Counter = Counter()
    for _ in range(rollouts):
        altitude = int(rng.integers(len(ALTITUDES)))
        if at is not None:
            altitude = at
        if level.stochastic:
            flyer.place_settled(x, y, h, altitude, rng)
            flight = flyer.execute(action, rng=rng)
        else:  # calm: from a settled hover at the centre, a steady force as the env draws it
            flyer.place(x, y, h, altitude)
            wind = tuple(float(v) for v in rng.normal(0.0, level.steady_force, size=2))
            flight = flyer.execute(action, wind)
        outcome = classify(table.grid, (x, y), flight.cell, flight.collided)
        counts[(table.state_index(*flight.cell, flight.heading, flight.level), int(outcome))] += 1
    return counts


def run_job(job: CalibrationJob) -> list[tuple[Pair, Counter]]:
    """Fly every pair of a job (a pure function of it)."""
    table, flyer = _world(job.grid, job.level)
    return [
        ((s, a), fly_pair(table, flyer, s, a, job.rollouts, pair_rng(job.seed, s, a)))
        for s, a in job.pairs
    ]


@dataclass(frozen=True)
class Calibration:
    """The measured distribution, in the transition file's arrays."""

    table: TransitionTable
    next_state: np.ndarray
    outcome: np.ndarray
    prob: np.ndarray
    samples: np.ndarray
    source: str

    def save(self, path: str | Path) -> Path:
        return save_distribution(
            path,
            self.table,
            self.next_state,
            self.outcome,
            self.prob,
            self.samples,
            self.source,
        )


def to_distribution(
    table: TransitionTable, counts: PairCounts
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Padded (next_state, outcome, prob, samples) arrays from counts; most likely first.

    Pairs without counts keep the table's entry (terminal states: stay, target). Padding
    repeats a row's first entry with probability 0.
    """
    k = max([len(c) for c in counts.values()] + [1])
    shape = (table.n_states, table.n_actions, k)
    next_state = np.repeat(table.next_state[:, :, None], k, axis=2).astype(np.int64)
    outcome = np.repeat(table.outcome[:, :, None], k, axis=2).astype(np.int64)
    prob = np.zeros(shape)
    prob[:, :, 0] = 1.0
    samples = np.zeros(table.next_state.shape, dtype=np.int64)
    for (s, a), c in counts.items():
        n = sum(c.values())
        entries = sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))
        next_state[s, a, :] = entries[0][0][0]
        outcome[s, a, :] = entries[0][0][1]
        prob[s, a, :] = 0.0
        for j, ((ns, oc), m) in enumerate(entries):
            next_state[s, a, j], outcome[s, a, j], prob[s, a, j] = ns, oc, m / n
        prob[s, a] /= prob[s, a].sum()  # exact row sums despite rounding
        samples[s, a] = n
    return next_state, outcome, prob, samples


def calibrate(
    grid: GridMap,
    level: str,
    rollouts: int,
    seed: int = 0,
    executor=None,
    pairs: Sequence[Pair] | None = None,
    on_pairs: Callable[[int], None] | None = None,
    chunks_per_worker: int = 8,
) -> Calibration:
    """Fly `rollouts` flights of every (state, action) (or of `pairs`) and measure the outcomes.

    `executor` is one of `dronecoach.parallel` (serial when None); `on_pairs(n)` is called as
    each chunk of n pairs finishes.
    """
    from dronecoach.parallel import chunked
    from dronecoach.parallel.local import SerialExecutor

    level_name = disturbance_level(level).name
    table = build_table(grid)
    pairs = list(all_pairs(table) if pairs is None else pairs)
    executor = executor or SerialExecutor()
    jobs = [
        CalibrationJob(grid, level_name, seed, rollouts, tuple(chunk))
        for chunk in chunked(pairs, executor.workers * chunks_per_worker)
    ]
    done = executor.run(
        run_job, jobs, (lambda i, result: on_pairs(len(result))) if on_pairs else None
    )
    counts: PairCounts = dict(pair for chunk in done for pair in chunk)
    arrays = to_distribution(table, counts)
    source = f"physics:{level_name} seed={seed} rollouts={rollouts}"
    return Calibration(table, *arrays, source=source)
