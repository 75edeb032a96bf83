"""The fixed layout of uniform random numbers one agent step consumes, and how a uniform picks.

Every step takes the next `N_DRAWS` uniforms in [0, 1) from the agent's own generator, used or
not, in this order. Each agent has its own stream, so results never depend on how agents are
batched or spread over workers, and the fast kernel (which draws from the same generator inside
compiled code) and the reference loop see the same numbers. Both read the row by these names.

The two kinds of advice use the same five slots, at offsets `POLICY` and `REWARD`:
`kind + DUE` (< L_a or L_rho: advice is due), `+ AVAILABLE` (< availability: the trainer is
there), `+ ACCURATE` (< accuracy: the trainer means the right advice), `+ WRONG` (which other
advice otherwise), `+ CHANNEL` (the channel's pick, e.g. which recording).
"""

import numpy as np
from numba import njit

EXPLORE = 0  # < epsilon: explore
RANDOM_ACTION = 1  # which action when exploring
TIE_BREAK = 2  # which of the agent's tied greedy actions
POLICY = 3  # first slot of policy-shaping advice
REWARD = 8  # first slot of reward-shaping advice
DUE, AVAILABLE, ACCURATE, WRONG, CHANNEL = range(5)
TRAINER_TIE = 13  # which of the trainer's tied greedy actions
N_DRAWS = 14

NOTHING = -1  # an index meaning "no advice": not given, or nothing arrived


def step_draws(rng: np.random.Generator) -> np.ndarray:
    """The N_DRAWS uniforms of one step."""
    return rng.random(N_DRAWS)


@njit(cache=True, inline="always")
def pick(u, n):
    """Index in range(n) from a uniform u in [0, 1)."""
    k = int(u * n)
    return n - 1 if k >= n else k


@njit(cache=True, inline="always")
def pick_other(u, n, excluded):
    """Uniform index in range(n) other than `excluded`."""
    k = pick(u, n - 1)
    return k if k < excluded else k + 1
