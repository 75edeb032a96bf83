"""UAVFlight-v0: the paper's UAV task flown in continuous state, one command per control step.

## Description
The arena, start and exit of a map file (`open`, `pillars` or any map), in the same MuJoCo
model as `UAVPhysics-v0` (the same 0.6 kg quadrotor, walls, exit opening and pillars; see
`dronecoach.physics.model`). Unlike UAVPhysics-v0, an action is not a 1 m waypoint flown to the
end: the agent commands the drone every control step (`control_step`, default 0.2 s, as the
paper authors' later Double DQN work) and the drone is wherever the physics took it. A command
is a body-frame velocity, climb and yaw-rate set-point held for one control step; the
geometric controller of `dronecoach.physics.controller` tracks it
(`dronecoach.physics.velocity`).

## Action space
`action_mode="discrete"`: `Discrete(9)`, the paper's commands: 0 up, 1 down (climb
`climb_speed` m/s), 2 go right, 3 go left, 4 go forward, 5 go back (`speed` m/s in the body
frame), 6 turn right, 7 turn left (`yaw_rate` rad/s), 8 stop (hover).
`action_mode="continuous"`: `Box(-1, 1, (4,))`: (forward, left, climb, yaw rate to the left),
each scaled by `speed`, `speed`, `climb_speed`, `yaw_rate`.

## Observation space
`Box(-1, 1, (14,), float32)`, every entry normalised:
0-1 estimated position x, y as 2 p / size - 1 (the position the drone's estimator reports:
true position plus the wind level's estimate error); 2-4 velocity (world frame) / 2 m/s,
clipped; 5-6 sin and cos of the yaw; 7 altitude as 2 z / 3 m - 1; 8-11 the rangefinders
front, right, back, left in metres (1 = nothing within 1 m); 12-13 the vector from the
estimated position to the exit cell's centre in the body frame (forward, left) divided by
the arena's diagonal.

## Rewards
The paper's outcome classes made continuous, with the values of `EnvRewards` (paper defaults):
- collision (any contact with wall, pillar or floor): `collision` (-20);
- target (the drone inside the exit cell): `target` (+1000);
- otherwise progress: with d the horizontal distance to the exit cell's centre and
  l = `speed` x `control_step` the distance of one full move, `closer` x (d_before - d_after) / l
  when the step got closer (outcome "closer"), else `further` x (d_after - d_before) / l
  ("further"; a hover earns 0). One full move straight toward the exit earns what one cell
  closer earns on the grid (+1.5), straight away -1.

## Episode end
Terminated in the exit cell; on a collision too when `terminate_on_collision` (the default),
else the drone is put back, at rest, where the step began. Truncated after `time_limit` s of
flight (default 60 s, 300 control steps).

## Wind
`wind` names a disturbance level of `dronecoach.physics.disturbance`: "calm" (a steady force
of N(0, 0.02 N) per axis drawn per control step, a start offset up to `start_jitter`),
"breeze" or "gusty" (mean wind and gusts through drag, position-estimate error, rotor lag and
thrust spread, drawn per episode from the seeded stream; the controller and the observation
use the estimate).

## Randomness
Every draw comes from `np_random`: `reset(seed=...)` repeats an episode bit for bit on one
machine and MuJoCo version; an env never given a seed behaves as if seeded with 0.

## Info
`x`, `y` (the cell under the estimated position), `heading` ("N"/"E"/"S"/"W", nearest to the
yaw), `state` (that cell and heading as the grid's state index, for tabular trainers; the
last valid one while the estimate is outside the reachable cells), `altitude`, `sensors`,
`collided`, `outcome` ("collision", "further", "closer", "target"), `distance` (to the exit
cell's centre, m), `steps`, `sim_steps`, `position` (true, m), `time` (s).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from dronecoach.core.actions import OUTCOME_NAMES, SENSOR_NAMES, Action, Heading, Outcome
from dronecoach.core.grid import CELL_SIZE, load_scenario
from dronecoach.core.rewards import EnvRewards
from dronecoach.core.transitions import TransitionTable, build_table
from dronecoach.physics import controller as ctl
from dronecoach.physics import velocity as vel
from dronecoach.physics.disturbance import Disturbance, disturbance_level
from dronecoach.physics.executor import ALTITUDES, START_LEVEL, heading_yaw, yaw_heading
from dronecoach.physics.model import (
    GRAVITY,
    SENSOR_CUTOFF,
    WALL_HEIGHT,
    Quadrotor,
    build_mjcf,
)

PHYSICS_STEP = 0.01  # s (100 Hz): flies the 2 ms trajectories to within millimetres; docs/deep.md
OBS_SIZE = 14
MAX_SPEED_OBS = 2.0  # m/s that maps to 1 in the observation
HEADING_NAMES = tuple(h.name for h in Heading)


class UAVFlightEnv(gym.Env):
    """The paper's UAV task flown by velocity commands; see the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        scenario: str | Path = "open",
        render_mode: str | None = None,
        action_mode: str = "discrete",
        control_step: float = 0.2,
        physics_step: float = PHYSICS_STEP,
        time_limit: float = 60.0,
        rewards: EnvRewards | None = None,
        wind: str | Disturbance = "calm",
        terminate_on_collision: bool = True,
        speed: float = 1.0,
        climb_speed: float = 0.5,
        yaw_rate: float = math.pi / 2,
        start_jitter: float | None = None,
        table: TransitionTable | None = None,
        render_size: tuple[int, int] = (480, 640),
        camera: str = "top",
    ):
        if action_mode not in ("discrete", "continuous"):
            raise ValueError(f"action_mode must be 'discrete' or 'continuous', got {action_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        n = round(control_step / physics_step)
        if n < 1 or abs(n * physics_step - control_step) > 1e-9:
            raise ValueError(
                f"control_step {control_step} must be a whole number of physics steps "
                f"({physics_step} s)"
            )
        if time_limit < control_step:
            raise ValueError(f"time_limit {time_limit} is shorter than one control step")
        self.table = table or build_table(load_scenario(scenario), rewards)
        self.grid = self.table.grid
        self.rewards = rewards or EnvRewards()
        self.action_mode, self.render_mode = action_mode, render_mode
        self.control_step, self.physics_step, self.substeps = control_step, physics_step, n
        self.max_steps = max(1, round(time_limit / control_step))
        self.disturbance = disturbance_level(wind)
        self.terminate_on_collision = terminate_on_collision
        self.scale = np.array([speed, speed, climb_speed, yaw_rate])
        self.move_length = speed * control_step
        self.start_jitter = (
            self.disturbance.start_jitter if start_jitter is None else float(start_jitter)
        )
        self.render_size, self.camera = render_size, camera
        self._size = (self.grid.width * CELL_SIZE, self.grid.height * CELL_SIZE)
        self.diagonal = math.hypot(*self._size)
        tx, ty = self.grid.target
        self._exit = ((tx + 0.5) * CELL_SIZE, (ty + 0.5) * CELL_SIZE)  # the exit cell's centre
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (OBS_SIZE,), np.float32)
        if action_mode == "discrete":
            self.action_space = gym.spaces.Discrete(len(Action))
        else:
            self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        # The model: the arena of the map at the flight's physics rate.
        quad = Quadrotor()
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.grid, quad))
        self.model.opt.timestep = physics_step
        self.data = mujoco.MjData(self.model)
        self.par = ctl.parameters(quad, yaw_priority=self.disturbance.stochastic)
        self.hover = quad.mass * GRAVITY / 4
        self._nominal_lag = self.model.actuator_dynprm[:, 0].copy()
        self._nominal_gain = self.model.actuator_gainprm[:, 0].copy()
        body = self.model.body("drone").id
        self._force = self.data.xfrc_applied[body]
        # A control step in one compiled call where this MuJoCo build allows it (else the
        # same physics steps from Python; physics.velocity says why).
        self._ptrs = vel.mj_pointers(self.model, self.data)
        self._w = np.zeros(vel.W_SIZE)  # command, carrot, steady force, step counter
        self._w[vel.W_DT] = physics_step
        self._noise = np.zeros((1, 4))  # per physics step: estimate error, air velocity
        self._reachable = frozenset(self.grid.reachable_cells())
        self._by_outcome = self.rewards.by_outcome()
        self._renderer = None
        self._np_random, self._np_random_seed = gym.utils.seeding.np_random(0)
        self.steps = self.sim_steps = 0
        self.state = self.table.start_state
        self._outcome, self._collided = Outcome.FURTHER, False

    # -- commands ------------------------------------------------------------------------------
    def command(self, action) -> np.ndarray:
        """The set-point (forward, left, climb m/s, yaw rate rad/s) of an action."""
        if self.action_mode == "discrete":
            return discrete_command(int(action)) * self.scale
        a = np.asarray(action, dtype=np.float64)
        return np.clip(a, -1.0, 1.0) * self.scale

    # -- state ---------------------------------------------------------------------------------
    def _estimate(self) -> tuple[float, float]:
        k = min(self.sim_steps, len(self._noise) - 1)
        q, e = self.data.qpos, self._noise
        return float(q[0] + e[k, 0]), float(q[1] + e[k, 1])

    def yaw(self) -> float:
        q = self.data.qpos
        return math.atan2(2 * (q[3] * q[6] + q[4] * q[5]), 1 - 2 * (q[5] * q[5] + q[6] * q[6]))

    def _distance(self) -> float:
        q = self.data.qpos
        return math.hypot(self._exit[0] - q[0], self._exit[1] - q[1])

    def _ranges(self) -> list[float]:
        """Rangefinders front, right, back, left (SENSOR_AXES order), SENSOR_CUTOFF if clear."""
        cut = SENSOR_CUTOFF
        return [v if 0.0 <= v < cut else cut for v in self.data.sensordata[:4].tolist()]

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        """The observation and info of the current state (also updates the cell state)."""
        d = self.data
        qx, qy, qz, q0, q1, q2, q3 = d.qpos.tolist()  # read once: each NumPy access costs
        vx, vy, vz = d.qvel[:3].tolist()
        k = min(self.sim_steps, len(self._noise) - 1)
        e0, e1 = self._noise[k, :2].tolist()
        ex, ey = qx + e0, qy + e1  # as _estimate
        yaw = math.atan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))  # as yaw()
        c, s = math.cos(yaw), math.sin(yaw)
        cell = (math.floor(ex / CELL_SIZE), math.floor(ey / CELL_SIZE))
        if cell in self._reachable:
            self.cell, self.heading = cell, yaw_heading(yaw)
            self.state = self.table.state_index(*cell, self.heading)
        ranges = self._ranges()
        dx, dy = self._exit[0] - ex, self._exit[1] - ey
        diag, v = self.diagonal, MAX_SPEED_OBS
        o = [
            2.0 * ex / self._size[0] - 1.0,
            2.0 * ey / self._size[1] - 1.0,
            vx / v, vy / v, vz / v,
            s, c,
            2.0 * qz / WALL_HEIGHT - 1.0,
            *(r / SENSOR_CUTOFF for r in ranges),
            (c * dx + s * dy) / diag,
            (-s * dx + c * dy) / diag,
        ]  # fmt: skip
        # Clipped in Python (np.clip costs more than the rest of the observation).
        obs = np.array([-1.0 if x < -1.0 else 1.0 if x > 1.0 else x for x in o], np.float32)
        info = {
            "x": self.cell[0],
            "y": self.cell[1],
            "heading": HEADING_NAMES[self.heading],
            "state": int(self.state),
            "altitude": qz,
            "sensors": {
                n: (r if r < SENSOR_CUTOFF else math.inf)
                for n, r in zip(SENSOR_NAMES, ranges, strict=True)
            },
            "collided": self._collided,
            "outcome": OUTCOME_NAMES[self._outcome],
            "distance": math.hypot(self._exit[0] - qx, self._exit[1] - qy),
            "steps": self.steps,
            "sim_steps": self.sim_steps,
            "position": (qx, qy, qz),
            "time": float(d.time),
        }
        return obs, info

    def _place(self, x: float, y: float, z: float, yaw: float) -> None:
        """Hover at rest at (x, y, z, yaw), motors at hover thrust, the reference there too."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:3] = (x, y, z)
        d.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        d.act[:] = self.hover
        d.ctrl[:] = self.hover
        mujoco.mj_forward(self.model, d)
        ex, ey = self._estimate()
        w = self._w
        w[vel.W_CAR : vel.W_CAR + 4] = (ex, ey, z, yaw)
        w[vel.W_STEP] = self.sim_steps

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng, dist = self.np_random, self.disturbance
        sx, sy, sh = self.table.pose(self.table.start_state)
        m = self.model
        if dist.stochastic:
            steps = self.max_steps * self.substeps + 1
            noise = dist.draw(rng, steps)
            self._noise = np.concatenate([noise.error, noise.wind], axis=1)
            self._w[vel.W_DRAG] = dist.drag
            m.actuator_dynprm[:, 0] = noise.lag
            m.actuator_gainprm[:, 0] = noise.gain
            dx, dy, dyaw = dist.start_offset(rng)
        else:
            self._noise, self._w[vel.W_DRAG] = np.zeros((1, 4)), 0.0
            m.actuator_dynprm[:, 0] = self._nominal_lag
            m.actuator_gainprm[:, 0] = self._nominal_gain
            j = self.start_jitter
            dx, dy = (float(v) for v in rng.uniform(-j, j, size=2))
            dyaw = float(rng.uniform(-1.0, 1.0)) * math.radians(1.0) * (j > 0)
        self.steps = self.sim_steps = 0
        self._place(sx + 0.5 + dx, sy + 0.5 + dy, ALTITUDES[START_LEVEL], heading_yaw(sh) + dyaw)
        self.cell, self.heading, self.state = (sx, sy), sh, self.table.start_state
        self._outcome, self._collided = Outcome.FURTHER, False
        return self._observe()

    def step(self, action):
        if not (self.action_mode == "discrete" and _is_int(action, len(Action))) and not (
            self.action_mode == "continuous"
            and self.action_space.contains(np.asarray(action, dtype=np.float32))
        ):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        d = self.data
        w = self._w
        w[vel.W_CMD : vel.W_CMD + 4] = self.command(action)
        if not self.disturbance.stochastic and self.disturbance.steady_force > 0:
            w[vel.W_STEADY : vel.W_STEADY + 2] = self.np_random.normal(
                0.0, self.disturbance.steady_force, size=2
            )
        before = self._distance()
        start = None if self.terminate_on_collision else (d.qpos[:3].copy(), self.yaw())
        collided = self._fly()
        self.steps += 1
        terminated = False
        after = self._distance()
        if collided:
            self._outcome = Outcome.COLLISION
            terminated = self.terminate_on_collision
            if not terminated:
                self._place(*start[0], start[1])
        else:
            q = d.qpos
            cell = (math.floor(q[0] / CELL_SIZE), math.floor(q[1] / CELL_SIZE))
            if cell == self.grid.target:
                self._outcome, terminated = Outcome.TARGET, True
            else:
                self._outcome = Outcome.CLOSER if after < before else Outcome.FURTHER
        self._collided = collided
        if self._outcome in (Outcome.COLLISION, Outcome.TARGET):
            reward = self._by_outcome[self._outcome]
        else:
            change = (before - after) / self.move_length
            r = self.rewards
            reward = r.closer * change if change > 0 else r.further * -change
        truncated = not terminated and self.steps >= self.max_steps
        obs, info = self._observe()
        return obs, float(reward), terminated, truncated, info

    def _fly(self) -> bool:
        """One control step of physics; True on a contact (the flight stops there)."""
        d, w, par, noise, force = self.data, self._w, self.par, self._noise, self._force
        if self._ptrs is not None:
            n = vel.fly(self._ptrs, self.substeps, d.qpos, d.qvel, d.ctrl, force, w, par, noise)
            self.sim_steps += abs(n)
            contact = n < 0
        else:
            contact = self._fly_from_python()
        force[:2] = 0.0
        # No mj_forward here: the rangefinders read are those of the last physics step's
        # start (10 ms old), which saves a whole forward pass per control step.
        return contact

    def _fly_from_python(self) -> bool:
        """`_fly`'s physics steps from Python, where `physics.velocity.fly` cannot run."""
        m, d = self.model, self.data
        qpos, qvel, ctrl, force = d.qpos, d.qvel, d.ctrl, self._force
        w, par, noise = self._w, self.par, self._noise
        control, step = vel.velocity_control, mujoco.mj_step
        for i in range(self.substeps):
            control(qpos, qvel, ctrl, force, w, par, noise)
            step(m, d)
            if d.ncon:
                self.sim_steps += i + 1
                return True
        self.sim_steps += self.substeps
        return False

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, *self.render_size)
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


