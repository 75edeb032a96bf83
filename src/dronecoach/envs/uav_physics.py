"""UAVPhysics-v0: the UAVGrid-v0 task flown by a simulated quadrotor in MuJoCo.

## Description
Same arena, start, exit, actions and rewards as `UAVGrid-v0`, but every discrete action is
flown by a 0.6 kg quadrotor (four thrust actuators with motor lag) under a geometric
controller in a MuJoCo model of the arena generated from the same map (floor, 3 m walls, a 1 m
exit opening in the wall beside the target cell, 0.8 m pillars). World frame: origin at the
arena's south-west corner, x east, y north, z up; cell (x, y) has its centre at
(x + 0.5, y + 0.5) m. See `dronecoach.physics` and docs/physics.md.

An action is done when the drone has settled at its goal (within 5 cm, 5 cm/s, 2 degrees of
yaw and 0.1 rad/s of body rate) or a time-out passes. The resulting cell and heading are read
from the *measured* position and yaw, so the discrete state is what the physics did.

## Action space
`Discrete(9)`: 0 up, 1 down, 2 go right, 3 go left, 4 go forward, 5 go back, 6 turn right,
7 turn left, 8 stop. Moves are 1 m relative to the heading, turns 90 degrees, up/down 1 m
between the altitudes 0.5, 1.5 and 2.5 m (a request past a limit is not executed: hover).

## Observation space
`Discrete(n)`, the grid world's state index: cell_rank * 4 + heading
(`TransitionTable.state_index`): n = 400 open, 356 with pillars.

## Rewards
From the table's reward values by outcome: a move that the rangefinders show blocked is not
flown, and a contact with the arena in flight returns the drone to the cell it left: both
-20 ("collision"). Reaching the exit cell +1000; otherwise +1.5 when the cell centre got
closer to the exit, else -1 ("further").

## Episode end
Terminated on reaching the exit cell; truncated after `max_steps` steps.

## Randomness
`reset(seed=...)` seeds a small start offset (up to `start_jitter` m in x and y, up to 1 degree
of yaw) and a steady horizontal wind force per action (normal, `wind` N per axis). The same
seed gives the same trajectory bit for bit on one machine and MuJoCo version; set both to 0
for a deterministic world whatever the seed. A new env that is never given a seed behaves as
if seeded with 0 (not from OS entropy), so unseeded experiments repeat exactly too.

`wind` may instead name a disturbance level of `dronecoach.physics.disturbance`: "calm" (the
default numbers above), "breeze" or "gusty": gusty wind with drag, position-estimate error
and rotor lag drawn per action from the seeded stream, so a move sometimes ends in a
neighbour cell, stalls or overshoots (then `start_jitter` is unused: an episode starts where
a settled action would leave the drone).

## Info
As UAVGrid-v0: `x`, `y`, `heading` ("N"/"E"/"S"/"W"), `altitude` (measured, m), `sensors`
(the four rangefinders front/right/back/left, metres or inf beyond 1 m), `collided`,
`outcome` (`None` after `reset`), `steps`; plus `pose` (position, velocity, yaw, quaternion, angular_velocity, time),
`settled`, `blocked`, `contact` and `sim_steps` (physics steps of the last action).

## Rendering
"rgb_array": a frame from MuJoCo's offscreen renderer, `render_size` (height, width) up to the
default 480 x 640, from camera "overview" or, with `camera="top"`, from above. Headless: `MUJOCO_GL=egl` (default, Mesa EGL) or `MUJOCO_GL=osmesa`
(Debian package `libosmesa6`), set before mujoco is imported.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym

from dronecoach.core.actions import OUTCOME_NAMES, Heading, Outcome
from dronecoach.core.grid import load_scenario
from dronecoach.core.rewards import EnvRewards
from dronecoach.core.transitions import DEFAULT_MAX_STEPS, TransitionTable, build_table, classify

# Imports mujoco after `dronecoach.physics` has set the MUJOCO_GL default.
from dronecoach.physics.disturbance import Disturbance, disturbance_level
from dronecoach.physics.executor import START_LEVEL, ActionFlyer

DEFAULT_WIND = 0.02  # N, standard deviation per horizontal axis, drawn per action
DEFAULT_JITTER = 0.02  # m, start offset bound


class UAVPhysicsEnv(gym.Env):
    """The paper's UAV task with each action flown in MuJoCo; see the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        scenario: str | Path = "open",
        render_mode: str | None = None,
        max_steps: int = DEFAULT_MAX_STEPS,
        rewards: EnvRewards | None = None,
        table: TransitionTable | None = None,
        wind: float | str | Disturbance = DEFAULT_WIND,
        start_jitter: float = DEFAULT_JITTER,
        camera: str = "overview",
        render_size: tuple[int, int] = (480, 640),
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.table = table or build_table(load_scenario(scenario), rewards)
        self.grid = self.table.grid
        self.render_mode = render_mode
        self.max_steps = max_steps
        if isinstance(wind, str | Disturbance):
            self.disturbance = disturbance_level(wind)
            wind = self.disturbance.steady_force
        else:
            self.disturbance = disturbance_level("calm")
        self.wind = float(wind)
        self.start_jitter = float(start_jitter)
        self.camera = camera
        self.render_size = render_size
        self.observation_space = gym.spaces.Discrete(self.table.n_states)
        self.action_space = gym.spaces.Discrete(self.table.n_actions)
        self.flyer = ActionFlyer(self.grid, disturbance=self.disturbance)
        # Deterministic even if reset() is never given a seed (Gymnasium would seed from OS
        # entropy): an unseeded run repeats exactly; reset(seed=...) still reseeds.
        self._np_random, self._np_random_seed = gym.utils.seeding.np_random(0)
        self._by_outcome = self.table.rewards.by_outcome()
        self._renderer = None  # a mujoco.Renderer, made on the first render()
        self.state = self.table.start_state
        self.steps = 0
        self._last: dict[str, Any] = {}
        self._reset_last(None)  # no step taken yet

    def _reset_last(self, outcome: Outcome | None, **flags: Any) -> None:
        self._last = {
            "outcome": outcome,
            "collided": False,
            "blocked": False,
            "contact": False,
            "settled": True,
            "sim_steps": 0,
        }
        self._last.update(flags)

    def _info(self) -> dict[str, Any]:
        ex = self.flyer
        x, y = ex.cell
        pose = ex.pose()
        return {
            "x": x,
            "y": y,
            "heading": Heading(ex.heading).name,
            "altitude": pose["position"][2],
            "sensors": ex.sensors(),
            "collided": self._last["collided"],
            "outcome": None
            if self._last["outcome"] is None
            else OUTCOME_NAMES[self._last["outcome"]],
            "steps": self.steps,
            "pose": pose,
            "settled": self._last["settled"],
            "blocked": self._last["blocked"],
            "contact": self._last["contact"],
            "sim_steps": self._last["sim_steps"],
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        sx, sy, sh = self.table.pose(self.table.start_state)
        if self.disturbance.stochastic:
            self.flyer.place_settled(sx, sy, sh, START_LEVEL, self.np_random)
        else:
            j = self.start_jitter
            dx, dy = (float(v) for v in self.np_random.uniform(-j, j, size=2))
            dyaw = float(self.np_random.uniform(-1.0, 1.0)) * math.radians(1.0) * (j > 0)
            self.flyer.place(sx, sy, sh, START_LEVEL, offset=(dx, dy, dyaw))
        self.state = self.table.start_state
        self.steps = 0
        self._reset_last(None)
        return self.state, self._info()

    def step(self, action):
        a = int(action)
        if not self.action_space.contains(a):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        self.steps += 1
        if self.table.terminal[self.state]:
            # As the table: the exit is absorbing, nothing is flown, no reward.
            self._reset_last(Outcome.TARGET)
            return self.state, 0.0, True, False, self._info()
        before = self.flyer.cell
        if self.disturbance.stochastic:
            flight = self.flyer.execute(a, rng=self.np_random)
        else:
            wind = tuple(float(v) for v in self.np_random.normal(0.0, self.wind, size=2))
            flight = self.flyer.execute(a, wind if self.wind > 0 else (0.0, 0.0))
        outcome = classify(self.grid, before, flight.cell, flight.collided)
        self._reset_last(
            outcome,
            collided=flight.collided,
            blocked=flight.blocked,
            contact=flight.contact,
            settled=flight.settled,
            sim_steps=flight.sim_steps,
        )
        self.state = self.table.state_index(*flight.cell, flight.heading, flight.level)
        reward = float(self._by_outcome[outcome])
        terminated = bool(self.table.terminal[self.state])
        truncated = not terminated and self.steps >= self.max_steps
        return self.state, reward, terminated, truncated, self._info()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            import mujoco

            self._renderer = mujoco.Renderer(self.flyer.model, *self.render_size)
        self._renderer.update_scene(self.flyer.data, camera=self.camera)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
