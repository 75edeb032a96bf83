"""UAVGrid-v0: fly a drone across a walled 10 m x 10 m arena to the exit, one 1 m cell at a time.

## Description
The drone starts in the bottom-left cell (0, 0) facing north, hovering at 1.5 m, and must reach
the exit in the top-right cell (9, 9). x grows east, y grows north. Scenario "open" has no
obstacles; "pillars" has 11 pillars of 0.8 m diameter at cells (2,8) (7,8) (5,7) (1,6) (8,6)
(4,5) (3,4) (7,4) (1,2) (5,2) (8,1), which block many shortest paths. Scenario "house" is a
12 m x 10 m apartment of four rooms with walls and furniture of several heights (a table is
flown over, a cupboard under; docs/world.md). Any map file in the format of
`dronecoach.core.grid` can be passed instead of a scenario name.

## Action space
`Discrete(9)`, the paper's order: 0 up, 1 down, 2 go right, 3 go left, 4 go forward, 5 go back,
6 turn right, 7 turn left, 8 stop. Moves are 1 m relative to the heading; turns are 90 degrees;
up/down change altitude by 1 m within 0.5-2.5 m (a request past a limit is not executed).

## Observation space
`Discrete(n)`: state = cell_rank * 4 + heading, over the reachable free cells in row-major
order (see `dronecoach.core.transitions`): n = 400 open, 356 with pillars. In a map with
heights the ranks are of reachable (x, y, altitude level) voxels instead: the house has 1124.

## Rewards
A move into a wall or pillar is not executed: -20 ("collision"). Reaching the exit: +1000.
Otherwise +1.5 if the cell centre got closer to the exit (Euclidean), else -1 ("further";
turns, stop and altitude changes included). In a map with heights a climb or descent into
furniture is a collision too. Values live in `dronecoach.core.rewards`.

## Dynamics
The transition table (`dronecoach.core.transitions`) is a distribution. In a stochastic world
(`TransitionTable.stochastic`: actuation noise or a measured distribution) every step takes
one uniform from the env's own `np_random` (seeded by `reset(seed=...)`) and picks the outcome
the table's `cdf` gives it; a deterministic world draws nothing.

## Episode end
Terminated on reaching the exit; truncated after `max_steps` steps (default
`DEFAULT_MAX_STEPS`, see docs/world.md for the choice).

## Info
`x`, `y`, `heading` ("N"/"E"/"S"/"W"), `altitude` (m), `sensors` (front/right/back/left 1 m
proximity at the drone's altitude, metres or inf), `collided`, `outcome` ("collision", "further",
"closer", "target"; `None` after `reset`: no step yet), `steps`.

## Rendering
"ansi": a text grid (the map's characters) with the drone as an arrow; "rgb_array": a
top-down picture, furniture shaded by height.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dronecoach.core.actions import OUTCOME_NAMES, Action, Heading, Outcome
from dronecoach.core.grid import KINDS, LEVELS, load_scenario
from dronecoach.core.rewards import EnvRewards
from dronecoach.core.sensors import proximity
from dronecoach.core.transitions import DEFAULT_MAX_STEPS, TransitionTable, build_table

ALTITUDE_MIN, ALTITUDE_START, ALTITUDE_MAX, ALTITUDE_STEP = 0.5, 1.5, 2.5, 1.0
_ARROWS = {Heading.N: "^", Heading.E: ">", Heading.S: "v", Heading.W: "<"}
_PX = 24


class UAVGridEnv(gym.Env):
    """The paper's UAV task as a cell-level MDP; see the module docstring."""

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: str | Path = "open",
        render_mode: str | None = None,
        max_steps: int = DEFAULT_MAX_STEPS,
        rewards: EnvRewards | None = None,
        table: TransitionTable | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.table = table or build_table(load_scenario(scenario), rewards)
        self.grid = self.table.grid
        self.render_mode = render_mode
        self.max_steps = max_steps
        self.observation_space = gym.spaces.Discrete(self.table.n_states)
        self.action_space = gym.spaces.Discrete(self.table.n_actions)
        self.state = self.table.start_state
        self.altitude = ALTITUDE_START
        self.steps = 0
        self._last: tuple[Outcome | None, bool] = (None, False)  # no step taken yet

    def _info(self) -> dict[str, Any]:
        x, y, h = self.table.pose(self.state)
        level = self.table.level(self.state)
        outcome, collided = self._last
        return {
            "x": x,
            "y": y,
            "heading": Heading(h).name,
            "altitude": self.altitude,
            "sensors": proximity(self.grid, x, y, h, level),
            "collided": collided,
            "outcome": None if outcome is None else OUTCOME_NAMES[outcome],
            "steps": self.steps,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.state = self.table.start_state
        self.altitude = ALTITUDE_START
        self.steps = 0
        self._last = (None, False)
        return self.state, self._info()

    def step(self, action):
        a = int(action)
        if not self.action_space.contains(a):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        s, table = self.state, self.table
        k = table.sample(s, a, self.np_random.random()) if table.stochastic else 0
        outcome = Outcome(table.outcomes[s, a, k])
        reward = float(table.rewards_k[s, a, k])
        self.state = int(table.next_states[s, a, k])
        if table.has_levels:
            self.altitude = LEVELS[table.level(self.state)]
        elif a == Action.UP:
            self.altitude = min(ALTITUDE_MAX, self.altitude + ALTITUDE_STEP)
        elif a == Action.DOWN:
            self.altitude = max(ALTITUDE_MIN, self.altitude - ALTITUDE_STEP)
        self.steps += 1
        self._last = (outcome, outcome == Outcome.COLLISION)
        terminated = bool(self.table.terminal[self.state])
        truncated = not terminated and self.steps >= self.max_steps
        return self.state, reward, terminated, truncated, self._info()

    def render(self):
        if self.render_mode == "ansi":
            return self._render_text()
        if self.render_mode == "rgb_array":
            return self._render_rgb()
        return None

    def _render_text(self) -> str:
        x0, y0, h = self.table.pose(self.state)
        lines = []
        for y in range(self.grid.height - 1, -1, -1):
            row = []
            for x in range(self.grid.width):
                if (x, y) == (x0, y0):
                    row.append(_ARROWS[Heading(h)])
                elif (x, y) == self.grid.target:
                    row.append("T")
                elif (x, y) == self.grid.start:
                    row.append(".")
                else:
                    row.append(self.grid.char_at(x, y))
            lines.append(" ".join(row))
        lines.append(f"altitude {self.altitude:.1f} m, step {self.steps}")
        return "\n".join(lines) + "\n"

    def _render_rgb(self) -> np.ndarray:
        w, h = self.grid.width, self.grid.height
        img = np.full((h * _PX, w * _PX, 3), 245, dtype=np.uint8)
        img[::_PX, :] = img[:, ::_PX] = 200
        yy, xx = np.mgrid[0:_PX, 0:_PX] + 0.5
        disc = (xx - _PX / 2) ** 2 + (yy - _PX / 2) ** 2 <= (0.4 * _PX) ** 2

        def cell(x: int, y: int) -> tuple[slice, slice]:
            row = h - 1 - y
            return slice(row * _PX, (row + 1) * _PX), slice(x * _PX, (x + 1) * _PX)

        img[cell(*self.grid.target)] = (120, 200, 120)
        for p in self.grid.pillars:
            img[cell(*p)][disc] = (90, 90, 90)
        square = (np.abs(xx - _PX / 2) <= 0.4 * _PX) & (np.abs(yy - _PX / 2) <= 0.4 * _PX)
        for (ox, oy), char in self.grid.obstacles.items():
            kind = KINDS[char]
            if kind.footprint >= 1.0:
                img[cell(ox, oy)] = (70, 70, 70)
                continue
            # Darker for higher tops; hanging pieces (bottom above the floor) bluish.
            shade = int(200 - 40 * kind.top)
            colour = (shade, shade, 230) if kind.bottom > 0 else (230, shade, shade - 40)
            img[cell(ox, oy)][square] = colour
        x0, y0, hd = self.table.pose(self.state)
        # A triangle pointing along the heading: rotate the cell coordinates into the body frame.
        u, v = xx - _PX / 2, _PX / 2 - yy
        dx, dy = Heading(hd).vector
        fwd, side = u * dx + v * dy, u * dy - v * dx
        tri = (fwd > -0.35 * _PX) & (np.abs(side) < (0.4 * _PX - fwd) * 0.55)
        img[cell(x0, y0)][tri & (fwd < 0.4 * _PX)] = (200, 40, 40)
        return img
