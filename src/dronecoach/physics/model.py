"""The MJCF model: a small quadrotor in an arena generated from a `GridMap`.

World frame: origin at the arena's south-west corner on the floor, x east, y north, z up;
cell (x, y) spans [x, x+1] x [y, y+1] m, so its centre is (x + 0.5, y + 0.5). Yaw is measured
from +x (east) counter-clockwise, so heading N is yaw +90 deg, E 0, S -90, W 180.

The quadrotor is a 250-size racing/research frame: 0.6 kg, arms 0.125 m from the centre in an
X layout, 5-inch rotors. Each rotor is a thrust actuator on a site (force along the body z
axis plus a reaction torque about it, sign set by its spin) with a first-order motor lag.
Four rangefinders on body-fixed sites look front (+x body), right (-y), back (-x) and left (+y),
cut off at 1 m, like the grid world's proximity sensors.

Arena: a floor, walls 0.1 m thick and 3 m high around the map, a 1 m opening in the outer wall
next to the target cell (the exit), and a 3 m high cylinder of 0.8 m diameter centred in every
pillar cell. Walls and furniture of a map with heights (`GridMap.boxes`) are boxes of their
footprint spanning their kind's heights: a `W` wall fills its cell from floor to 3 m, a table
0.8 m x 0.8 m from 0 to 1 m, a hanging lamp from 2 to 3 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dronecoach.core.grid import CELL_SIZE, PILLAR_DIAMETER, GridMap

TIMESTEP = 0.002  # s: 500 Hz physics and control
WALL_HEIGHT = 3.0
WALL_THICKNESS = 0.1
SENSOR_CUTOFF = 1.0
GRAVITY = 9.81


@dataclass(frozen=True)
class Quadrotor:
    """Physical constants of the simulated quadrotor (SI units)."""

    mass: float = 0.6
    inertia: tuple[float, float, float] = (3.0e-3, 3.0e-3, 5.5e-3)
    arm: float = 0.125  # centre to rotor axis
    rotor_radius: float = 0.064  # 5-inch propeller
    max_thrust: float = 6.0  # per rotor, N: thrust/weight ~ 4
    torque_coefficient: float = 0.016  # reaction torque / thrust, m
    motor_lag: float = 0.02  # first-order time constant, s

    def rotor_positions(self) -> tuple[tuple[float, float], ...]:
        """Rotor (x, y) in the body frame: front-right, back-right, back-left, front-left."""
        a = self.arm / math.sqrt(2.0)
        return ((a, -a), (-a, -a), (-a, a), (a, a))

    def rotor_spins(self) -> tuple[int, ...]:
        """+1 for a rotor whose reaction torque on the body is +z (it spins clockwise)."""
        return (1, -1, 1, -1)


# The MJCF default class (colour) of each obstacle kind of a map with heights.
_BOX_CLASS = {"W": "room_wall", "_": "low", "=": "tall", "-": "hanging", "~": "cupboard"}

# Body-frame ray direction of each proximity sensor (x forward, y left, z up).
SENSOR_AXES = {"front": "1 0 0", "right": "0 -1 0", "back": "-1 0 0", "left": "0 1 0"}


def exit_side(grid: GridMap) -> str | None:
    """The outer wall with the exit opening: the target cell's outer side (north first)."""
    tx, ty = grid.target
    if ty == grid.height - 1:
        return "north"
    if tx == grid.width - 1:
        return "east"
    if ty == 0:
        return "south"
    if tx == 0:
        return "west"
    return None  # an inner target has no opening


def _walls(grid: GridMap) -> list[str]:
    w, h, t, z = grid.width * CELL_SIZE, grid.height * CELL_SIZE, WALL_THICKNESS, WALL_HEIGHT
    side = exit_side(grid)
    tx, ty = grid.target
    geoms = []

    def box(name: str, x0: float, x1: float, y0: float, y1: float) -> None:
        if x1 - x0 <= 1e-9 or y1 - y0 <= 1e-9:
            return
        geoms.append(
            f'<geom name="{name}" type="box" class="wall" pos="{(x0 + x1) / 2:g} '
            f'{(y0 + y1) / 2:g} {z / 2:g}" size="{(x1 - x0) / 2:g} {(y1 - y0) / 2:g} {z / 2:g}"/>'
        )

    # (split axis, x0, x1, y0, y1); north/south include the corners. The exit side is split
    # around the opening.
    spans = {
        "north": ("x", -t, w + t, h, h + t),
        "south": ("x", -t, w + t, -t, 0.0),
        "east": ("y", w, w + t, 0.0, h),
        "west": ("y", -t, 0.0, 0.0, h),
    }
    for name, (axis, a0, a1, b0, b1) in spans.items():
        if name != side:
            box(f"wall_{name}", a0, a1, b0, b1)
            continue
        if axis == "x":
            lo, hi = tx * CELL_SIZE, (tx + 1) * CELL_SIZE
            box(f"wall_{name}_a", a0, lo, b0, b1)
            box(f"wall_{name}_b", hi, a1, b0, b1)
        else:
            lo, hi = ty * CELL_SIZE, (ty + 1) * CELL_SIZE
            box(f"wall_{name}_a", a0, a1, b0, lo)
            box(f"wall_{name}_b", a0, a1, hi, b1)
    return geoms


