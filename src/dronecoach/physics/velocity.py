"""Velocity set-point flight: many physics steps of one control step in one compiled call.

The flight environment (`envs.uav_flight`) commands body-frame velocity, climb and yaw rate,
held for one control step. This module flies such a command: a reference point moves with the
commanded world velocity (a "carrot"), and the geometric SE(3) controller of
`physics.controller` (same gains, same parameter array) tracks it with the command as velocity
feed-forward. The reference never runs more than `CARROT_LEAD` ahead of the drone, so a drone
held back by a wall or wind does not wind up a large error.

Speed: a whole control step is one compiled call (`fly`): per physics step the compiled
`velocity_control` and MuJoCo's own `mj_step`, called from the compiled loop through its C
address (`mj_pointers`), with the contact count read from `mjData` at the offset MuJoCo's
own struct description gives. No Python runs between physics steps (docs/deep.md has the
measured cost against bare `mj_step`). Where the C library or the offset cannot be found and
checked (another MuJoCo build), `mj_pointers` returns None and the env steps from Python, on
the same trajectory (tested).

In this one file on purpose: Numba's cache of a function is not refreshed when a compiled
function it calls from another file changes.
"""

from __future__ import annotations

import ctypes
import functools
import math
from pathlib import Path

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic

from dronecoach.physics.controller import (
    P_KV,
    P_KVZ,
    P_KX,
    P_KXZ,
    P_MASS,
    attitude_thrusts,
)
from dronecoach.physics.model import GRAVITY

# Layout of the work array `w` (float64[W_SIZE]) of one flight: what changes per control step
# (command, steady force), the carrot (reference position and yaw) and the physics step
# counter, in one array so that a physics step calls the compiled function with few arguments
# (Numba's dispatch costs per argument).
W_CMD = 0  # forward, left, climb (m/s), yaw rate (rad/s)
W_CAR = 4  # reference x, y, z, yaw
W_STEADY = 8  # steady force x, y (N)
W_DT, W_DRAG, W_STEP = 10, 11, 12  # physics step (s), drag coefficient, step counter
W_SIZE = 13
CARROT_LEAD = 0.3  # m: the reference stays within this distance of the (estimated) drone
Z_MIN, Z_MAX = 0.3, 2.7  # m: the reference altitude is kept inside the arena's height


@njit(cache=True, inline="always")
def _clip(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True)
def velocity_control(qpos, qvel, ctrl, force, w, par, noise):
    """Advance the carrot of `w` by one physics step and write rotor thrusts into `ctrl`.

    The command is body-frame (forward, left, climb, yaw rate) in m/s and rad/s, about the
    reference yaw. noise[k] (k = the step counter, held at the last row) is the estimate
    error x, y (the controller flies on qpos + error) and the air velocity x, y: the drag
    `drag |w - v| (w - v)` plus the steady force (N) is written into force[0:2].
    """
    m = par[P_MASS]
    dt = w[W_DT]
    k = min(int(w[W_STEP]), noise.shape[0] - 1)
    w[W_STEP] += 1.0
    ex, ey, wx, wy = noise[k, 0], noise[k, 1], noise[k, 2], noise[k, 3]
    px, py, pz = qpos[0] + ex, qpos[1] + ey, qpos[2]
    # Carrot: yaw and position move with the command, held near the drone.
    yaw_r = w[W_CAR + 3] + w[W_CMD + 3] * dt
    w[W_CAR + 3] = yaw_r
    c, s = math.cos(yaw_r), math.sin(yaw_r)
    vx = c * w[W_CMD] - s * w[W_CMD + 1]
    vy = s * w[W_CMD] + c * w[W_CMD + 1]
    vz = w[W_CMD + 2]
    if (w[W_CAR + 2] >= Z_MAX and vz > 0.0) or (w[W_CAR + 2] <= Z_MIN and vz < 0.0):
        vz = 0.0
    rx = w[W_CAR] + vx * dt - px
    ry = w[W_CAR + 1] + vy * dt - py
    rz = _clip(w[W_CAR + 2] + vz * dt, Z_MIN, Z_MAX) - pz
    lead = math.sqrt(rx * rx + ry * ry + rz * rz)
    if lead > CARROT_LEAD:
        shrink = CARROT_LEAD / lead
        rx, ry, rz = rx * shrink, ry * shrink, rz * shrink
    w[W_CAR], w[W_CAR + 1], w[W_CAR + 2] = px + rx, py + ry, pz + rz
    # Desired force: PD on the carrot with the command as velocity feed-forward.
    fx = par[P_KX] * rx - par[P_KV] * (qvel[0] - vx)
    fy = par[P_KX] * ry - par[P_KV] * (qvel[1] - vy)
    fz = par[P_KXZ] * rz - par[P_KVZ] * (qvel[2] - vz) + m * GRAVITY
    attitude_thrusts(qpos, qvel, fx, fy, fz, c, s, w[W_CMD + 3], par, ctrl)
    # Drag of the air velocity relative to the drone.
    ax, ay = wx - qvel[0], wy - qvel[1]
    c = w[W_DRAG] * math.sqrt(ax * ax + ay * ay)
    force[0] = c * ax + w[W_STEADY]
    force[1] = c * ay + w[W_STEADY + 1]


