"""Every reading of the paper's Table: the new spreads recomputed independently from
episodes.csv, the bootstrap's determinism, and the claim verdicts under a reading."""

import csv
import statistics
from collections import defaultdict

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.experiment import readings
from dronecoach.experiment.protocol import run_experiment
from dronecoach.experiment.readings import (
    FAILS,
    HOLDS,
    HOLDS_NOISY,
    PAPER_CLAIMS,
    Reading,
    cell_statistics,
    judge_claim,
    reading_fits,
)
from dronecoach.experiment.report import PAPER_TABLE
from dronecoach.experiment.results import write_results


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    from dronecoach.experiment.config import parse_config

    cfg = parse_config({"name": "tiny", "seed": 5, "agents": 4, "episodes": 6})
    out = tmp_path_factory.mktemp("run")
    write_results(run_experiment(cfg), out)
    return out


def test_summary_spreads_recomputed_from_episodes_csv(run_folder):
    """Plain-Python statistics over episodes.csv give every spread the summary reports."""
    returns = defaultdict(lambda: defaultdict(dict))
    with (run_folder / "episodes.csv").open() as f:
        for r in csv.DictReader(f):
            cell = returns[(r["scenario"], r["condition"])]
            cell[int(r["agent"])][int(r["episode"])] = (
                float(r["return"]),
                float(r["received_return"]),
            )
    with (run_folder / "summary.csv").open() as f:
        summary = {(r["scenario"], r["condition"]): r for r in csv.DictReader(f)}
    assert summary.keys() == returns.keys()
    for key, agents in returns.items():
        row = summary[key]
        for i, suffix in ((0, ""), (1, "_received")):
            per_agent = [[agents[a][e][i] for e in sorted(agents[a])] for a in sorted(agents)]
            curve = [statistics.fmean(col) for col in zip(*per_agent, strict=True)]
            flat = [v for history in per_agent for v in history]
            expected = {
                f"std_curve{suffix}": statistics.stdev(curve),
                f"std_episodes{suffix}": statistics.stdev(flat),
                "std_received" if suffix else "std_return": statistics.stdev(
                    [statistics.fmean(h) for h in per_agent]
                ),
                "mean_received" if suffix else "mean_return": statistics.fmean(flat),
            }
            for col, value in expected.items():
                assert float(row[col]) == pytest.approx(value, rel=1e-9, abs=1e-9), (key, col)
            lo, hi = float(row[f"std_curve{suffix}_low"]), float(row[f"std_curve{suffix}_high"])
            assert lo <= hi and lo >= 0
        assert float(row["mean_received"]) == float(row["mean_received_return"])


def test_bootstrap_is_seeded_by_names_and_matches_a_plain_loop():
    rng = np.random.default_rng(1)
    env = rng.normal(900, 50, size=(5, 7))
    received = env - 10
    a = cell_statistics("open", "autonomous", env, received, samples=300)
    b = cell_statistics("open", "autonomous", env, received, samples=300)
    c = cell_statistics("open", "policy_shaping", env, received, samples=300)
    np.testing.assert_array_equal(a.replicates["std_curve"], b.replicates["std_curve"])
    assert not np.array_equal(a.replicates["std_curve"], c.replicates["std_curve"])
    # The same resampled agents, one resample at a time, in plain Python.
    from dronecoach.experiment.readings import bootstrap_rng

    idx = bootstrap_rng("open", "autonomous").integers(0, 5, size=(300, 5))
    for k in (0, 17, 299):
        sample = [env[i] for i in idx[k]]
        curve = [statistics.fmean(col) for col in zip(*sample, strict=True)]
        assert a.replicates["std_curve"][k] == pytest.approx(statistics.stdev(curve))