def _drone(quad: Quadrotor) -> tuple[str, str]:
    ixx, iyy, izz = quad.inertia
    parts = [
        f'<inertial pos="0 0 0" mass="{quad.mass:g}" diaginertia="{ixx:g} {iyy:g} {izz:g}"/>',
        '<geom name="hull" type="box" size="0.05 0.035 0.02" rgba="1 0.55 0.05 1"/>',
    ]
    actuators = []
    for i, ((x, y), spin) in enumerate(
        zip(quad.rotor_positions(), quad.rotor_spins(), strict=True)
    ):
        parts.append(
            f'<geom name="arm{i}" type="capsule" fromto="0 0 0 {x:g} {y:g} 0" size="0.01" '
            'rgba="0.1 0.1 0.1 1"/>'
        )
        colour = "0.9 0.15 0.15 0.85" if x > 0 else "0.15 0.35 0.9 0.85"
        parts.append(
            f'<geom name="rotor{i}" type="cylinder" pos="{x:g} {y:g} 0.02" '
            f'size="{quad.rotor_radius:g} 0.004" rgba="{colour}"/>'
        )
        parts.append(f'<site name="rotor{i}" pos="{x:g} {y:g} 0.02"/>')
        actuators.append(
            f'<general name="rotor{i}" site="rotor{i}" '
            f'gear="0 0 1 0 0 {spin * quad.torque_coefficient:g}" dyntype="filter" '
            f'dynprm="{quad.motor_lag:g}" ctrllimited="true" ctrlrange="0 {quad.max_thrust:g}"/>'
        )
    for name, axis in SENSOR_AXES.items():
        parts.append(f'<site name="{name}" zaxis="{axis}" size="0.01"/>')
    # A camera that follows the drone from behind-south, its orientation fixed in the world.
    parts.append('<camera name="chase" mode="trackcom" pos="0 -2.2 2.2" xyaxes="1 0 0 0 0.7 0.7"/>')
    body = (
        '<body name="drone" pos="0.5 0.5 1.5">\n<freejoint name="drone"/>\n'
        + "\n".join(parts)
        + "\n</body>"
    )
    return body, "\n".join(actuators)


def build_mjcf(grid: GridMap, quad: Quadrotor | None = None) -> str:
    """The MJCF text of the arena of `grid` with the quadrotor (placed later by the env)."""
    quad = quad or Quadrotor()
    w, h = grid.width * CELL_SIZE, grid.height * CELL_SIZE
    r = PILLAR_DIAMETER / 2
    pillars = [
        f'<geom name="pillar_{x}_{y}" type="cylinder" class="pillar" '
        f'pos="{(x + 0.5) * CELL_SIZE:g} {(y + 0.5) * CELL_SIZE:g} {WALL_HEIGHT / 2:g}" '
        f'size="{r:g} {WALL_HEIGHT / 2:g}"/>'
        for x, y in sorted(grid.pillars)
    ]
    for x, y, kind in grid.boxes():
        if kind.char == "#":
            continue
        half, mid, tall = kind.footprint / 2, (kind.bottom + kind.top) / 2, kind.top - kind.bottom
        pillars.append(
            f'<geom name="{kind.name.replace(" ", "_")}_{x}_{y}" type="box" '
            f'class="{_BOX_CLASS[kind.char]}" pos="{(x + 0.5) * CELL_SIZE:g} '
            f'{(y + 0.5) * CELL_SIZE:g} {mid:g}" size="{half:g} {half:g} {tall / 2:g}"/>'
        )
    tx, ty = grid.target
    drone, actuators = _drone(quad)
    sensors = "\n".join(
        f'<rangefinder name="{name}" site="{name}" cutoff="{SENSOR_CUTOFF:g}"/>'
        for name in SENSOR_AXES
    )
    return f"""<mujoco model="dronecoach_{grid.name}">
<compiler angle="radian" autolimits="true"/>
<option timestep="{TIMESTEP:g}" gravity="0 0 {-GRAVITY:g}" integrator="implicitfast"/>
<visual><global offwidth="640" offheight="480"/><quality shadowsize="2048"/></visual>
<asset>
<texture name="grid" type="2d" builtin="checker" width="512" height="512"
 rgb1="0.82 0.84 0.86" rgb2="0.74 0.76 0.78"/>
<material name="floor" texture="grid" texrepeat="{grid.width / 2:g} {grid.height / 2:g}"/>
</asset>
<default>
<geom contype="1" conaffinity="1" friction="0.6 0.005 0.0001"/>
<default class="wall"><geom rgba="0.75 0.72 0.65 0.35"/></default>
<default class="pillar"><geom rgba="0.45 0.45 0.5 1"/></default>
<default class="room_wall"><geom rgba="0.93 0.91 0.86 1"/></default>
<default class="low"><geom rgba="0.62 0.42 0.25 1"/></default>
<default class="tall"><geom rgba="0.45 0.3 0.18 1"/></default>
<default class="hanging"><geom rgba="0.95 0.8 0.3 1"/></default>
<default class="cupboard"><geom rgba="0.55 0.62 0.7 1"/></default>
</default>
<worldbody>
<light pos="{w / 2:g} {h / 2:g} 8" dir="0 0 -1" directional="true"/>
<geom name="floor" type="plane" pos="{w / 2:g} {h / 2:g} 0" size="{w / 2 + 1:g} {h / 2 + 1:g} 0.1"
 material="floor"/>
<geom name="exit_mark" type="box" pos="{tx + 0.5:g} {ty + 0.5:g} 0.002" size="0.45 0.45 0.002"
 rgba="0.3 0.8 0.3 1" contype="0" conaffinity="0"/>
{chr(10).join(_walls(grid))}
{chr(10).join(pillars)}
<camera name="overview" pos="{w / 2:g} {-0.55 * h:g} {1.25 * h:g}" xyaxes="1 0 0 0 0.8 0.6"/>
<camera name="top" pos="{w / 2:g} {h / 2:g} {1.45 * max(w, h):g}" xyaxes="1 0 0 0 1 0" fovy="45"/>
{drone}
</worldbody>
<actuator>
{actuators}
</actuator>
<sensor>
{sensors}
</sensor>
</mujoco>
"""
