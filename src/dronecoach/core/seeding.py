"""Many agents' generators seeded in one pass: `default_rng(SeedSequence(root, spawn_key=key))`'s
PCG64 state, computed for a whole chunk of agents at once.

An agent's stream is `default_rng(SeedSequence(root, spawn_key=(crc32(scenario),
crc32(condition), agent)))` (`experiment.tasks.agent_seed`). Building a SeedSequence and a
Generator costs about as much per agent as a tenth of its learning; this module runs
SeedSequence's hash (numpy/random/bit_generator.pyx: mix the entropy words into a pool of
four, then `generate_state(4, uint64)`) and PCG64's seeding (pcg64.c: `pcg64_set_seed`)
vectorised over the agents, so a reused Generator takes each agent's state. Only seeds that
are one 32-bit word each (every root seed below 2**32 and every agent index below 2**32) are
done this way; others get None and go numpy's own way. tests/test_seeding.py holds the states
to numpy's for random roots and keys.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

POOL = 4  # SeedSequence's default pool size (32-bit words)
INIT_A, MULT_A = 0x43B0D7E5, 0x931E8875  # mixing the entropy into the pool
INIT_B, MULT_B = 0x8B51F9DD, 0x58F38DED  # generate_state
MIX_MULT_L, MIX_MULT_R = 0xCA01F9DD, 0x4973F715
XSHIFT = np.uint32(16)
MASK32 = 0xFFFFFFFF
PCG_MULT = (2549297995355413924 << 64) + 4865540595714422341  # PCG64's 128-bit multiplier
MASK128 = (1 << 128) - 1
MASK64 = (1 << 64) - 1


def pool_words(words: np.ndarray) -> np.ndarray:
    """(n, 4) uint64: `SeedSequence.generate_state(4, np.uint64)` of n sequences whose
    assembled entropy is the rows of `words` ((n, m) uint32, m >= 4: the run entropy padded
    to four words, then the spawn key's)."""
    words = np.asarray(words, np.uint32)
    n, m = words.shape
    if m < POOL:
        raise ValueError("the assembled entropy has at least the pool's four words")
    hash_const = INIT_A

    def hashmix(value: np.ndarray) -> np.ndarray:
        nonlocal hash_const
        value = value ^ np.uint32(hash_const)
        hash_const = (hash_const * MULT_A) & MASK32
        value = value * np.uint32(hash_const)
        return value ^ (value >> XSHIFT)

    def mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        result = np.uint32(MIX_MULT_L) * x - np.uint32(MIX_MULT_R) * y
        return result ^ (result >> XSHIFT)

    with np.errstate(over="ignore"):  # uint32 arithmetic wraps, as in C
        pool = [hashmix(words[:, i]) for i in range(POOL)]
        for src in range(POOL):
            for dst in range(POOL):
                if src != dst:
                    pool[dst] = mix(pool[dst], hashmix(pool[src]))
        for src in range(POOL, m):
            for dst in range(POOL):
                pool[dst] = mix(pool[dst], hashmix(words[:, src]))
        state = np.empty((n, 2 * POOL), np.uint32)
        hash_const = INIT_B
        for i in range(2 * POOL):
            value = pool[i % POOL] ^ np.uint32(hash_const)
            hash_const = (hash_const * MULT_B) & MASK32
            value = value * np.uint32(hash_const)
            state[:, i] = value ^ (value >> XSHIFT)
    return state.astype("<u4").view("<u8").astype(np.uint64)


def _pcg64(words: Sequence[int]) -> tuple[int, int]:
    """PCG64's (state, increment) after seeding with generate_state(4, uint64)'s words."""
    seed = (int(words[0]) << 64) | int(words[1])
    inc = ((((int(words[2]) << 64) | int(words[3])) << 1) | 1) & MASK128
    state = (inc + seed) & MASK128  # from 0: one step (0 * mult + inc), then + the seed
    state = (state * PCG_MULT + inc) & MASK128  # and one more step
    return state, inc


def pcg64_state(words: Sequence[int]) -> dict:
    """PCG64's `state` after seeding with generate_state(4, uint64)'s four words."""
    state, inc = _pcg64(words)
    return {
        "bit_generator": "PCG64",
        "state": {"state": state, "inc": inc},
        "has_uint32": 0,
        "uinteger": 0,
    }


def pcg64_words(state: int, inc: int) -> tuple[int, int, int, int]:
    """A PCG64 (state, increment) as the compiled generator's four words
    (`learning.kernel.pcg64_random`): each as its high and low 64 bits."""
    return state >> 64, state & MASK64, inc >> 64, inc & MASK64


def agent_states(
    roots: Sequence[int], keys: Sequence[tuple[int, int]], agents: Sequence[int]
) -> list[dict | None]:
    """The PCG64 state of `default_rng(SeedSequence(root, spawn_key=(*key, agent)))` per
    agent; None where a root, key or agent is not one 32-bit word."""
    rows, where = [], []
    for i, (root, key, agent) in enumerate(zip(roots, keys, agents, strict=True)):
        values = (root, *key, agent)
        if all(type(v) is int and 0 <= v <= MASK32 for v in values):
            rows.append((root, 0, 0, 0, *key, agent))  # the run entropy padded to the pool
            where.append(i)
    out: list[dict | None] = [None] * len(agents)
    if rows:
        for i, words in zip(where, pool_words(np.array(rows, np.uint32)).tolist(), strict=True):
            out[i] = pcg64_state(words)
    return out
