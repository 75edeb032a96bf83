"""Flying one discrete action with the controller, until settled or timed out.

`ActionFlyer` owns the MuJoCo model and data of one arena. `execute` turns a discrete action at
a cell pose into a flight: a 1 m move to the neighbouring cell centre, a 90 degree yaw turn,
a 1 m climb or descent between the altitude levels 0.5, 1.5 and 2.5 m, or a hover for stop
(and for a climb or descent past a limit, which is not executed, as in the grid world).

- A move whose direction the rangefinders show blocked (an obstacle closer than
  `BLOCK_DISTANCE`, i.e. inside the next cell) is not flown: a collision, as in the paper.
- Any contact of the drone with the arena (wall, pillar, floor) during a flight is a
  collision too: the drone is put back, hovering, at the centre of the cell it started from
  (under wind: where a settled hover in that cell would be, `place_settled`).
- Under a disturbance level other than calm (`physics.disturbance`), `execute(..., rng=...)`
  draws the action's wind, position-estimate error and rotor lag, and the controller flies on
  the estimate.
- After a flight the cell is read from the measured position (floor of x and y) and the
  heading from the measured yaw (nearest quarter turn), so the discrete result is what the
  physics did, not what was asked.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from dronecoach.core.actions import MOVE_OFFSETS, SENSOR_NAMES, Action, Heading
from dronecoach.core.grid import CELL_SIZE, GridMap
from dronecoach.physics import controller as ctl
from dronecoach.physics.disturbance import (
    ActionDisturbance,
    Disturbance,
    disturbance_level,
)
from dronecoach.physics.model import GRAVITY, SENSOR_CUTOFF, TIMESTEP, Quadrotor, build_mjcf

ALTITUDES = (0.5, 1.5, 2.5)  # m, the grid world's altitude levels
START_LEVEL = 1
BLOCK_DISTANCE = 0.9  # m: an obstacle this close in the direction of a move blocks it
MOVE_TIME = 1.0  # s, duration of the reference of a 1 m move or climb
TURN_TIME = 0.8  # s, of a 90 degree turn
HOVER_TIME = 0.1  # s, of a stop (hold the point)
TIMEOUT_MARGIN = 3.0  # s after the reference ends without settling: give up
# Under a disturbance the drone starts off its cell centre and flies on an estimate, so a
# reference gets at least the time that keeps its peak acceleration at this (a stop would
# otherwise have 0.1 s to fly up to half a metre); calm keeps the fixed durations above.
MAX_REFERENCE_ACCELERATION = 5.0  # m/s^2
MIN_JERK_PEAK = 10.0 / math.sqrt(3.0)  # peak acceleration of a unit min-jerk move in unit time
LONGEST_REFERENCE = 1.6  # s
SETTLE_CLEARANCE = 0.03  # m: under a disturbance no action starts closer to the arena than this


def heading_yaw(heading: int) -> float:
    """World yaw (from +x, counter-clockwise) of a compass heading: N = pi/2, E = 0, ..."""
    return math.pi / 2 - heading * math.pi / 2


def yaw_heading(yaw: float) -> int:
    """The compass heading nearest to a world yaw."""
    return round((math.pi / 2 - yaw) / (math.pi / 2)) % 4


def flight_steps(duration: float) -> int:
    """Physics steps at most of a flight whose reference lasts `duration` s."""
    return round((duration + TIMEOUT_MARGIN) / TIMESTEP)


def cell_centre(x: int, y: int) -> tuple[float, float]:
    return (x + 0.5) * CELL_SIZE, (y + 0.5) * CELL_SIZE


@dataclass(frozen=True)
class Flight:
    """What flying one action did."""

    cell: tuple[int, int]
    heading: int
    level: int
    collided: bool  # blocked by the sensors or a contact in flight
    blocked: bool  # not flown because the sensors showed an obstacle
    contact: bool  # touched the arena in flight (then returned to the start cell)
    settled: bool  # reached the goal within tolerances before the time-out
    sim_steps: int


class ActionFlyer:
    """The MuJoCo simulation of one arena and the flights of discrete actions in it."""

    def __init__(
        self,
        grid: GridMap,
        quad: Quadrotor | None = None,
        gains: ctl.Gains | None = None,
        tolerances: ctl.Tolerances | None = None,
        disturbance: str | Disturbance = "calm",
    ):
        self.grid = grid
        self.quad = quad or Quadrotor()
        self.disturbance = disturbance_level(disturbance)
        self.tolerances = tolerances or self.disturbance.tolerances
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(grid, self.quad))
        self.data = mujoco.MjData(self.model)
        self.par = ctl.parameters(
            self.quad, gains, self.tolerances, yaw_priority=self.disturbance.stochastic
        )
        self.ref = np.zeros(ctl.REF_SIZE)
        self.body = self.model.body("drone").id
        # Views into MjData stay valid for its lifetime; fetching them once saves time per step.
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._ctrl, self._act = self.data.ctrl, self.data.act
        self._force = self.data.xfrc_applied[self.body]
        self._est = np.zeros(7)  # the estimated qpos under a disturbance
        self._reachable = frozenset(grid.reachable_cells())
        self._drone_geoms = np.flatnonzero(self.model.geom_bodyid == self.body)
        self.hook: Callable[[], None] | None = None  # called every `hook_every` steps
        self.hook_every = 20
        self.sim_steps = 0  # total since construction
        self.last_contact: tuple[str, str] | None = None  # geom names of the last contact
        self.place(*grid.start, heading=Heading.N, level=START_LEVEL)

    # -- state -------------------------------------------------------------------------------
    def place(
        self,
        x: int,
        y: int,
        heading: int,
        level: int,
        offset: tuple[float, float, float] = (0, 0, 0),
    ) -> None:
        """Hover at rest at a cell centre (plus an offset dx, dy, dyaw), motors at hover thrust."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        cx, cy = cell_centre(x, y)
        yaw = heading_yaw(heading) + offset[2]
        d.qpos[:3] = (cx + offset[0], cy + offset[1], ALTITUDES[level])
        d.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        hover = self.quad.mass * GRAVITY / 4
        d.act[:] = hover
        d.ctrl[:] = hover
        mujoco.mj_forward(self.model, d)
        self.cell, self.heading, self.level = (x, y), heading, level

    def place_settled(
        self, x: int, y: int, heading: int, level: int, rng: np.random.Generator
    ) -> None:
        """Hover at rest where a settled action of the level leaves the drone in the cell: an
        offset from the level's `start_offset`, drawn again while the drone would be within
        `SETTLE_CLEARANCE` of the arena (a flight that ends there touches it first)."""
        for _ in range(100):
            self.place(x, y, heading, level, offset=self.disturbance.start_offset(rng))
            if not self._near_arena(SETTLE_CLEARANCE):
                return
        self.place(x, y, heading, level)

    def _near_arena(self, clearance: float) -> bool:
        """Whether a drone geom is within `clearance` of another geom (the state is kept)."""
        m, d = self.model, self.data
        m.geom_margin[self._drone_geoms] = clearance
        mujoco.mj_collision(m, d)
        near = d.ncon > 0
        m.geom_margin[self._drone_geoms] = 0.0
        mujoco.mj_forward(m, d)
        return near

    def yaw(self) -> float:
        qw, qz = self._qpos[3], self._qpos[6]
        qx, qy = self._qpos[4], self._qpos[5]
        return math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))

    def sensors(self) -> dict[str, float]:
        """Rangefinder readings front/right/back/left in metres, `math.inf` beyond 1 m."""
        out = {}
        for name in SENSOR_NAMES:
            v = float(self.data.sensor(name).data[0])
            out[name] = v if 0.0 <= v < SENSOR_CUTOFF else math.inf
        return out

    def pose(self) -> dict[str, object]:
        """The continuous state: position, velocity, yaw, attitude, body rates, sim time."""
        return {
            "position": tuple(float(v) for v in self._qpos[:3]),
            "velocity": tuple(float(v) for v in self._qvel[:3]),
            "yaw": self.yaw(),
            "quaternion": tuple(float(v) for v in self._qpos[3:7]),
            "angular_velocity": tuple(float(v) for v in self._qvel[3:6]),
            "time": float(self.data.time),
        }

    # -- flying ------------------------------------------------------------------------------
    def fly(
        self,
        goal: tuple[float, float, float],
        yaw_goal: float,
        duration: float,
        wind=(0.0, 0.0),
        noise: ActionDisturbance | None = None,
    ) -> tuple[bool, bool, int]:
        """Track a minimum-jerk reference to (goal, yaw_goal): (settled, contact, steps).

        `wind` is a steady force (N, x and y); `noise` the disturbances of a level instead.
        """
        m, d, ref, par = self.model, self.data, self.ref, self.par
        qpos, qvel, ctrl = self._qpos, self._qvel, self._ctrl
        yaw0 = self.yaw()
        ref[0:3] = qpos[:3]
        ref[3:6] = goal
        ref[6] = yaw0
        ref[7] = yaw0 + (yaw_goal - yaw0 + math.pi) % (2 * math.pi) - math.pi
        ref[8] = duration
        self._force[0], self._force[1] = wind
        limit = flight_steps(duration)
        control, step, hook, every = ctl.control, mujoco.mj_step, self.hook, self.hook_every
        settled = contact = False
        n = 0
        if noise is not None:
            ref[0:2] += noise.error[0]  # the reference starts where the drone thinks it is
            m.actuator_dynprm[:, 0] = noise.lag
            m.actuator_gainprm[:, 0] = noise.gain
            est, error, air, force = self._est, noise.error, noise.wind, self._force
            drag = self.disturbance.drag
        while n < limit:
            if noise is None:
                if control(qpos, qvel, n * TIMESTEP, ref, par, ctrl):
                    settled = True
                    break
            elif ctl.disturbed_control(
                qpos, qvel, n * TIMESTEP, n, ref, par, ctrl, est, error, air, drag, force
            ):
                settled = True
                break
            step(m, d)
            n += 1
            if d.ncon:
                contact = True
                c = d.contact[0]
                self.last_contact = (m.geom(c.geom1).name, m.geom(c.geom2).name)
                break
            if hook is not None and n % every == 0:
                hook()
        self._force[:2] = 0.0
        mujoco.mj_forward(m, d)  # sensors of the final state
        self.sim_steps += n
        return settled, contact, n

    def _reference_time(self, goal: tuple[float, float, float], error: np.ndarray) -> float:
        """Duration of a minimum-jerk reference from the estimated position to `goal` whose
        peak acceleration is `MAX_REFERENCE_ACCELERATION` (at most `LONGEST_REFERENCE`)."""
        q = self._qpos
        d2 = (goal[0] - q[0] - error[0]) ** 2 + (goal[1] - q[1] - error[1]) ** 2
        d2 += (goal[2] - q[2]) ** 2
        t = math.sqrt(MIN_JERK_PEAK * math.sqrt(d2) / MAX_REFERENCE_ACCELERATION)
        return min(t, LONGEST_REFERENCE)

    def execute(
        self,
        action: int,
        wind: tuple[float, float] = (0.0, 0.0),
        rng: np.random.Generator | None = None,
    ) -> Flight:
        """Fly one discrete action from the current cell pose; update and return the result.

        `wind` is calm's steady force; under another level, `rng` draws the disturbances.
        """
        action = Action(action)
        (x, y), h, level = self.cell, self.heading, self.level
        cx, cy = cell_centre(x, y)
        goal, yaw_goal, duration = (cx, cy, ALTITUDES[level]), heading_yaw(h), HOVER_TIME
        new_level = level
        if action in MOVE_OFFSETS:
            offset = MOVE_OFFSETS[action]
            reading = float(self.data.sensor(SENSOR_NAMES[offset]).data[0])
            if 0.0 <= reading <= BLOCK_DISTANCE:
                return Flight((x, y), h, level, True, True, False, False, 0)
            dx, dy = Heading((h + offset) % 4).vector
            goal = (*cell_centre(x + dx, y + dy), ALTITUDES[level])
            duration = MOVE_TIME
        elif action in (Action.TURN_RIGHT, Action.TURN_LEFT):
            yaw_goal = heading_yaw((h + (1 if action == Action.TURN_RIGHT else -1)) % 4)
            duration = TURN_TIME
        elif action == Action.UP and level + 1 < len(ALTITUDES):
            new_level, duration = level + 1, MOVE_TIME
        elif action == Action.DOWN and level > 0:
            new_level, duration = level - 1, MOVE_TIME
        if new_level != level:
            goal = (cx, cy, ALTITUDES[new_level])
        noise = None
        if self.disturbance.stochastic:
            if rng is None:
                raise ValueError(f"{self.disturbance.name!r} needs an rng for its disturbances")
            noise = self.disturbance.draw(rng, flight_steps(LONGEST_REFERENCE))
            duration = max(duration, self._reference_time(goal, noise.error[0]))
        settled, contact, n = self.fly(goal, yaw_goal, duration, wind, noise)
        px, py = float(self._qpos[0]), float(self._qpos[1])
        cell = (math.floor(px / CELL_SIZE), math.floor(py / CELL_SIZE))
        if contact or cell not in self._reachable:
            # Put back hovering in the cell it left: at its centre in calm, else where a
            # settled hover there would be (as every other action of the level starts).
            if noise is None:
                self.place(x, y, h, level)
            else:
                self.place_settled(x, y, h, level, rng)
            return Flight((x, y), h, level, True, False, True, False, n)
        self.cell, self.heading, self.level = cell, yaw_heading(self.yaw()), new_level
        return Flight(cell, self.heading, new_level, False, False, False, settled, n)
