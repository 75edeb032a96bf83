"""Geometric tracking controller on SE(3) (Lee, Leok & McClamroch, CDC 2010), compiled.

Per physics step the controller reads the free joint's state, follows a minimum-jerk
(quintic) reference from a start to a goal position and yaw, computes the total thrust and
body moments, and turns them into the four rotor thrusts with the inverse mixing matrix.
It also says whether the drone has *settled* at the goal (see `Tolerances`).

Everything per step is scalar arithmetic inside one Numba function: no NumPy temporaries and
no `np.cross` (tens of microseconds each in plain NumPy), so one step costs about a
microsecond on top of `mj_step`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dronecoach.physics.model import GRAVITY, Quadrotor

# Layout of the reference array `ref` (float64[REF_SIZE]).
REF_P0, REF_P1, REF_YAW0, REF_YAW1, REF_DURATION = 0, 3, 6, 7, 8
REF_SIZE = 9
# Layout of the parameter array `par` (float64[PAR_SIZE]).
(
    P_MASS, P_JX, P_JY, P_JZ, P_KX, P_KXZ, P_KV, P_KVZ, P_KR, P_KRZ, P_KW, P_KWZ, P_FMAX,
    P_TOL_POS, P_TOL_VEL, P_TOL_YAW, P_TOL_RATE,
) = range(17)  # fmt: skip
P_YAW_PRIORITY = 33  # after the 4x4 inverse mixing matrix (17..32, row-major)
PAR_SIZE = 34


@dataclass(frozen=True)
class Tolerances:
    """When an action counts as done: all four hold at once, after the reference has ended."""

    position: float = 0.05  # m, distance to the goal point
    velocity: float = 0.05  # m/s, speed
    yaw: float = math.radians(2.0)  # rad, yaw error
    rate: float = 0.1  # rad/s, body angular speed


@dataclass(frozen=True)
class Gains:
    """Feedback gains; position gains are per unit mass, attitude gains per unit inertia.

    Chosen by a small scan (docs/physics.md): fast settling of a 1 m move with about 2 cm
    overshoot, and no loss of control in long random flights with wind. Position: 5 rad/s
    natural frequency, damping 1.3; roll/pitch 25 rad/s, yaw 10 rad/s, damping 0.9. Stiffer
    attitude gains (30 rad/s, or 20 rad/s in yaw) drive the rotors into saturation through
    the 20 ms motor lag and can lose the drone; see docs/physics.md.
    """

    position: float = 25.0  # (rad/s)^2
    position_z: float = 36.0
    velocity: float = 13.0  # 1/s: 2 * 1.3 * 5
    velocity_z: float = 15.6
    attitude: float = 625.0  # (rad/s)^2
    attitude_z: float = 100.0
    rate: float = 45.0  # 1/s: 2 * 0.9 * 25
    rate_z: float = 18.0


def mixing_matrix(quad: Quadrotor) -> np.ndarray:
    """(thrust, Mx, My, Mz) = A @ rotor thrusts, for the rotor sites of `dronecoach.physics.model`."""
    a = np.zeros((4, 4))
    for i, ((x, y), spin) in enumerate(
        zip(quad.rotor_positions(), quad.rotor_spins(), strict=True)
    ):
        a[:, i] = (1.0, y, -x, spin * quad.torque_coefficient)
    return a


def parameters(
    quad: Quadrotor,
    gains: Gains | None = None,
    tol: Tolerances | None = None,
    yaw_priority: bool = False,
) -> np.ndarray:
    """The flat parameter array the compiled controller reads.

    `yaw_priority` gives up yaw moment before roll and pitch when a rotor would saturate
    (the disturbed levels need it: in strong wind a descent at low thrust otherwise loses
    attitude control); off, each rotor is clipped on its own, as calm always did.
    """
    g, t = gains or Gains(), tol or Tolerances()
    jx, jy, jz = quad.inertia
    m = quad.mass
    par = np.zeros(PAR_SIZE)
    par[:17] = (
        m, jx, jy, jz, m * g.position, m * g.position_z, m * g.velocity, m * g.velocity_z,
        g.attitude, g.attitude_z, g.rate, g.rate_z, quad.max_thrust,
        t.position, t.velocity, t.yaw, t.rate,
    )  # fmt: skip
    par[17:33] = np.linalg.inv(mixing_matrix(quad)).ravel()
    par[P_YAW_PRIORITY] = float(yaw_priority)
    return par


@njit(cache=True, inline="always")
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True, inline="always")
def _yaw_within_limits(thrust, mx, my, mz, par, fmax):
    """The yaw moment nearest to mz that leaves every rotor in [0, fmax] (0 if none does)."""
    lo, hi = -math.inf, math.inf
    for i in range(4):
        o = 17 + 4 * i
        a = par[o] * thrust + par[o + 1] * mx + par[o + 2] * my
        b = par[o + 3]
        if b > 0.0:
            lo, hi = max(lo, -a / b), min(hi, (fmax - a) / b)
        elif b < 0.0:
            lo, hi = max(lo, (fmax - a) / b), min(hi, -a / b)
    if lo > hi:
        return 0.0
    return lo if mz < lo else (hi if mz > hi else mz)


@njit(cache=True, inline="always")
def attitude_thrusts(qpos, qvel, fx, fy, fz, cx, cy, yaw_rate, par, ctrl):
    """Rotor thrusts into `ctrl` for a desired force (fx, fy, fz) (N, world), a desired yaw
    direction (cx, cy) = (cos, sin) and yaw rate: the attitude half of the controller, shared
    by `control` (waypoints) and `physics.velocity` (velocity set-points).

    A compiled caller in another file keeps its Numba cache when this changes: touch it too.
    """
    # Rotation matrix from the quaternion (w, x, y, z).
    qw, qx, qy, qz = qpos[3], qpos[4], qpos[5], qpos[6]
    r00 = 1 - 2 * (qy * qy + qz * qz)
    r01 = 2 * (qx * qy - qw * qz)
    r02 = 2 * (qx * qz + qw * qy)
    r10 = 2 * (qx * qy + qw * qz)
    r11 = 1 - 2 * (qx * qx + qz * qz)
    r12 = 2 * (qy * qz - qw * qx)
    r20 = 2 * (qx * qz - qw * qy)
    r21 = 2 * (qy * qz + qw * qx)
    r22 = 1 - 2 * (qx * qx + qy * qy)
    thrust = fx * r02 + fy * r12 + fz * r22
    # Desired attitude: b3 along f, b1 as close as possible to the desired yaw direction.
    nf = math.sqrt(fx * fx + fy * fy + fz * fz)
    b3x, b3y, b3z = fx / nf, fy / nf, fz / nf
    # b2 = b3 x c / |.|, with c = (cx, cy, 0)
    b2x, b2y, b2z = -b3z * cy, b3z * cx, b3x * cy - b3y * cx
    n2 = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    b2x, b2y, b2z = b2x / n2, b2y / n2, b2z / n2
    # b1 = b2 x b3
    b1x = b2y * b3z - b2z * b3y
    b1y = b2z * b3x - b2x * b3z
    b1z = b2x * b3y - b2y * b3x
    # E = Rd^T R; eR = 0.5 vee(E - E^T).
    e01 = b1x * r01 + b1y * r11 + b1z * r21
    e02 = b1x * r02 + b1y * r12 + b1z * r22
    e10 = b2x * r00 + b2y * r10 + b2z * r20
    e12 = b2x * r02 + b2y * r12 + b2z * r22
    e20 = b3x * r00 + b3y * r10 + b3z * r20
    e21 = b3x * r01 + b3y * r11 + b3z * r21
    erx = 0.5 * (e21 - e12)
    ery = 0.5 * (e02 - e20)
    erz = 0.5 * (e10 - e01)
    # Desired body rate (0, 0, yaw rate) in the desired frame, seen in the body frame: R^T Rd.
    # R^T Rd = E^T, so its third column is (e20, e21, e22).
    e22 = b3x * r02 + b3y * r12 + b3z * r22
    wx, wy, wz = qvel[3], qvel[4], qvel[5]
    ewx = wx - e20 * yaw_rate
    ewy = wy - e21 * yaw_rate
    ewz = wz - e22 * yaw_rate
    jx, jy, jz = par[P_JX], par[P_JY], par[P_JZ]
    mx = jx * (-par[P_KR] * erx - par[P_KW] * ewx) + (jz - jy) * wy * wz
    my = jy * (-par[P_KR] * ery - par[P_KW] * ewy) + (jx - jz) * wz * wx
    mz = jz * (-par[P_KRZ] * erz - par[P_KWZ] * ewz) + (jy - jx) * wx * wy
    fmax = par[P_FMAX]
    if par[P_YAW_PRIORITY] > 0.0:
        mz = _yaw_within_limits(thrust, mx, my, mz, par, fmax)
    for i in range(4):
        o = 17 + 4 * i
        u = par[o] * thrust + par[o + 1] * mx + par[o + 2] * my + par[o + 3] * mz
        ctrl[i] = 0.0 if u < 0.0 else (fmax if u > fmax else u)


@njit(cache=True)
def control(qpos, qvel, t, ref, par, ctrl):
    """Write rotor thrusts into `ctrl` for time t since the reference began; 1 if settled."""
    m = par[P_MASS]
    # Minimum-jerk profile s(tau) and its first two time derivatives.
    dur = ref[REF_DURATION]
    if t >= dur:
        s, ds, dds = 1.0, 0.0, 0.0
    else:
        tau = t / dur
        tau2 = tau * tau
        s = tau2 * tau * (10.0 - 15.0 * tau + 6.0 * tau2)
        ds = tau2 * (30.0 - 60.0 * tau + 30.0 * tau2) / dur
        dds = tau * (60.0 - 180.0 * tau + 120.0 * tau2) / (dur * dur)
    # Translational errors and the desired force vector.
    f = np.empty(3)
    err2 = 0.0
    for k in range(3):
        d = ref[REF_P1 + k] - ref[REF_P0 + k]
        ex = qpos[k] - (ref[REF_P0 + k] + d * s)
        ev = qvel[k] - d * ds
        kx = par[P_KXZ] if k == 2 else par[P_KX]
        kv = par[P_KVZ] if k == 2 else par[P_KV]
        f[k] = -kx * ex - kv * ev + m * d * dds
        ge = qpos[k] - ref[REF_P1 + k]
        err2 += ge * ge
    f[2] += m * GRAVITY
    dyaw = ref[REF_YAW1] - ref[REF_YAW0]
    yaw_d = ref[REF_YAW0] + dyaw * s
    attitude_thrusts(
        qpos, qvel, f[0], f[1], f[2], math.cos(yaw_d), math.sin(yaw_d), dyaw * ds, par, ctrl
    )
    if t < dur:
        return 0
    qw, qx, qy, qz = qpos[3], qpos[4], qpos[5], qpos[6]
    yaw = math.atan2(2 * (qx * qy + qw * qz), 1 - 2 * (qy * qy + qz * qz))  # atan2(r10, r00)
    v2 = qvel[0] * qvel[0] + qvel[1] * qvel[1] + qvel[2] * qvel[2]
    wx, wy, wz = qvel[3], qvel[4], qvel[5]
    w2 = wx * wx + wy * wy + wz * wz
    ok = (
        err2 <= par[P_TOL_POS] ** 2
        and v2 <= par[P_TOL_VEL] ** 2
        and abs(_wrap(yaw - ref[REF_YAW1])) <= par[P_TOL_YAW]
        and w2 <= par[P_TOL_RATE] ** 2
    )
    return 1 if ok else 0


@njit(cache=True)
def disturbed_control(qpos, qvel, t, n, ref, par, ctrl, est, error, wind, drag, force):
    """`control` on an estimated position (qpos + error[n] in x, y, written into `est`); also
    write the drag of the air velocity wind[n] relative to the drone into `force` (x, y).

    In this module, not `physics.disturbance`: Numba's cache of a function is not refreshed
    when a compiled function it calls from another file changes.
    """
    for k in range(7):
        est[k] = qpos[k]
    est[0] += error[n, 0]
    est[1] += error[n, 1]
    rx = wind[n, 0] - qvel[0]
    ry = wind[n, 1] - qvel[1]
    c = drag * math.sqrt(rx * rx + ry * ry)
    force[0] = c * rx
    force[1] = c * ry
    return control(est, qvel, t, ref, par, ctrl)
