"""The rliable-style estimators against scipy's definitions, and their invariants."""

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dronecoach.experiment import reliability as rel
from dronecoach.experiment.reliability import (
    aggregate,
    difference,
    iqm,
    probability_of_improvement,
)

scores = arrays(
    float, st.tuples(st.integers(1, 12), st.integers(1, 3)), elements=st.floats(-1e3, 1e3)
)


@given(scores)
@settings(max_examples=60, deadline=None)
def test_iqm_is_scipys_trimmed_mean(x):
    assert np.isclose(iqm(x), scipy.stats.trim_mean(x, 0.25, axis=None))


@given(scores, st.floats(-50, 50))
@settings(max_examples=40, deadline=None)
def test_probability_of_improvement_is_the_u_statistic(x, shift):
    y = x + shift + np.linspace(0, 1, x.size).reshape(x.shape)
    ours = probability_of_improvement(y, x)
    ref = []
    for t in range(x.shape[1]):
        if np.array_equal(y[:, t], x[:, t]):
            ref.append(0.5)
        else:
            u, _ = scipy.stats.mannwhitneyu(y[:, t], x[:, t], alternative="greater")
            ref.append(u / (len(x) * len(x)))
    assert np.isclose(ours, np.mean(ref))
    assert np.isclose(ours + probability_of_improvement(x, y), 1.0)


def test_paired_difference_sees_what_unpaired_cannot():
    rng = np.random.default_rng(1)
    base = rng.normal(900, 80, size=20)  # agents differ a lot, the treatment adds 10 to each
    treated = base + 10 + rng.normal(0, 1, size=20)
    paired = difference(base, treated, True, ("t",))
    unpaired = difference(base, treated, False, ("t",))
    assert paired.verdict == "higher" and paired.mean.low > 0
    assert unpaired.verdict == "no clear difference"
    assert np.isclose(paired.mean.value, unpaired.mean.value)


def test_intervals_are_seeded_by_name_and_need_two_runs():
    x = np.arange(10.0)
    assert aggregate(x, ("a",)) == aggregate(x, ("a",))
    one = aggregate(np.array([5.0]), ("a",))
    assert np.isnan(one["std"]) and all(np.isnan(one["mean_ci"]))
    d = difference(np.array([1.0]), np.array([2.0]), True, ("a",))
    assert d.verdict == "too few agents to tell" and d.mean.show() == "1.0 [n/a]"


@settings(max_examples=40, deadline=None)
@given(
    runs=st.integers(2, 60),
    tasks=st.integers(1, 3),
    samples=st.integers(1, 90),
    chunk=st.integers(1, 5000),
    ties=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_aggregate_in_chunks_gives_the_whole_arrays_intervals(
    runs, tasks, samples, chunk, ties, seed
):
    """Any chunk of resamples (from one per chunk up) gives the bits of drawing them all in
    one array: the report's IQM and mean intervals never move with the memory bound."""
    rng = np.random.default_rng(seed)
    x = rng.normal(900, 300, size=(runs, tasks))
    if ties:
        x = np.round(x / 100) * 100
    names = ("open", "autonomous")
    boot = np.take_along_axis(
        x[None], rel.stratified_indices(runs, tasks, rel.rng_for("aggregate", *names), samples), 1
    ).reshape(samples, -1)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rel, "AGGREGATE_BYTES", chunk * 8)
        got = rel.aggregate(x, names, samples=samples)
    assert got["mean_ci"] == rel._interval(boot.mean(axis=1))
    assert got["iqm_ci"] == rel._interval(rel.iqm(boot, axis=1))


values = st.one_of(
    st.sampled_from([0.0, -0.0, 1.0, -1.0, float("inf"), float("-inf"), float("nan")]),
    st.floats(-5, 5),
    st.integers(-3, 3).map(float),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(values, min_size=1, max_size=40), st.lists(values, min_size=1, max_size=40))
def test_greater_pairs_counts_what_comparing_every_pair_counts(a, b):
    """Counting on sorted scores gives the bits of comparing each pair, with ties, signed
    zeros, infinities and NaN (which compares false with everything)."""
    a, b = np.array(a), np.array(b)
    every = (a[:, None] > b[None, :]).sum() + 0.5 * (a[:, None] == b[None, :]).sum()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rel, "PAIRS_COMPARED", 0)  # these are few: count them on sorted scores
        assert rel._greater_pairs(a, b) == every


@settings(max_examples=40, deadline=None)
@given(
    runs=st.integers(2, 30),
    other=st.integers(2, 30),
    tasks=st.integers(1, 3),
    samples=st.integers(1, 60),
    chunk=st.integers(1, 3000),
    paired=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_difference_in_chunks_gives_the_whole_arrays_intervals(
    runs, other, tasks, samples, chunk, paired, seed
):
    """`compare`'s intervals drawn a chunk at a time are those of drawing every resample in
    one array (A's, then B's unless paired), whatever the chunk."""
    rng = np.random.default_rng(seed)
    a = np.round(rng.normal(900, 300, size=(runs, tasks)) / 50) * 50
    b = np.round(rng.normal(950, 300, size=(runs if paired else other, tasks)) / 50) * 50
    names = ("open", "both", "return")
    draw = rel.rng_for("difference", *names)
    ia = rel.stratified_indices(len(a), tasks, draw, samples)
    ib = ia if paired else rel.stratified_indices(len(b), tasks, draw, samples)
    ba = np.take_along_axis(a[None], ia, 1).reshape(samples, -1)
    bb = np.take_along_axis(b[None], ib, 1).reshape(samples, -1)
    poi = [
        rel.probability_of_improvement(
            np.take_along_axis(b, ib[s], axis=0), np.take_along_axis(a, ia[s], axis=0)
        )
        for s in range(min(samples, 500))
    ]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rel, "AGGREGATE_BYTES", chunk * 8)
        got = rel.difference(a, b, paired, names, samples=samples)
    assert (got.mean.low, got.mean.high) == rel._interval(bb.mean(axis=1) - ba.mean(axis=1))
    assert (got.iqm.low, got.iqm.high) == rel._interval(rel.iqm(bb, axis=1) - rel.iqm(ba, axis=1))
    assert (got.improvement.low, got.improvement.high) == rel._interval(np.array(poi))


@settings(max_examples=80, deadline=None)
@given(
    x=st.one_of(
        arrays(
            float,
            st.tuples(st.integers(2, 40), st.integers(1, 3)),
            elements=st.one_of(values, st.floats(-1e300, 1e300)),
        ),
        st.tuples(st.integers(2, 400), st.integers(1, 3), st.integers(0, 2**32 - 1)).map(
            lambda s: np.random.default_rng(s[2]).normal(900, 300, s[:2])
        ),
    ),
    samples=st.integers(1, 40),
    seed=st.integers(0, 2**32 - 1),
)
def test_resamples_sorted_by_rank_are_np_sorts_bits(x, samples, seed):
    """Each resample's mean and IQM, its draws sorted by their places among the scores, are
    the bits of np.sort on the gathered scores: for hostile values (ties, infinities, NaN
    and -0.0, which keep np.sort) and for scores like a cell's."""
    idx = rel.stratified_indices(*x.shape, np.random.default_rng(seed), samples)
    boot = np.take_along_axis(x[None], idx, 1).reshape(samples, -1)
    with np.errstate(invalid="ignore"):
        (means,), (iqms,), _ = rel._resampled([x], np.random.default_rng(seed), samples)
        assert means.tobytes() == boot.mean(axis=1).tobytes()
        assert iqms.tobytes() == rel.iqm(boot, axis=1).tobytes()
