"""The report's per-cell numbers read as arrays are the bits the per-agent loops gave.

The report and summary now read a cell's agents as one array (wall sums, step totals, the
step-limit count) and compute each cell's IQM interval on a worker beside its readings
(`results.cell_work`); these hold each to the per-agent form it replaced, hostile values
included, so summary.csv and report.md keep their bytes.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.experiment.readings import cell_items, cell_statistics
from dronecoach.experiment.reliability import aggregate
from dronecoach.experiment.results import (
    cell_aggregate,
    cell_work,
    sequential_sum,
    step_totals,
    wall_sums,
)
from dronecoach.experiment.step_limit import cut_off
from dronecoach.experiment.tasks import AgentResult, return_moments
from dronecoach.learning.qlearning import STATS, EpisodeTable
from dronecoach.parallel.local import ProcessExecutor, SerialExecutor

FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 5e-324, 1e300, -1e300, 2.0**53, 0.1, 1 / 3]),
)


def _agents(walls, steps, reached=None, returns=None):
    out = []
    for i, (w, s) in enumerate(zip(walls, steps, strict=True)):
        stats = np.zeros((len(s), len(STATS)))
        stats[:, STATS.index("steps")] = s
        if reached is not None:
            stats[:, STATS.index("reached")] = reached[i]
        if returns is not None:
            stats[:, STATS.index("env_return")] = returns[i]
        out.append(AgentResult("open", "c", i, EpisodeTable(stats), w, np.ones(1)))
    return out


@settings(max_examples=80, deadline=None)
@given(
    st.integers(1, 6).flatmap(
        lambda n: st.lists(st.lists(FLOATS, min_size=n, max_size=n), min_size=1, max_size=8)
    )
)
def test_wall_sums_are_pythons_sums(walls):
    """Each agent's wall sum and the cell's total are Python's sums of NumPy floats, bit for
    bit (NaN, infinities, -0.0 and huge values too)."""
    arrays = [np.array(w, np.float64) for w in walls]
    agents = _agents(arrays, [np.zeros(len(w)) for w in walls])
    got = wall_sums(agents)
    want = [float(sum(w)) for w in arrays]
    assert np.array_equal(np.array(got), np.array(want), equal_nan=True)
    # a NaN's sign is not part of IEEE 754's result (x86 keeps one operand's: which one
    # depends on how the compiler ordered an addition); every other value's sign is
    assert [_sign(x) for x in got] == [_sign(x) for x in want]
    total, expect = sequential_sum(got), float(sum(sum(w) for w in arrays))
    assert np.array_equal(total, expect, equal_nan=True) and _sign(total) == _sign(expect)


def _sign(x: float) -> bool | None:
    return None if np.isnan(x) else bool(np.signbit(x))


def test_wall_sums_of_lists_and_ragged_agents_take_the_loop():
    agents = _agents([[0.1, 0.2], np.array([0.3])], [np.zeros(2), np.zeros(1)])
    assert wall_sums(agents) == [float(sum([0.1, 0.2])), 0.3]


@settings(max_examples=60, deadline=None)
@given(
    agents=st.integers(1, 8),
    episodes=st.integers(0, 5),
    steps=st.lists(
        st.one_of(st.integers(0, 500), st.sampled_from([0.5, 2.0**60, 1e300])),
        min_size=40,
        max_size=40,
    ),
    max_steps=st.integers(1, 500),
)
def test_step_totals_and_cut_off_are_the_agents_own(agents, episodes, steps, max_steps):
    grid = np.array(steps[: agents * episodes], float).reshape(agents, episodes)
    reached = np.arange(grid.size).reshape(grid.shape) % 2.0  # every other episode reached
    group = _agents([np.zeros(episodes)] * agents, list(grid), reached)
    assert step_totals(group) == [int(a.column("steps").sum()) for a in group]
    hit = sum(
        int(np.count_nonzero((a.column("reached") == 0) & (a.column("steps") >= max_steps)))
        for a in group
    )
    assert cut_off(group, max_steps) == {"open": (hit, agents * episodes)}


@settings(max_examples=30, deadline=None)
@given(
    agents=st.integers(2, 40),
    episodes=st.integers(1, 30),
    scale=st.sampled_from([0.5, 1e-3, 1e6]),
    seed=st.integers(0, 2**32 - 1),
)
def test_cell_aggregate_is_the_reports_iqm(agents, episodes, scale, seed):
    """The IQM interval a worker computes from a cell's returns is the one the report
    computed from return_moments' agent means."""
    rng = np.random.default_rng(seed)
    returns = np.round(rng.normal(0, 1, (agents, episodes)) * scale * 2) / 2
    group = _agents([np.zeros(episodes)] * agents, [np.zeros(episodes)] * agents, None, returns)
    want = aggregate(np.array(return_moments(group)[0]), ("open", "c"))
    (item,) = cell_items(group)
    assert cell_aggregate("open", "c", item[2]) == want
    cell, agg = cell_work(item)
    assert agg == want
    again = cell_statistics(*item)
    assert cell.point == again.point
    assert all(
        np.array_equal(cell.replicates[k], again.replicates[k], equal_nan=True)
        for k in cell.replicates
    )


def _square(x: int) -> int:
    return x * x


def test_executors_start_then_wait_in_order():
    assert SerialExecutor().start(_square, [1, 2, 3])() == [1, 4, 9]
    with ProcessExecutor(2) as ex:
        wait = ex.start(_square, list(range(12)))
        assert ex.run(_square, [5]) == [25]  # the pool serves other work meanwhile
        assert wait() == [i * i for i in range(12)]