# -- a whole control step in one compiled call ------------------------------------------------
# `ptrs` (int64[4]): the address of C `mj_step`, of the mjModel, of the mjData, and the byte
# offset of `mjData.ncon` (the contact count).
PTR_STEP, PTR_MODEL, PTR_DATA, PTR_NCON = 0, 1, 2, 3


@intrinsic
def _c_mj_step(typingctx, fn, model, data):
    """Call `void mj_step(const mjModel*, mjData*)` at address fn (all three int64)."""

    def codegen(context, builder, signature, args):
        byte = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [byte, byte]).as_pointer())
        builder.call(f, [builder.inttoptr(args[1], byte), builder.inttoptr(args[2], byte)])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen


@intrinsic
def _c_int(typingctx, address):
    """The C int at `address` (int64)."""

    def codegen(context, builder, signature, args):
        value = builder.load(builder.inttoptr(args[0], ir.IntType(32).as_pointer()))
        return builder.sext(value, ir.IntType(64))

    return types.int64(types.int64), codegen


@njit(cache=True, nogil=True)
def fly(ptrs, n, qpos, qvel, ctrl, force, w, par, noise):
    """Up to n physics steps of `velocity_control` + `mj_step`; stops after the first step
    with a contact. Returns the physics steps taken, negated when one had a contact.
    Releases the GIL, as the `mj_step` binding does (a teaching server's threads go on)."""
    fn, model, data = ptrs[PTR_STEP], ptrs[PTR_MODEL], ptrs[PTR_DATA]
    ncon = data + ptrs[PTR_NCON]
    for i in range(n):
        velocity_control(qpos, qvel, ctrl, force, w, par, noise)
        _c_mj_step(fn, model, data)
        if _c_int(ncon) > 0:
            return -(i + 1)
    return n


def _ncon_offset() -> int | None:
    """The byte offset of mjData.ncon, laid out with ctypes from MuJoCo's struct description."""
    from mujoco.introspect import structs

    basic = {
        "int": ctypes.c_int, "mjtSize": ctypes.c_int64, "size_t": ctypes.c_size_t,
        "uintptr_t": ctypes.c_size_t, "mjtBool": ctypes.c_ubyte, "mjtByte": ctypes.c_ubyte,
        "mjtNum": ctypes.c_double, "float": ctypes.c_float,
    }  # fmt: skip

    def ctype(t):
        if hasattr(t, "extents"):
            c = ctype(t.inner_type)
            for e in reversed(t.extents):
                c = c * e
            return c
        if t.name in basic:
            return basic[t.name]
        fields = [(f.name, ctype(f.type)) for f in structs.STRUCTS[t.name].fields]
        return type(t.name, (ctypes.Structure,), {"_fields_": fields})

    fields = []
    for f in structs.STRUCTS["mjData"].fields:
        fields.append((f.name, ctype(f.type)))
        if f.name == "ncon":
            return type("mjDataHead", (ctypes.Structure,), {"_fields_": fields}).ncon.offset
    return None


_PROBE = (
    '<mujoco><worldbody><geom type="plane" size="1 1 .1"/>'
    '<body pos="0 0 0.05"><freejoint/><geom size=".1"/></body></worldbody></mujoco>'
)  # a ball sunk into a plane: one contact


@functools.cache
def _c_library() -> tuple[int, int] | None:
    """(address of C mj_step, checked ncon offset), or None where this MuJoCo build does not
    allow it: no C library found, or the offset does not read a probe's contact count back."""
    import mujoco

    try:
        libs = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*"))
        step = ctypes.cast(ctypes.CDLL(str(libs[0])).mj_step, ctypes.c_void_p).value
        offset = _ncon_offset()
    except (IndexError, OSError, AttributeError, ImportError, KeyError, TypeError):
        return None
    if offset is None:
        return None
    model = mujoco.MjModel.from_xml_string(_PROBE)
    data = mujoco.MjData(model)
    read = []
    for z in (0.05, 1.0):
        data.qpos[2] = z
        mujoco.mj_forward(model, data)
        read.append((ctypes.c_int.from_address(data._address + offset).value, data.ncon))
    if read != [(1, 1), (0, 0)]:
        return None
    return step, offset


def mj_pointers(model, data) -> np.ndarray | None:
    """`ptrs` for `fly` on this model and data (None: step from Python, see the docstring).
    The arrays must stay alive as long as `ptrs` is used."""
    lib = _c_library()
    if lib is None:
        return None
    return np.array([lib[0], model._address, data._address, lib[1]], np.int64)
