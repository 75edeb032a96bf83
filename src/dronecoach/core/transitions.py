"""The one definition of the world's dynamics: a precomputed table over (state, action).

Both the Gymnasium environment and the fast engine read this table, so they cannot disagree.

State index: the reachable free cells (`GridMap.reachable_cells`, row-major: y, then x) are
numbered 0..C-1, and state = cell_rank * 4 + heading (N=0, E=1, S=2, W=3). The open arena has
100 cells -> 400 states; the pillar arena 89 -> 356.

Altitude is not part of the state (as in the paper): up/down never change (x, y, heading) and,
like turns and stop, never bring the drone closer, so they score "further" whether or not the
altitude limit let them run. The environment tracks altitude on the side.

A map with heights (`GridMap.has_heights`: furniture that fills some levels only) numbers
its reachable voxels (x, y, level) instead (`GridMap.reachable_voxels`: y, then x, then
level), state = voxel_rank * 4 + heading, and `cells` has a third column, the level. A move is
blocked by what is in the next cell at the drone's level; a climb or descent into furniture
is a collision (-20), one past the floor or ceiling level is not executed ("further").
Distances to the exit stay horizontal, so up and down still never score "closer".

The table is a distribution: each (state, action) has up to K outcomes (`next_states`,
`outcomes`, `rewards`, cumulative probabilities `cdf`, all (S, A, K)). A step draws one uniform
u from the world's own generator and takes the first k with u < cdf[s, a, k]. The paper's world
is deterministic (K = 1, cdf = 1: no draw at all); `with_noise` adds actuation noise to moves
and `with_distribution` installs a measured one (a `dronecoach calibrate` file). `next_state`,
`reward` and `outcome` (S, A) are the nominal outcome: the intended move (noise model) or the
most probable one (measured).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from dronecoach.core.actions import MOVE_OFFSETS, Action, Heading, Outcome
from dronecoach.core.grid import LEVELS, START_LEVEL, GridMap
from dronecoach.core.rewards import EnvRewards

N_ACTIONS = len(Action)
# Step limit per episode (the paper gives none); the reasoning is in docs/world.md.
DEFAULT_MAX_STEPS = 500
N_HEADINGS = len(Heading)


def move_cell(
    grid: GridMap, x: int, y: int, heading: int, action: int
) -> tuple[int, int, int, bool]:
    """Apply one action to a cell pose: (x, y, heading, collided). Blocked moves stay put."""
    x, y, _, heading, collided = move_pose(grid, x, y, None, heading, action)
    return x, y, heading, collided


def move_pose(
    grid: GridMap, x: int, y: int, level: int | None, heading: int, action: int
) -> tuple[int, int, int | None, int, bool]:
    """Apply one action to a pose: (x, y, level, heading, collided). `level` None: a map
    without heights, where the level is not part of the pose and up/down change nothing."""
    action = Action(action)
    if action == Action.TURN_RIGHT:
        return x, y, level, (heading + 1) % N_HEADINGS, False
    if action == Action.TURN_LEFT:
        return x, y, level, (heading - 1) % N_HEADINGS, False
    if action in MOVE_OFFSETS:
        dx, dy = Heading((heading + MOVE_OFFSETS[action]) % N_HEADINGS).vector
        if grid.is_free(x + dx, y + dy, level):
            return x + dx, y + dy, level, heading, False
        return x, y, level, heading, True
    if level is not None and action in (Action.UP, Action.DOWN):
        to = level + (1 if action == Action.UP else -1)
        if not 0 <= to < len(LEVELS):
            return x, y, level, heading, False  # past the floor or ceiling level: not executed
        if grid.is_free(x, y, to):
            return x, y, to, heading, False
        return x, y, level, heading, True  # into the table above or the bed below
    return x, y, level, heading, False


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
    # The distribution (S, A, K). A deterministic table (K = 1) derives it from the nominal
    # arrays above, so editing those (e.g. with dataclasses.replace) edits the world.
    next_states: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    outcomes: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    rewards_k: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    cdf: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    source: str = "deterministic"

    def __post_init__(self) -> None:
        if self.cdf is None or self.cdf.shape[2] == 1:
            object.__setattr__(self, "next_states", self.next_state[:, :, None])
            object.__setattr__(self, "outcomes", self.outcome[:, :, None])
            object.__setattr__(self, "rewards_k", self.reward[:, :, None])
            object.__setattr__(self, "cdf", np.ones((*self.next_state.shape, 1)))

    @property
    def probs(self) -> np.ndarray:
        """Probability of every outcome (S, A, K)."""
        return np.diff(self.cdf, axis=2, prepend=0.0)

    @cached_property
    def stochastic(self) -> bool:
        """True when some (state, action) has more than one outcome: steps then draw."""
        return bool((self.cdf[:, :, 0] < 1.0).any())

    def sample(self, s: int, a: int, u: float) -> int:
        """Which outcome k of (s, a) the world's uniform u picks (0 in a deterministic row)."""
        row = self.cdf[s, a]
        for k in range(len(row) - 1):
            if u < row[k]:
                return k
        return len(row) - 1

    @property
    def n_states(self) -> int:
        return self.next_state.shape[0]

    @property
    def n_actions(self) -> int:
        return self.next_state.shape[1]

    def map_stamp(self) -> dict[str, np.ndarray]:
        """The arrays a file made for this table carries (trainer and transition files), so
        that a file made for another map or state layout is recognised."""
        return {
            "scenario": np.array(self.grid.name),
            "map_digest": np.array(self.grid.digest),
            "map_text": np.array(self.grid.to_text()),
            "cells": self.cells,
        }

    def has_stamp(self, arrays) -> bool:
        """Whether `arrays` (a loaded .npz) carry this table's map and state layout."""
        return str(arrays["map_digest"]) == self.grid.digest and np.array_equal(
            arrays["cells"], self.cells
        )

    @property
    def has_levels(self) -> bool:
        """Whether the altitude level is part of the state (a map with heights)."""
        return self.cells.shape[1] == 3

    def state_index(self, x: int, y: int, heading: int, level: int | None = None) -> int:
        """State of a pose; KeyError for a cell that is not a reachable free cell. `level` is
        needed (and only used) where the state has levels."""
        key = (x, y, START_LEVEL if level is None else level) if self.has_levels else (x, y)
        return self._cell_rank[key] * N_HEADINGS + heading

    def pose(self, state: int) -> tuple[int, int, int]:
        """(x, y, heading) of a state index."""
        x, y = self.cells[state // N_HEADINGS][:2]
        return int(x), int(y), state % N_HEADINGS

    def level(self, state: int) -> int | None:
        """The altitude level of a state (0, 1, 2), or None where the state has no level."""
        return int(self.cells[state // N_HEADINGS][2]) if self.has_levels else None

    @cached_property
    def _cell_rank(self) -> dict[tuple[int, ...], int]:
        return {tuple(int(v) for v in c): i for i, c in enumerate(self.cells)}


def build_table(grid: GridMap, rewards: EnvRewards | None = None) -> TransitionTable:
    """Enumerate every reachable state and action once, with `move_cell` and `classify`."""
    rewards = rewards or EnvRewards()
    levels = grid.has_heights
    cells = grid.reachable_voxels() if levels else grid.reachable_cells()
    rank = {c: i for i, c in enumerate(cells)}
    n_states = len(cells) * N_HEADINGS
    next_state = np.zeros((n_states, N_ACTIONS), dtype=np.int64)
    outcome = np.zeros((n_states, N_ACTIONS), dtype=np.int64)
    terminal = np.zeros(n_states, dtype=bool)
    by_outcome = np.array(rewards.by_outcome(), dtype=np.float64)
    for cell, r in rank.items():
        x, y = cell[:2]
        z = cell[2] if levels else None
        for h in range(N_HEADINGS):
            s = r * N_HEADINGS + h
            if (x, y) == grid.target:
                terminal[s] = True
                next_state[s, :] = s
                outcome[s, :] = Outcome.TARGET
                continue
            for a in range(N_ACTIONS):
                nx, ny, nz, nh, collided = move_pose(grid, x, y, z, h, a)
                key = (nx, ny, nz) if levels else (nx, ny)
                next_state[s, a] = rank[key] * N_HEADINGS + nh
                outcome[s, a] = classify(grid, (x, y), (nx, ny), collided)
    reward = by_outcome[outcome]
    reward[terminal] = 0.0
    start_key = (*grid.start, START_LEVEL) if levels else grid.start
    start = rank[start_key] * N_HEADINGS + Heading.N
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


def _distribution(
    table: TransitionTable,
    next_states: np.ndarray,
    outcomes: np.ndarray,
    probs: np.ndarray,
    source: str,
) -> TransitionTable:
    """`table` with outcomes (S, A, K) of these probabilities; nominal = the most probable."""
    order = np.argsort(-probs, axis=2, kind="stable")
    next_states = np.take_along_axis(next_states, order, axis=2)
    outcomes = np.take_along_axis(outcomes, order, axis=2)
    probs = np.take_along_axis(probs, order, axis=2)
    keep = int((probs > 0).sum(axis=2).max())
    next_states, outcomes, probs = (
        np.ascontiguousarray(a[..., :keep]) for a in (next_states, outcomes, probs)
    )
    cdf = np.cumsum(probs, axis=2)
    cdf[..., -1] = 1.0  # the last outcome takes any rounding left over
    # Padding (probability 0) repeats the last real outcome so nothing can pick a stray state.
    for k in range(1, keep):
        pad = probs[..., k] <= 0
        next_states[..., k][pad] = next_states[..., k - 1][pad]
        outcomes[..., k][pad] = outcomes[..., k - 1][pad]
    by_outcome = np.array(table.rewards.by_outcome(), dtype=np.float64)
    rewards = by_outcome[outcomes]
    rewards[table.terminal] = 0.0
    return replace(
        table,
        next_state=next_states[..., 0].copy(),
        outcome=outcomes[..., 0].copy(),
        reward=rewards[..., 0].copy(),
        next_states=next_states,
        outcomes=outcomes,
        rewards_k=rewards,
        cdf=cdf,
        source=source,
    )


def move_outcomes(
    grid: GridMap,
    x: int,
    y: int,
    heading: int,
    action: int,
    slip: float,
    stall: float,
    overshoot: float,
    level: int | None = None,
) -> list[tuple[float, int, int, int, Outcome]]:
    """(probability, x, y, heading, outcome) of one action under actuation noise, at `level`
    in a map with heights (which the noise never changes).

    Only moves are noisy: with probability `slip` the drone moves to the cell beside it on
    the left or right of the commanded direction instead (half each), `stall` it stays put
    ("further"), `overshoot` it flies two cells (stopping after one where the second is
    blocked, as its proximity sensor sees it, or at the target). A slip into an obstacle is a
    collision. Turns, altitude changes and stop are exact.
    """
    nx, ny, _, nh, collided = move_pose(grid, x, y, level, heading, action)
    nominal = (nx, ny, nh, classify(grid, (x, y), (nx, ny), collided))
    if Action(action) not in MOVE_OFFSETS or not (slip or stall or overshoot):
        return [(1.0, *nominal)]
    direction = (heading + MOVE_OFFSETS[Action(action)]) % N_HEADINGS
    out = [(1.0 - slip - stall - overshoot, *nominal)]
    for side in (1, -1):
        dx, dy = Heading((direction + side) % N_HEADINGS).vector
        if grid.is_free(x + dx, y + dy, level):
            cell = (x + dx, y + dy)
            out.append((slip / 2, *cell, heading, classify(grid, (x, y), cell, False)))
        else:
            out.append((slip / 2, x, y, heading, Outcome.COLLISION))
    out.append((stall, x, y, heading, classify(grid, (x, y), (x, y), False)))
    if collided or (nx, ny) == grid.target:
        out.append((overshoot, *nominal))
    else:
        dx, dy = Heading(direction).vector
        far = (nx + dx, ny + dy)
        end = far if grid.is_free(*far, level) else (nx, ny)
        out.append((overshoot, *end, heading, classify(grid, (x, y), end, False)))
    return [o for o in out if o[0] > 0]


def with_noise(
    table: TransitionTable, slip: float = 0.0, stall: float = 0.0, overshoot: float = 0.0
) -> TransitionTable:
    """`table` under actuation noise (`move_outcomes`); the same table when all are 0."""
    if not (slip or stall or overshoot):
        return table
    if min(slip, stall, overshoot) < 0 or slip + stall + overshoot > 1:
        raise ValueError("slip, stall and overshoot are probabilities summing to at most 1")
    grid, rank = table.grid, table._cell_rank
    n_states, n_actions = table.next_state.shape
    k_max = 5
    next_states = np.repeat(table.next_state[:, :, None], k_max, axis=2)
    outcomes = np.repeat(table.outcome[:, :, None], k_max, axis=2)
    probs = np.zeros((n_states, n_actions, k_max))
    probs[:, :, 0] = 1.0
    for s in range(n_states):
        if table.terminal[s]:
            continue
        x, y, h = table.pose(s)
        z = table.level(s)
        for a in range(n_actions):
            if Action(a) not in MOVE_OFFSETS:
                continue  # exact: the nominal outcome already in row 0
            merged: dict[tuple[int, int], float] = {}
            for p, ox, oy, oh, o in move_outcomes(grid, x, y, h, a, slip, stall, overshoot, z):
                cell = (ox, oy) if z is None else (ox, oy, z)
                key = (rank[cell] * N_HEADINGS + oh, int(o))
                merged[key] = merged.get(key, 0.0) + p
            for k, ((ns, o), p) in enumerate(merged.items()):
                next_states[s, a, k], outcomes[s, a, k], probs[s, a, k] = ns, o, p
            probs[s, a, len(merged) :] = 0.0
    source = f"noise slip={slip:g} stall={stall:g} overshoot={overshoot:g}"
    return _distribution(table, next_states, outcomes, probs, source)


def with_distribution(
    table: TransitionTable,
    next_states: np.ndarray,
    outcomes: np.ndarray,
    probs: np.ndarray,
    source: str = "measured",
) -> TransitionTable:
    """`table` with a measured outcome distribution (checked by `core.transition_file`)."""
    return _distribution(
        table,
        np.asarray(next_states, np.int64).copy(),
        np.asarray(outcomes, np.int64).copy(),
        np.asarray(probs, np.float64),
        source,
    )
