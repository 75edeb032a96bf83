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
PAIRS_COMPARED = 4096  # up to this many pairs, comparing each is quicker than sorting
POI_SAMPLES = 500  # the probability of improvement's resamples (a U statistic each): enough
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
        probs.append(_greater_pairs(a, b) / (len(a) * len(b)))
    return float(np.mean(probs))


def _greater_pairs(a: np.ndarray, b: np.ndarray) -> float:
    """The pairs (i, j) with a[i] > b[j], plus half those with a[i] == b[j]: counted on b
    sorted (n log m), the same integers as comparing every pair (n x m, which took minutes
    for `compare` of two 2,000-agent cells); every pair where a NaN would sort out of place,
    and for a few runs, where comparing them all is quicker."""
    if len(a) * len(b) <= PAIRS_COMPARED or np.isnan(a).any() or np.isnan(b).any():
        return (a[:, None] > b[None, :]).sum() + 0.5 * (a[:, None] == b[None, :]).sum()
    s, a = np.sort(b), np.sort(a)  # a sorted too: the same sums, searched in order
    below = np.searchsorted(s, a, "left")
    return below.sum() + 0.5 * (np.searchsorted(s, a, "right") - below).sum()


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
    (means,), (iqms,), _ = _resampled([x], rng_for("aggregate", *names), samples)
    out["mean_ci"] = _interval(means)
    out["iqm_ci"] = _interval(iqms)
    return out


def _resampled(
    scores: list[np.ndarray], rng: np.random.Generator, samples: int, keep: int = 0
) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Each resample's mean and IQM of every (runs, tasks) array of `scores`, all drawn with
    the same stratified indices (`scores` share a shape: paired), and the first `keep`
    resamples' indices. A chunk of resamples at a time: the generator's stream is the same
    however it is cut, and each resample is reduced on its own row, so these are the whole
    array's bits in AGGREGATE_BYTES of draws, and per array of scores as much again of
    gathered scores and of the draws' flat places, and a quarter of it of 16-bit ranks (where
    the array is sorted by rank, `_ranked`)."""
    n, tasks = scores[0].shape
    rows = max(1, AGGREGATE_BYTES // (8 * n * tasks))
    means = [np.empty(samples) for _ in scores]
    iqms = [np.empty(samples) for _ in scores]
    kept = [np.empty((0, n, tasks), np.int64)]
    ranked = [_ranked(x) for x in scores]
    for start in range(0, samples, rows):
        stop = min(start + rows, samples)
        idx = stratified_indices(n, tasks, rng, stop - start)
        pos = None  # the draws' places in the pooled scores, for the arrays sorted by rank
        if any(r is not None for r in ranked):
            pos = (idx if tasks == 1 else idx * tasks + np.arange(tasks)).reshape(stop - start, -1)
        for x, mean, middle, by_rank in zip(scores, means, iqms, ranked, strict=True):
            if by_rank is None:
                flat = _take(x, idx).reshape(stop - start, -1)
                mean[start:stop] = flat.mean(axis=1)
                middle[start:stop] = iqm(flat, axis=1)
                continue
            values, in_order, rank = by_rank  # the same bits (tests/test_reliability.py)
            mean[start:stop] = values[pos].mean(axis=1)  # _take(x, idx)'s flat rows
            places = rank[pos]
            places.sort(axis=1, kind="stable")  # 16-bit integers: a radix sort
            cut = int(0.25 * places.shape[1])
            middle[start:stop] = in_order[places[:, cut : places.shape[1] - cut]].mean(axis=1)
        if start < keep:
            kept.append(idx[: keep - start])
    return means, iqms, np.concatenate(kept)


def _ranked(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(x's pooled values, the same sorted, each value's place among them as a 16-bit
    integer), so that a resample is sorted by sorting its places: numpy sorts 16-bit
    integers by radix, O(n), where np.sort on the values compares, O(n log n) (at 2,000
    agents a cell's IQM interval spent 0.14 of its 0.20 CPU-s sorting). Equal values have
    equal bits wherever their ties fall, so the sorted resample is np.sort's; None (np.sort
    stays) where that could fail, a NaN or a -0.0 among the values, or where places need
    more than 16 bits."""
    values = np.ascontiguousarray(x, float).ravel()
    if values.size > 2**16 or np.isnan(values).any() or np.signbit(values[values == 0]).any():
        return None
    order = np.argsort(values, kind="stable")
    rank = np.empty(values.size, np.uint16)
    rank[order] = np.arange(values.size)
    return values, values[order], rank


# The draws of one chunk of resamples (aggregate, difference): small enough to stay in a
# core's cache (a 20,000-agent cell's 2,000 resamples in one array were 320 MB of indices).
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
        keep = min(samples, POI_SAMPLES)
        if paired:  # the per-agent pairs resampled together
            (mean_a, mean_b), (iqm_a, iqm_b), ia = _resampled([a, b], rng, samples, keep)
            ib = ia
        else:  # A's resamples first, then B's, from one stream
            (mean_a,), (iqm_a,), ia = _resampled([a], rng, samples, keep)
            (mean_b,), (iqm_b,), ib = _resampled([b], rng, samples, keep)
        mean_ci = _interval(mean_b - mean_a)
        iqm_ci = _interval(iqm_b - iqm_a)
        tasks = np.arange(a.shape[1])  # x[i[s], tasks] is take_along_axis(x, i[s], axis=0)
        poi = [probability_of_improvement(b[ib[s], tasks], a[ia[s], tasks]) for s in range(keep)]
        poi_ci = _interval(np.array(poi))
    return Difference(
        paired,
        Estimate(point_mean, *mean_ci),
        Estimate(point_iqm, *iqm_ci),
        Estimate(point_poi, *poi_ci),
        (len(a), len(b)),
    )