def _whole_array_bootstrap(scenario, condition, env, received, samples):
    """The bootstrap as it was first written: every resample gathered at once into one
    (samples, agents, episodes) array. The chunked one must give the same bits."""
    from dronecoach.experiment.readings import SPREADS, bootstrap_rng, spread

    returns = {"env": np.asarray(env, float), "received": np.asarray(received, float)}
    n, e = returns["env"].shape
    idx = bootstrap_rng(scenario, condition).integers(0, n, size=(samples, n))
    defined = {"agents": n > 1, "curve": e > 1, "episodes": n * e > 1}
    reps = {}
    for measure, x in returns.items():
        boot = x[idx]
        reps[Reading(measure, "agents").mean_column] = boot.mean(axis=(1, 2))
        for kind in SPREADS:
            col = Reading(measure, kind).std_column
            reps[col] = spread(boot, kind) if defined[kind] else np.full(samples, np.nan)
    return reps


@settings(max_examples=40, deadline=None)
@given(
    agents=st.integers(1, 40),
    episodes=st.integers(1, 30),
    samples=st.integers(1, 120),
    chunk=st.integers(1, 4096),
    integral=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_chunked_bootstrap_gives_the_bits_of_the_whole_array(
    agents, episodes, samples, chunk, integral, seed
):
    """Any chunk size (from one resample per chunk up) gives exactly the replicates of the
    whole-array bootstrap: same draws, same reductions, so summary.csv never moves."""
    rng = np.random.default_rng(seed)
    env = rng.normal(900, 300, size=(agents, episodes))
    if integral:
        env = np.round(env * 2) / 2  # the grid's returns: multiples of 0.5
    received = env * 0.8 - rng.uniform(0, 1, size=env.shape)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(readings, "CHUNK_BYTES", chunk * 8)
        got = cell_statistics("open", "autonomous", env, received, samples=samples)
    want = _whole_array_bootstrap("open", "autonomous", env, received, samples)
    assert got.replicates.keys() == want.keys()
    for col, reps in want.items():
        np.testing.assert_array_equal(got.replicates[col], reps, err_msg=col)


@settings(max_examples=30, deadline=None)
@given(
    agents=st.integers(1, 30),
    episodes=st.integers(1, 20),
    samples=st.integers(1, 80),
    integral=st.booleans(),
    signed_zero=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_received_equal_to_env_gets_the_replicates_of_its_own_bootstrap(
    agents, episodes, samples, integral, signed_zero, seed
):
    """Without reward shaping received is env's copy: its replicates are copied from env's,
    and must be what bootstrapping it on its own gives. A -0.0 where env holds 0.0 is not the
    same bits, and goes its own way."""
    rng = np.random.default_rng(seed)
    env = rng.normal(900, 300, size=(agents, episodes))
    if integral:
        env = np.round(env * 2) / 2
    env[0, 0] = 0.0
    received = env.copy()
    if signed_zero:
        received[0, 0] = -0.0
    got = cell_statistics("open", "policy_shaping", env, received, samples=samples)
    want = _whole_array_bootstrap("open", "policy_shaping", env, received, samples)
    for col, reps in want.items():
        np.testing.assert_array_equal(got.replicates[col], reps, err_msg=col)
    assert got.point["mean_received"] == got.point["mean_return"]


@settings(max_examples=60, deadline=None)
@given(
    n=st.one_of(st.integers(0, 300), st.integers(300, 200_000)),
    scale=st.floats(1e-3, 1e9),
    seed=st.integers(0, 2**32 - 1),
)
def test_compiled_pairwise_sum_is_numpys_sum_bit_for_bit(n, scale, seed):
    """The compiled sums the bootstrap uses add in numpy's own pairwise order, for any length
    (blocks, halvings at multiples of 8) and values whose sums round."""
    from dronecoach.experiment.pairwise import gathered_std, gathered_sums, pairwise_sum

    rng = np.random.default_rng(seed)
    a = rng.normal(0, scale, size=(2, n))
    assert pairwise_sum(a[1], 0, n) == np.add.reduce(a[1])
    assert pairwise_sum(a.ravel(), n, n) == np.add.reduce(a, axis=1)[1]
    if n:
        x = a[:, : max(1, n // 50)].T.copy()  # (agents, episodes)
        idx = rng.integers(0, len(x), size=(3, len(x)))
        out = np.empty(3)
        gathered_sums(x, idx, out)
        np.testing.assert_array_equal(out, np.add.reduce(x[idx].reshape(3, -1), axis=1))
    if n > 1:  # the spread over resampled agents: numpy's std of the gathered rows
        idx = rng.integers(0, n, size=(3, n))
        out = np.empty(3)
        gathered_std(a[0], idx, out)
        assert out.tobytes() == a[0][idx].std(axis=-1, ddof=1).tobytes()


def test_bootstrap_memory_is_bounded_by_the_chunk():
    """The gather buffer holds at most CHUNK_BYTES whatever the resamples (one resample's
    returns when that is larger)."""
    assert readings.chunk_rows(20, 20) * 20 * 20 * 8 <= readings.CHUNK_BYTES
    assert readings.chunk_rows(2_000, 20) == readings.CHUNK_BYTES // (2_000 * 20 * 8)
    assert readings.chunk_rows(10**7, 20) == 1


def _cells(pattern, spread_of=None, noise=1.0, agents=20, episodes=20, seed=0):
    """Cells whose received mean is pattern[k][0] and whose mean curve rises linearly with
    standard deviation pattern[k][1]; agent noise is small. The environment's return of
    reward-shaped cells is 250 higher (no 800-for-1000 loss), so only `received` has the
    paper's order of means."""
    rng = np.random.default_rng(seed)
    cells = {}
    t = np.arange(episodes) - (episodes - 1) / 2
    for key, (mean, std) in pattern.items():
        curve = mean + t * std / np.std(t, ddof=1)
        x = curve + rng.normal(0, noise, size=(agents, episodes))
        cells[key] = cell_statistics(*key, x + (250 if "reward" in key[1] else 0), x)
    return cells


def test_a_world_with_the_papers_pattern_passes_every_claim_under_its_reading():
    cells = _cells(PAPER_TABLE)
    reading = Reading("received", "curve")
    for claim in PAPER_CLAIMS:
        for scenario in ("open", "pillars"):
            assert judge_claim(claim, scenario, reading, cells).verdict == HOLDS
    fits = reading_fits(cells, PAPER_TABLE)
    assert fits[0].reading == reading
    assert fits[0].claims_held == fits[0].claims_tested == 8
    assert fits[0].rank_spread == pytest.approx(1.0)


def test_claim_verdicts_follow_margins_and_noise():
    swapped = dict(PAPER_TABLE)
    # Open: reward shaping's spread far below policy + reward shaping's: the claim fails clearly.
    swapped[("open", "reward_shaping")] = (738.6, 10.0)
    cells = _cells(swapped)
    spread_claim = PAPER_CLAIMS[2]
    reading = Reading("received", "curve")
    v = judge_claim(spread_claim, "open", reading, cells)
    assert v.verdict == FAILS and v.extreme == "reward_shaping" and v.margin < 0
    # Nearly equal means under heavy agent noise: the order holds but only within noise.
    close = dict(PAPER_TABLE)
    close[("pillars", "autonomous")] = (979.0, 200.0)
    noisy = _cells(close, noise=60.0, agents=8)
    v = judge_claim(PAPER_CLAIMS[0], "pillars", Reading("received", "agents"), noisy)
    assert v.verdict in (HOLDS_NOISY, "fails (within noise)")
    assert v.margin_low < 0 < v.margin_high


def test_cells_on_workers_are_the_serial_cells():
    """The bootstrap of each cell on a process pool gives the serial replicates, in order."""
    from dronecoach.experiment.config import parse_config
    from dronecoach.experiment.readings import statistics_by_cell
    from dronecoach.parallel.local import ProcessExecutor

    agents = run_experiment(parse_config({"name": "tiny", "seed": 5, "agents": 4, "episodes": 6}))
    serial = statistics_by_cell(agents.agents)
    with ProcessExecutor(2) as executor:
        pooled = statistics_by_cell(agents.agents, executor)
    assert list(pooled) == list(serial)
    for key, cell in serial.items():
        assert pooled[key].point == cell.point
        for col, reps in cell.replicates.items():
            np.testing.assert_array_equal(pooled[key].replicates[col], reps)
