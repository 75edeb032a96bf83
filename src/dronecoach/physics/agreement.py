"""Agreement between the physics backend and the grid model's transition table.

For each chosen (state, action), the drone is placed in a settled hover at the state's cell
centre and heading (at `level`; in a map with heights at the state's own level), the action
is flown once, and the resulting cell, heading and
outcome are compared with `TransitionTable.next_state` and `.outcome`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from dronecoach.core.actions import ACTION_NAMES, OUTCOME_NAMES
from dronecoach.core.transitions import TransitionTable, classify
from dronecoach.physics.executor import START_LEVEL, ActionFlyer


@dataclass(frozen=True)
class Mismatch:
    """One (state, action) whose physics result differs from the table."""

    state: int
    action: int
    expected: tuple[int, int, int, str]  # x, y, heading, outcome
    got: tuple[int, int, int, str]
    settled: bool
    contact: bool

    def __str__(self) -> str:
        return (
            f"state {self.state} action {ACTION_NAMES[self.action]}: table {self.expected}, "
            f"physics {self.got} (settled={self.settled}, contact={self.contact})"
        )


@dataclass
class Agreement:
    """Counts of a sweep; `rate` is the fraction of (state, action) pairs that agree."""

    checked: int = 0
    mismatches: list[Mismatch] = field(default_factory=list)
    sim_steps: int = 0
    unsettled: int = 0

    @property
    def rate(self) -> float:
        return 1.0 - len(self.mismatches) / self.checked if self.checked else 1.0


def all_pairs(table: TransitionTable) -> list[tuple[int, int]]:
    """Every non-terminal reachable state with every action."""
    return [
        (s, a)
        for s in range(table.n_states)
        if not table.terminal[s]
        for a in range(table.n_actions)
    ]


def sample_pairs(table: TransitionTable, n: int, seed: int) -> list[tuple[int, int]]:
    """A seeded uniform subset of `all_pairs` (without replacement), in table order."""
    pairs = all_pairs(table)
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(len(pairs), size=min(n, len(pairs)), replace=False))
    return [pairs[i] for i in pick]


def measure(
    table: TransitionTable,
    pairs: Iterable[tuple[int, int]],
    level: int = START_LEVEL,
    flyer: ActionFlyer | None = None,
    wind: float = 0.0,
    seed: int = 0,
) -> Agreement:
    """Fly each (state, action) once from a settled hover and compare with the table.

    `wind` > 0 adds a steady horizontal force per flight (normal, N per axis, seeded).
    """
    ex = flyer or ActionFlyer(table.grid)
    rng = np.random.default_rng(seed)
    result = Agreement()
    for s, a in pairs:
        x, y, h = table.pose(s)
        at = table.level(s)
        ex.place(x, y, h, level if at is None else at)
        gust = tuple(float(v) for v in rng.normal(0.0, wind, size=2)) if wind > 0 else (0.0, 0.0)
        flight = ex.execute(a, gust)
        outcome = classify(table.grid, (x, y), flight.cell, flight.collided)
        ex_x, ex_y, ex_h = table.pose(int(table.next_state[s, a]))
        expected = (ex_x, ex_y, ex_h, OUTCOME_NAMES[table.outcome[s, a]])
        got = (*flight.cell, flight.heading, OUTCOME_NAMES[outcome])
        result.checked += 1
        result.sim_steps += flight.sim_steps
        result.unsettled += not (flight.settled or flight.blocked)
        if got != expected:
            result.mismatches.append(Mismatch(s, a, expected, got, flight.settled, flight.contact))
    return result
