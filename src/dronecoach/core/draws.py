"""The fixed layout of uniform random numbers one agent step consumes.

Every step takes the next `N_DRAWS` uniforms in [0, 1) from the agent's own generator, used or
not, in this order. Each agent has its own stream, so results never depend on how agents are
batched or spread over workers, and the fast engine (which draws from the same generator inside
compiled code) and the Python loop see the same numbers.
"""

import numpy as np

EXPLORE = 0  # < epsilon: explore
RANDOM_ACTION = 1  # which action when exploring
TIE_BREAK = 2  # which of the agent's tied greedy actions
PS_DUE = 3  # < L_a: policy-shaping advice is due
PS_AVAILABLE = 4  # < availability: the trainer is there
PS_ACCURATE = 5  # < accuracy: the trainer means the right action
PS_WRONG = 6  # which other action otherwise
PS_CHANNEL = 7  # the channel's pick (e.g. which recording)
RS_DUE = 8  # < L_rho: reward-shaping advice is due
RS_AVAILABLE = 9
RS_ACCURATE = 10
RS_WRONG = 11
RS_CHANNEL = 12
TRAINER_TIE = 13  # which of the trainer's tied greedy actions
N_DRAWS = 14


def step_draws(rng: np.random.Generator) -> np.ndarray:
    """The N_DRAWS uniforms of one step."""
    return rng.random(N_DRAWS)


def pick(u: float, n: int) -> int:
    """Index in range(n) from a uniform u in [0, 1)."""
    return min(int(u * n), n - 1)


def pick_other(u: float, n: int, excluded: int) -> int:
    """Uniform index in range(n) other than `excluded`."""
    k = pick(u, n - 1)
    return k if k < excluded else k + 1
