"""The fixed layout of uniform random numbers one agent step consumes, and how a uniform picks.

Every step takes the next `N_DRAWS` uniforms in [0, 1) from the agent's own generator, used or
not, in this order. Each agent has its own stream, so results never depend on how agents are
batched or spread over workers, and the fast kernel (which draws from the same generator inside
compiled code) and the reference loop see the same numbers. Both read the row by these names.

The two kinds of advice use the same five slots, at offsets `POLICY` and `REWARD`:
`kind + DUE` (< L_a or L_rho: advice is due), `+ AVAILABLE` (< availability: the trainer is
there), `+ ACCURATE` (< accuracy: the trainer means the right advice), `+ WRONG` (which other
advice otherwise), `+ CHANNEL` (the channel's pick, e.g. which recording).

The world's noise (slip, stall, overshoot, or a measured distribution) draws from a *separate*
generator, `world_rng`, spawned from the agent's seed: one uniform per step in a stochastic
world, none in a deterministic one. So the agent's own stream is the same with or without
noise (existing runs keep their numbers; a noisy world changes only what the world does), and
the Gymnasium env, seeded with `world_seed`, draws exactly the kernel's world numbers.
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
WORLD_STREAM = 0x776F726C  # "worl": the spawn-key element of the world's generator


def world_seed(agent: np.random.SeedSequence) -> int:
    """The integer seed of an agent's world generator (also what its env is reset with)."""
    child = np.random.SeedSequence(agent.entropy, spawn_key=(*agent.spawn_key, WORLD_STREAM))
    return int(child.generate_state(1)[0])


def world_rng(agent: np.random.SeedSequence) -> np.random.Generator:
    """The agent's world generator: `default_rng(world_seed)`, as gymnasium seeds `np_random`."""
    return np.random.default_rng(world_seed(agent))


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


@njit(cache=True, inline="always")
def pick_adjacent(u, n, centre):
    """An index next to `centre` in range(n): the only neighbour at an end, else the lower
    one for u < 1/2 and the upper one otherwise (the same one uniform as `pick_other`)."""
    if centre == 0:
        return 1
    if centre == n - 1:
        return n - 2
    return centre - 1 if pick(u, 2) == 0 else centre + 1
