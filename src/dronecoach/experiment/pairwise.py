"""NumPy's pairwise summation, compiled, for the bootstrap's gathered sums (`readings`).

`np.add.reduce` over a contiguous row of float64 does not add left to right: it adds blocks
of up to 128 values with eight running sums and halves longer rows recursively (NumPy's
`pairwise_sum`). The bootstrap's spread over all episodes is a sum of squared deviations in
that order, so a faster form must keep the order to keep the bits. `pairwise_sum` is that
order; `squared_deviation_sums` and `gathered_sums` gather each resampled row into a reused
buffer and sum it so, in one compiled pass per resample instead of four array passes.
`tests/test_readings.py` holds them to NumPy's own reductions, bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

BLOCK = 128  # NumPy's PW_BLOCKSIZE
# Indices are cast to unsigned where they are used: Numba then skips the negative-index
# check of every access, which kept these loops from running at twice the speed (the same
# additions in the same order, so the same bits).
U = np.uint64


@njit(cache=True)
def _block_sum(a, lo, n):
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[U(lo + i)]
        return res
    r0, r1, r2, r3 = a[U(lo)], a[U(lo + 1)], a[U(lo + 2)], a[U(lo + 3)]
    r4, r5, r6, r7 = a[U(lo + 4)], a[U(lo + 5)], a[U(lo + 6)], a[U(lo + 7)]
    i = 8
    end = n - (n % 8)
    while i < end:
        b = lo + i
        r0 += a[U(b)]
        r1 += a[U(b + 1)]
        r2 += a[U(b + 2)]
        r3 += a[U(b + 3)]
        r4 += a[U(b + 4)]
        r5 += a[U(b + 5)]
        r6 += a[U(b + 6)]
        r7 += a[U(b + 7)]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[U(lo + i)]
        i += 1
    return res


@njit(cache=True)
def pairwise_sum(a, lo, n):
    """a[lo:lo + n] summed in NumPy's pairwise order: blocks of at most 128, longer runs cut
    in halves at a multiple of 8 and the halves' sums added. Without recursion (Numba's cache
    does not keep recursive functions): a stack of runs and one of their sums; a run is
    split when first met and its halves' sums added when met again (addition commutes, so
    which half is summed first does not change a bit)."""
    if n <= BLOCK:
        return _block_sum(a, lo, n)
    size = 130  # 2 x the depth (< 64 halvings) + 1
    los = np.empty(size, np.int64)
    ns = np.empty(size, np.int64)
    split = np.zeros(size, np.bool_)
    sums = np.empty(size, np.float64)
    los[0], ns[0] = lo, n
    top, held = 1, 0
    while top > 0:
        i = top - 1
        m = ns[i]
        if m <= BLOCK:
            sums[held] = _block_sum(a, los[i], m)
            held += 1
            top -= 1
        elif not split[i]:
            split[i] = True
            half = m // 2
            half -= half % 8
            los[top], ns[top], split[top] = los[i], half, False
            los[top + 1], ns[top + 1], split[top + 1] = los[i] + half, m - half, False
            top += 2
        else:
            held -= 1
            sums[held - 1] = sums[held - 1] + sums[held]
            top -= 1
    return sums[0]


@njit(cache=True)
def squared_deviation_sums(x, idx, means, out):
    """out[r] = np.add.reduce((x[idx[r]].ravel() - means[r]) ** 2): the bootstrap's sum of
    squared deviations of resample r over all its agents' episodes, in NumPy's order."""
    rows, agents = idx.shape
    episodes = x.shape[1]
    buf = np.empty(agents * episodes)
    rows_of = buf.reshape((agents, episodes))  # a view: row j holds resampled agent j
    for r in range(rows):
        m = means[r]
        for j in range(agents):  # a row at a time: vectorised, 25 % quicker than a flat count
            a = idx[r, j]
            for e in range(episodes):
                d = x[a, e] - m
                rows_of[j, e] = d * d
        out[r] = pairwise_sum(buf, 0, agents * episodes)


@njit(cache=True)
def gathered_std(values, idx, out):
    """out[r] = values[idx[r]].std(ddof=1): NumPy's two-pass `_var` on each gathered row (its
    pairwise sum for the mean, the squared deviations, their pairwise sum over n - 1, the
    square root), without gathering the rows into an array first."""
    rows, n = idx.shape
    buf = np.empty(n)
    for r in range(rows):
        for j in range(n):
            buf[U(j)] = values[U(idx[r, j])]
        mean = pairwise_sum(buf, 0, n) / n
        for j in range(n):
            d = buf[U(j)] - mean
            buf[U(j)] = d * d
        out[r] = np.sqrt(pairwise_sum(buf, 0, n) / (n - 1))


@njit(cache=True)
def gathered_sums(x, idx, out):
    """out[r] = np.add.reduce(x[idx[r]].ravel()), in NumPy's order."""
    rows, agents = idx.shape
    episodes = x.shape[1]
    buf = np.empty(agents * episodes)
    rows_of = buf.reshape((agents, episodes))
    for r in range(rows):
        for j in range(agents):
            a = idx[r, j]
            for e in range(episodes):
                rows_of[j, e] = x[a, e]
        out[r] = pairwise_sum(buf, 0, agents * episodes)


@njit(cache=True)
def resampled_sums(x, idx, curve, total):
    """curve[r] = x[idx[r]].sum(axis=0) and total[r] = x[idx[r]].sum(), added in draw order:
    only where every sum of x is exact (`readings.sums_are_exact`), so any order gives numpy's
    bits; no matrix product (a threaded BLAS spins on small products)."""
    rows, agents = idx.shape
    episodes = x.shape[1]
    sums = np.empty(x.shape[0])
    for a in range(x.shape[0]):
        s = 0.0
        for e in range(episodes):
            s += x[a, e]
        sums[a] = s
    for r in range(rows):
        t = 0.0
        for e in range(episodes):
            curve[r, e] = 0.0
        for j in range(agents):
            a = idx[r, j]
            for e in range(episodes):
                curve[r, e] += x[a, e]
            t += sums[a]
        total[r] = t
