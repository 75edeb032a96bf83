"""Disturbances of a flight at named levels: gusty wind, position-estimate error, rotor lag.

`calm` is the backend as it always was: per action a steady horizontal force (normal,
`steady_force` N per axis) and a start offset of up to 2 cm; with the table's tolerances every
action lands where the grid says. `breeze` and `gusty` add what makes a real quadrotor miss a
1 m waypoint grid (values and reasons in docs/physics.md):

- **Wind**: a mean wind (`wind_speed` m/s from compass direction `wind_from`) plus gusts, a
  Gauss-Markov process per horizontal axis (spread `gust_sigma`, correlation time
  `gust_time`), acting through quadratic drag `drag * |w - v| (w - v)` on the relative air
  velocity, so the drone also feels drag from its own motion.
- **Position-estimate error**: the controller flies on an estimate `true + bias + drift`: a
  bias drawn per action (normal, `estimate_bias` m per axis; the estimator re-localises at
  each waypoint) and a slow Gauss-Markov drift. The drone settles where its *estimate* is at
  the goal, so a large error along the move stalls it in its cell or overshoots into the next,
  across it slips it into a lateral neighbour; the cell is read from the true position.
- **Rotor lag and spread**: each rotor's first-order time constant drawn per action from
  `motor_lag` and its thrust scaled by `1 + N(0, thrust_scatter)` (battery sag, worn props).
- **Tolerances**: waypoint acceptance widens with the level, as an autopilot's does in wind;
  otherwise most flights would wait out the time-out.

Errors are drawn afresh per action, so an action's outcome depends on the discrete state and
the action only: a Markov world that `physics.calibrate` can measure as a transition table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from dronecoach.errors import UserError
from dronecoach.physics import WIND_LEVELS
from dronecoach.physics import controller as ctl
from dronecoach.physics.model import TIMESTEP

START_MARGIN = 0.45  # m: start offsets stay this far inside the cell centre's square


@dataclass(frozen=True)
class Disturbance:
    """One disturbance level. Calm uses only `steady_force` and `start_jitter` (the backend as
    it always was); every other level uses the rest and flies on a position estimate."""

    name: str
    steady_force: float = 0.0  # N, per axis, per action (calm's model)
    start_jitter: float = 0.0  # m, uniform start offset bound (calm's model)
    wind_speed: float = 0.0  # m/s, mean
    wind_from: float = 270.0  # deg, compass direction the wind comes from (270 = west)
    gust_sigma: float = 0.0  # m/s, per horizontal axis
    gust_time: float = 2.0  # s
    drag: float = 0.015  # N s^2 / m^2: 0.5 rho Cd A of a 250-size quadrotor
    estimate_bias: float = 0.0  # m, per axis, drawn per action
    estimate_drift: float = 0.0  # m, per axis, Gauss-Markov spread
    drift_time: float = 1.0  # s
    motor_lag: tuple[float, float] = (0.02, 0.02)  # s, uniform range per rotor and action
    thrust_scatter: float = 0.0  # relative, per rotor and action
    tolerances: ctl.Tolerances = field(default_factory=ctl.Tolerances)

    @property
    def stochastic(self) -> bool:
        """Whether flights use the disturbance model (every level but calm)."""
        return self.name != "calm"

    def wind_mean(self) -> tuple[float, float]:
        """Mean wind velocity (x east, y north) in m/s; it blows *from* `wind_from`."""
        to = math.radians(self.wind_from + 180.0)
        return self.wind_speed * math.sin(to), self.wind_speed * math.cos(to)

    def start_offset(self, rng: np.random.Generator) -> tuple[float, float, float]:
        """Where in its cell (dx, dy, dyaw) an action starts: where the last one settled."""
        if self.estimate_bias > 0:
            out = []
            for _ in range(2):
                v = rng.normal(0.0, self.estimate_bias)
                while abs(v) >= START_MARGIN:
                    v = rng.normal(0.0, self.estimate_bias)
                out.append(float(v))
            return out[0], out[1], 0.0
        j = self.start_jitter
        dx, dy = (float(v) for v in rng.uniform(-j, j, size=2))
        return dx, dy, float(rng.uniform(-1.0, 1.0)) * math.radians(1.0) * (j > 0)

    def draw(self, rng: np.random.Generator, steps: int) -> ActionDisturbance:
        """The disturbances of one action of at most `steps` physics steps."""
        wind = np.empty((steps, 2))
        error = np.empty((steps, 2))
        shocks = rng.standard_normal((2, steps, 2))
        mean = np.array(self.wind_mean())
        _gauss_markov(wind, shocks[0], self.gust_sigma, self.gust_time, mean, TIMESTEP)
        bias = rng.normal(0.0, self.estimate_bias, size=2)
        _gauss_markov(error, shocks[1], self.estimate_drift, self.drift_time, bias, TIMESTEP)
        lo, hi = self.motor_lag
        lag = rng.uniform(lo, hi, size=4) if hi > lo else np.full(4, lo)
        gain = 1.0 + rng.normal(0.0, self.thrust_scatter, size=4)
        return ActionDisturbance(wind, error, lag, gain)


@dataclass(frozen=True)
class ActionDisturbance:
    """What one action meets: per step wind (m/s) and estimate error (m); per rotor lag, gain."""

    wind: np.ndarray  # (steps, 2)
    error: np.ndarray  # (steps, 2)
    lag: np.ndarray  # (4,) s
    gain: np.ndarray  # (4,)


LEVELS: dict[str, Disturbance] = {
    "calm": Disturbance("calm", steady_force=0.02, start_jitter=0.02),
    "breeze": Disturbance(
        "breeze",
        wind_speed=3.0,
        gust_sigma=1.0,
        estimate_bias=0.2,
        estimate_drift=0.02,
        motor_lag=(0.02, 0.03),
        thrust_scatter=0.02,
        tolerances=ctl.Tolerances(position=0.08, velocity=0.10, yaw=math.radians(3.0), rate=0.2),
    ),
    "gusty": Disturbance(
        "gusty",
        wind_speed=7.0,
        gust_sigma=3.0,
        estimate_bias=0.28,
        estimate_drift=0.05,
        motor_lag=(0.025, 0.04),
        thrust_scatter=0.04,
        tolerances=ctl.Tolerances(position=0.12, velocity=0.20, yaw=math.radians(4.0), rate=0.3),
    ),
}
LEVEL_NAMES: tuple[str, ...] = tuple(LEVELS)
assert LEVEL_NAMES == WIND_LEVELS, "name each level in dronecoach.physics.WIND_LEVELS too"


def disturbance_level(level: str | Disturbance) -> Disturbance:
    """A level by name (UserError naming the levels for an unknown one), or the level itself."""
    if isinstance(level, Disturbance):
        return level
    if level not in LEVELS:
        raise UserError(f"unknown wind level {level!r}; use one of {', '.join(LEVEL_NAMES)}")
    return LEVELS[level]


@njit(cache=True)
def _gauss_markov(out, shocks, sigma, tau, mean, dt):
    """out[n, k] = mean[k] + g_k(n dt), g stationary Gauss-Markov (spread sigma, time tau)."""
    phi = math.exp(-dt / tau)
    s = sigma * math.sqrt(1.0 - phi * phi)
    for k in range(2):
        g = sigma * shocks[0, k]
        out[0, k] = mean[k] + g
        for n in range(1, out.shape[0]):
            g = phi * g + s * shocks[n, k]
            out[n, k] = mean[k] + g
