"""The numbers of a batch of agents' journal lines and episodes.csv rows, written in compiled
code (`run_folder.pack_batch` on the workers).

`run_folder.agent_text` builds an agent's text in Python: about 140 us an agent, as much CPU
as the learning of a paper agent. Most of it is the numbers, written one Python string at a
time. Here one compiled pass writes them for a whole batch into one byte buffer:

- each agent's episode members of its journal line, `"env_return":[...],...,"reward_advice_
  different":[...]` (returns, integer counts, reached as true/false),
- its `wall_seconds` list,
- its episodes.csv rows (the csv writer's quoting of the names is done once, in Python).

Only what has one exact text is written here: returns that are multiples of 0.5 below 2**50
(repr writes them as digits, a point and 0 or 5; the grid's rewards are halves), counts as
int64, and wall times of whole nanoseconds (the learners round them so: repr's shortest text
is then k's digits, placed here as repr places them); other wall times come in as the bytes
of Python's repr. `run_folder` checks that before it calls `write_batch`; anything else takes
`agent_text`.
`tests/test_journal_text.py` holds the result to the general formatters' bytes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

HALF_LIMIT = 2.0**50  # below this a multiple of 0.5 is written by repr in fixed notation
WALL_LIMIT = 1e5  # seconds: below this k / 1e9 is within 0.02 of k when multiplied back
_DIGITS = 20  # an int64 has at most 19 digits and a sign


@njit(cache=True)
def _put(buf, p, src, lo, hi):
    for i in range(lo, hi):
        buf[p] = src[i]
        p += 1
    return p


@njit(cache=True)
def _put_int(buf, p, value, tmp):
    if value < 0:
        buf[p] = 45  # "-"
        p += 1
        value = -value
    k = 0
    while True:
        tmp[k] = 48 + value % 10
        value //= 10
        k += 1
        if value == 0:
            break
    while k > 0:
        k -= 1
        buf[p] = tmp[k]
        p += 1
    return p


@njit(cache=True)
def _put_half(buf, p, x, tmp):
    """repr of a multiple of 0.5 with |x| < 2**50: [-]digits.0 or [-]digits.5 (-0.0 too)."""
    if x < 0.0 or (x == 0.0 and np.signbit(x)):
        buf[p] = 45
        p += 1
        x = -x
    whole = np.int64(x)
    p = _put_int(buf, p, whole, tmp)
    buf[p] = 46  # "."
    buf[p + 1] = 53 if x - whole else 48  # "5" or "0"
    return p + 2


@njit(cache=True)
def _put_nanoseconds(buf, p, k, tmp):
    """repr of k / 1e9 for 0 <= k < 1e14, a float that is exactly the double nearest k
    nanoseconds (`wall_nanoseconds`): its shortest digits are k's without trailing zeros,
    placed as repr places them (positional from 1e-4 up, else d.ddde-XX)."""
    if k == 0:
        buf[p], buf[p + 1], buf[p + 2] = 48, 46, 48  # "0.0"
        return p + 3
    n = 0  # k's digits, least significant first
    while k:
        tmp[n] = 48 + k % 10
        k //= 10
        n += 1
    low = 0
    while tmp[low] == 48:
        low += 1
    digits = n - low  # tmp[n - 1] down to tmp[low]
    point = n - 9  # the decimal point's place after the first digit's
    if point <= -4:  # d[.ddd]e-XX
        buf[p] = tmp[n - 1]
        p += 1
        if digits > 1:
            buf[p] = 46
            p += 1
            for i in range(n - 2, low - 1, -1):
                buf[p] = tmp[i]
                p += 1
        exponent = 1 - point
        buf[p], buf[p + 1] = 101, 45  # "e-"
        buf[p + 2], buf[p + 3] = 48 + exponent // 10, 48 + exponent % 10
        return p + 4
    if point <= 0:  # 0.000ddd
        buf[p], buf[p + 1] = 48, 46
        p += 2
        for _ in range(-point):
            buf[p] = 48
            p += 1
        for i in range(n - 1, low - 1, -1):
            buf[p] = tmp[i]
            p += 1
        return p
    for i in range(n - 1, n - 1 - point, -1):  # the whole part (some of it may be zeros)
        buf[p] = tmp[i] if i >= low else 48
        p += 1
    buf[p] = 46
    p += 1
    if digits <= point:
        buf[p] = 48
        return p + 1
    for i in range(n - 1 - point, low - 1, -1):
        buf[p] = tmp[i]
        p += 1
    return p


@njit(cache=True)
def _put_wall(buf, p, a, e, n, wall_ns, walls, wall_at, tmp):
    if wall_ns[a, e] >= 0:
        return _put_nanoseconds(buf, p, wall_ns[a, e], tmp)
    k = a * n + e
    return _put(buf, p, walls, wall_at[k], wall_at[k + 1])


@njit(cache=True)
def write_batch(
    returns,
    ints,
    reached,
    reached_member,
    agents,
    keys,
    key_at,
    heads,
    head_at,
    wall_ns,
    walls,
    wall_at,
):
    """The numbers of a batch's texts, in one buffer.

    returns (A, n, 2) float64: each episode's env and received return (halves);
    ints (A, n, C) int64: episodes.csv's integer columns; the journal's members after the two
        returns are its first columns (member m is column m - 2);
    reached (A, n) bool, reached_member: the journal's `reached` list and its member's place;
    agents (A,) int64: the agents' numbers;
    keys, key_at: the journal's member names ('"env_return":' ...) concatenated, and where
        each starts (len(key_at) - 1 of them, in the journal's order);
    heads, head_at: each agent's "scenario,condition," as the csv writer writes it;
    wall_ns (A, n) int64: each episode's wall time in nanoseconds where it is a whole number
        of them (`wall_nanoseconds`), else -1 and its text in walls, wall_at: repr's text of
        those wall times, agent after agent (empty for the others).

    Returns the buffer and, per agent, where its members, its wall list and its rows start,
    and where its rows end: (A, 4) int64.
    """
    n_agents, n = returns.shape[0], returns.shape[1]
    n_ints = ints.shape[2]
    n_keys = len(key_at) - 1
    # A bound on the bytes: a number takes at most _DIGITS + 1 with its comma
    per_agent = len(keys) + 3 * n_keys + n_keys * n * (_DIGITS + 1)  # members
    per_agent += n * (2 * (_DIGITS + 1) + (2 + n_ints) * (_DIGITS + 1) + 4)  # rows' numbers
    size = n_agents * per_agent + 2 * (wall_at[-1] - wall_at[0]) + 2 * n_agents * n * 24
    size += n * (head_at[-1] - head_at[0])
    buf = np.empty(size, np.uint8)
    at = np.empty((n_agents, 4), np.int64)
    tmp = np.empty(_DIGITS, np.uint8)
    p = 0
    for a in range(n_agents):
        # the journal's episode members: two return lists, then the integer lists
        at[a, 0] = p
        for m in range(n_keys):
            if m:
                buf[p] = 44  # ","
                p += 1
            p = _put(buf, p, keys, key_at[m], key_at[m + 1])
            buf[p] = 91  # "["
            p += 1
            for e in range(n):
                if e:
                    buf[p] = 44
                    p += 1
                if m < 2:
                    p = _put_half(buf, p, returns[a, e, m], tmp)
                elif m == reached_member:
                    if reached[a, e]:
                        buf[p], buf[p + 1], buf[p + 2], buf[p + 3] = 116, 114, 117, 101
                        p += 4
                    else:
                        buf[p], buf[p + 1], buf[p + 2] = 102, 97, 108
                        buf[p + 3], buf[p + 4] = 115, 101
                        p += 5
                else:
                    p = _put_int(buf, p, ints[a, e, m - 2], tmp)
            buf[p] = 93  # "]"
            p += 1
        # the wall_seconds list
        at[a, 1] = p
        for e in range(n):
            if e:
                buf[p] = 44
                p += 1
            p = _put_wall(buf, p, a, e, n, wall_ns, walls, wall_at, tmp)
        # episodes.csv: scenario,condition,agent,episode,return,received,<ints>,wall\r\n
        at[a, 2] = p
        for e in range(n):
            p = _put(buf, p, heads, head_at[a], head_at[a + 1])
            p = _put_int(buf, p, agents[a], tmp)
            buf[p] = 44
            p = _put_int(buf, p + 1, e, tmp)
            for m in range(2):
                buf[p] = 44
                p = _put_half(buf, p + 1, returns[a, e, m], tmp)
            for c in range(n_ints):
                buf[p] = 44
                p = _put_int(buf, p + 1, ints[a, e, c], tmp)
            buf[p] = 44
            p = _put_wall(buf, p + 1, a, e, n, wall_ns, walls, wall_at, tmp)
            buf[p], buf[p + 1] = 13, 10  # "\r\n"
            p += 2
        at[a, 3] = p
    return buf[:p], at


def wall_nanoseconds(walls: np.ndarray) -> np.ndarray:
    """Per wall time, k where it is the double nearest k nanoseconds (0 <= k < 1e14: the
    learners round their wall times so), else -1 (it is written from repr's text)."""
    with np.errstate(over="ignore", invalid="ignore"):  # huge or NaN wall times: not exact
        k = np.rint(walls * 1e9)
        exact = ~np.signbit(walls) & (walls < WALL_LIMIT) & (k / 1e9 == walls)
    return np.where(exact, k, -1).astype(np.int64)


def warm_up() -> None:
    """Compile (or load from Numba's cache) `write_batch` in this process, so the workers a
    run forks next find it ready instead of each compiling it (seconds, on a new install)."""
    one, none = np.ones(1, np.int64), np.zeros(1, np.int64)
    write_batch(
        np.zeros((1, 1, 2)),
        np.zeros((1, 1, 1), np.int64),
        np.zeros((1, 1), np.bool_),
        2,
        none,
        np.frombuffer(b"a", np.uint8),
        np.array([0, 1], np.int64),
        np.frombuffer(b"x,", np.uint8),
        np.array([0, 2], np.int64),
        one.reshape(1, 1),
        np.zeros(0, np.uint8),
        np.zeros(2, np.int64),
    )
