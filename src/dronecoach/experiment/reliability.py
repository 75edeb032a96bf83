"""Statistics the field now asks of RL results (Agarwal et al., NeurIPS 2021, "Deep RL at the
Edge of the Statistical Precipice"; its library `rliable`): the interquartile mean (IQM),
stratified-bootstrap intervals, the probability of improvement, and differences of two
results, paired where the agents' seeds match.

A *score* is one agent's mean episode return (one run, in rliable's words); a *task* is a
scenario. Scores come as (agents, tasks) arrays. The estimators follow `rliable.metrics`
(IQM = `scipy.stats.trim_mean(x, 0.25)` over every score; the probability of improvement =
the Mann-Whitney U statistic over n*m per task, averaged over tasks, 0.5 where both are
equal) and are written here with numpy: rliable itself pulls in arch, pandas, seaborn and
absl-py, too much for five estimators (tests/test_reliability.py checks ours against scipy).
Bootstrap draws are seeded by name, so the same scores always give the same intervals.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

SAMPLES = 2000
SEED = 20211  # with the names of what is compared
LEVEL = 0.95


def rng_for(*names: str) -> np.random.Generator:
    """A generator keyed by names (scenario, condition, run labels), never by order."""
    key = tuple(zlib.crc32(n.encode()) for n in names)
    return np.random.default_rng(np.random.SeedSequence(SEED, spawn_key=key))


def iqm(scores: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle half (25 % trimmed from each end, as
    scipy.stats.trim_mean cuts: int(0.25 n) values per side). axis=None pools every score."""
    x = np.asarray(scores, float)
    if axis is None:
        x, axis = x.reshape(-1), 0
    x = np.sort(np.moveaxis(x, axis, -1), axis=-1)
    n = x.shape[-1]
    k = int(0.25 * n)
    out = x[..., k : n - k].mean(axis=-1)
    return float(out) if np.ndim(out) == 0 else out


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) of two (runs, tasks) score arrays, averaged over tasks (ties count 1/2)."""
    x, y = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(y, float))
    probs = []
    for t in range(x.shape[1]):
        a, b = x[:, t], y[:, t]
        if np.array_equal(a, b):
            probs.append(0.5)
            continue
        greater = (a[:, None] > b[None, :]).sum() + 0.5 * (a[:, None] == b[None, :]).sum()
        probs.append(greater / (len(a) * len(b)))
    return float(np.mean(probs))


def _interval(reps: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    reps = np.asarray(reps, float)
    if reps.size == 0 or not np.isfinite(reps).all():
        return float("nan"), float("nan")
    lo, hi = np.quantile(reps, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def stratified_indices(n: int, tasks: int, rng: np.random.Generator, samples: int) -> np.ndarray:
    """(samples, n, tasks) row indices: runs resampled with replacement within each task."""
    return rng.integers(0, n, size=(samples, n, tasks))


def _take(scores: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Resampled copies of (runs, tasks) scores: (samples, runs, tasks)."""
    return np.take_along_axis(scores[None, :, :], idx, axis=1)


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95 % interval (nan where too few runs to have one)."""

    value: float
    low: float
    high: float

    def show(self, digits: int = 1) -> str:
        if not np.isfinite(self.value):
            return "n/a"
        if not (np.isfinite(self.low) and np.isfinite(self.high)):
            return f"{self.value:.{digits}f} [n/a]"
        return f"{self.value:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def aggregate(scores: np.ndarray, names: tuple[str, ...], samples: int = SAMPLES) -> dict:
    """Mean, std, IQM of (runs, tasks) scores with stratified-bootstrap 95 % intervals."""
    x = np.asarray(scores, float)
    if x.ndim == 1:
        x = x[:, None]
    n, tasks = x.shape
    out = {"runs": n, "mean": float(x.mean()), "iqm": iqm(x)}
    out["std"] = float(x.std(ddof=1)) if n * tasks > 1 else float("nan")
    if n < 2:
        out["mean_ci"] = out["iqm_ci"] = (float("nan"), float("nan"))
        return out
    # A chunk of resamples at a time: the generator's stream is the same however it is cut,
    # and each resample's mean and IQM are reduced on its own row, so the intervals are the
    # whole array's bits in AGGREGATE_BYTES of draws (and as much again of gathered scores).
    rng = rng_for("aggregate", *names)
    rows = max(1, AGGREGATE_BYTES // (8 * n * tasks))
    means, iqms = np.empty(samples), np.empty(samples)
    for start in range(0, samples, rows):
        stop = min(start + rows, samples)
        flat = _take(x, stratified_indices(n, tasks, rng, stop - start)).reshape(stop - start, -1)
        means[start:stop] = flat.mean(axis=1)
        iqms[start:stop] = iqm(flat, axis=1)
    out["mean_ci"] = _interval(means)
    out["iqm_ci"] = _interval(iqms)
    return out


# The draws of one chunk of `aggregate`'s resamples: small enough to stay in a core's cache
# (a 20,000-agent cell's 2,000 resamples as one array were 320 MB of indices, and slower).
AGGREGATE_BYTES = 2**20


@dataclass(frozen=True)
class Difference:
    """B minus A of one statistic, with how it was bootstrapped."""

    paired: bool
    mean: Estimate  # difference of means (paired: mean of per-agent differences)
    iqm: Estimate  # difference of IQMs
    improvement: Estimate  # P(B > A)
    runs: tuple[int, int]

    @property
    def verdict(self) -> str:
        lo, hi = self.mean.low, self.mean.high
        if not (np.isfinite(lo) and np.isfinite(hi)):
            return "too few agents to tell"
        if lo > 0:
            return "higher"
        if hi < 0:
            return "lower"
        return "no clear difference"


def difference(
    a: np.ndarray, b: np.ndarray, paired: bool, names: tuple[str, ...], samples: int = SAMPLES
) -> Difference:
    """B minus A of (runs, tasks) scores. Paired (agent i of A and of B share a seed): the
    per-agent differences are resampled together; unpaired: each side resampled on its own,
    stratified by task. The probability of improvement P(B > A) is rliable's."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    a, b = (a[:, None] if a.ndim == 1 else a), (b[:, None] if b.ndim == 1 else b)
    if paired and a.shape != b.shape:
        raise ValueError(f"paired scores must have one shape, got {a.shape} and {b.shape}")
    point_mean = float(b.mean() - a.mean())
    point_iqm = iqm(b) - iqm(a)
    point_poi = probability_of_improvement(b, a)
    nan = (float("nan"), float("nan"))
    if min(len(a), len(b)) < 2:
        mean_ci = iqm_ci = poi_ci = nan
    else:
        rng = rng_for("difference", *names)
        ia = stratified_indices(len(a), a.shape[1], rng, samples)
        ib = ia if paired else stratified_indices(len(b), b.shape[1], rng, samples)
        ba, bb = _take(a, ia).reshape(samples, -1), _take(b, ib).reshape(samples, -1)
        mean_ci = _interval(bb.mean(axis=1) - ba.mean(axis=1))
        iqm_ci = _interval(iqm(bb, axis=1) - iqm(ba, axis=1))
        poi = [
            probability_of_improvement(
                np.take_along_axis(b, ib[s], axis=0), np.take_along_axis(a, ia[s], axis=0)
            )
            for s in range(min(samples, 500))  # the U statistic per resample: 500 suffice
        ]
        poi_ci = _interval(np.array(poi))
    return Difference(
        paired,
        Estimate(point_mean, *mean_ci),
        Estimate(point_iqm, *iqm_ci),
        Estimate(point_poi, *poi_ci),
        (len(a), len(b)),
    )
