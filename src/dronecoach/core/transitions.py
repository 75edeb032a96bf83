"""The one definition of the world's dynamics: a precomputed table over (state, action).

Both the Gymnasium environment and the fast engine read this table, so they cannot disagree.

State index: the reachable free cells (`GridMap.reachable_cells`, row-major: y, then x) are
numbered 0..C-1, and state = cell_rank * 4 + heading (N=0, E=1, S=2, W=3). The open arena has
100 cells -> 400 states; the pillar arena 89 -> 356.

Altitude is not part of the state (as in the paper): up/down never change (x, y, heading) and,
like turns and stop, never bring the drone closer, so they score "further" whether or not the
altitude limit let them run. The environment tracks altitude on the side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from dronecoach.core.actions import MOVE_OFFSETS, Action, Heading, Outcome
from dronecoach.core.grid import GridMap
from dronecoach.core.rewards import EnvRewards

N_ACTIONS = len(Action)
# Step limit per episode (the paper gives none); the reasoning is in docs/world.md.
DEFAULT_MAX_STEPS = 500
N_HEADINGS = len(Heading)


def move_cell(
    grid: GridMap, x: int, y: int, heading: int, action: int
) -> tuple[int, int, int, bool]:
    """Apply one action to a cell pose: (x, y, heading, collided). Blocked moves stay put."""
    action = Action(action)
    if action == Action.TURN_RIGHT:
        return x, y, (heading + 1) % N_HEADINGS, False
    if action == Action.TURN_LEFT:
        return x, y, (heading - 1) % N_HEADINGS, False
    if action in MOVE_OFFSETS:
        dx, dy = Heading((heading + MOVE_OFFSETS[action]) % N_HEADINGS).vector
        if grid.is_free(x + dx, y + dy):
            return x + dx, y + dy, heading, False
        return x, y, heading, True
    return x, y, heading, False


def classify(
    grid: GridMap, before: tuple[int, int], after: tuple[int, int], collided: bool
) -> Outcome:
    """The outcome of a step from cell `before` to cell `after`."""
    if collided:
        return Outcome.COLLISION
    if after == grid.target:
        return Outcome.TARGET
    tx, ty = grid.target
    if math.dist(after, (tx, ty)) < math.dist(before, (tx, ty)):
        return Outcome.CLOSER
    return Outcome.FURTHER


@dataclass(frozen=True)
class TransitionTable:
    """next_state, reward and outcome for every (state, action); terminal flags per state."""

    grid: GridMap
    rewards: EnvRewards
    cells: np.ndarray  # (C, 2) int: x, y of each cell rank
    next_state: np.ndarray  # (S, A) int64
    reward: np.ndarray  # (S, A) float64
    outcome: np.ndarray  # (S, A) int64, values of Outcome
    terminal: np.ndarray  # (S,) bool: the target cell, any heading
    start_state: int

    @property
    def n_states(self) -> int:
        return self.next_state.shape[0]

    @property
    def n_actions(self) -> int:
        return self.next_state.shape[1]

    def state_index(self, x: int, y: int, heading: int) -> int:
        """State of a pose; KeyError for a cell that is not a reachable free cell."""
        return self._cell_rank[(x, y)] * N_HEADINGS + heading

    def pose(self, state: int) -> tuple[int, int, int]:
        """(x, y, heading) of a state index."""
        x, y = self.cells[state // N_HEADINGS]
        return int(x), int(y), state % N_HEADINGS

    @cached_property
    def _cell_rank(self) -> dict[tuple[int, int], int]:
        return {(int(x), int(y)): i for i, (x, y) in enumerate(self.cells)}


def build_table(grid: GridMap, rewards: EnvRewards | None = None) -> TransitionTable:
    """Enumerate every reachable state and action once, with `move_cell` and `classify`."""
    rewards = rewards or EnvRewards()
    cells = grid.reachable_cells()
    rank = {c: i for i, c in enumerate(cells)}
    n_states = len(cells) * N_HEADINGS
    next_state = np.zeros((n_states, N_ACTIONS), dtype=np.int64)
    outcome = np.zeros((n_states, N_ACTIONS), dtype=np.int64)
    terminal = np.zeros(n_states, dtype=bool)
    by_outcome = np.array(rewards.by_outcome(), dtype=np.float64)
    for (x, y), r in rank.items():
        for h in range(N_HEADINGS):
            s = r * N_HEADINGS + h
            if (x, y) == grid.target:
                terminal[s] = True
                next_state[s, :] = s
                outcome[s, :] = Outcome.TARGET
                continue
            for a in range(N_ACTIONS):
                nx, ny, nh, collided = move_cell(grid, x, y, h, a)
                next_state[s, a] = rank[(nx, ny)] * N_HEADINGS + nh
                outcome[s, a] = classify(grid, (x, y), (nx, ny), collided)
    reward = by_outcome[outcome]
    reward[terminal] = 0.0
    start = rank[grid.start] * N_HEADINGS + Heading.N
    return TransitionTable(
        grid=grid,
        rewards=rewards,
        cells=np.array(cells, dtype=np.int64),
        next_state=next_state,
        reward=reward,
        outcome=outcome,
        terminal=terminal,
        start_state=start,
    )