# Unit set-point (forward, left, climb, yaw rate to the left) of each of the paper's commands.
_COMMANDS = np.zeros((len(Action), 4))
_COMMANDS[Action.UP, 2] = 1.0
_COMMANDS[Action.DOWN, 2] = -1.0
_COMMANDS[Action.RIGHT, 1] = -1.0
_COMMANDS[Action.LEFT, 1] = 1.0
_COMMANDS[Action.FORWARD, 0] = 1.0
_COMMANDS[Action.BACK, 0] = -1.0
_COMMANDS[Action.TURN_RIGHT, 3] = -1.0
_COMMANDS[Action.TURN_LEFT, 3] = 1.0
_COMMANDS.setflags(write=False)


def discrete_command(action: int) -> np.ndarray:
    """The unit set-point of one of the nine commands (also the continuous action it is)."""
    return _COMMANDS[action]


def nearest_command(action) -> int:
    """The discrete command nearest to a continuous action (for judges that need one)."""
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return int(np.argmin(((_COMMANDS - a) ** 2).sum(axis=1)))


def _is_int(action, n: int) -> bool:
    if type(action) is int:  # the common case, without the exception machinery
        return 0 <= action < n
    try:
        return int(action) == action and 0 <= int(action) < n
    except (TypeError, ValueError):
        return False
