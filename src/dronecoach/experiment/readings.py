"""The paper's statistics, every reading: which return is averaged and which spread is meant.

The paper's Table gives an "average and standard deviation of the reward obtained by the
agents" without saying which. A *reading* is one answer:

- measure: `env` (the environment's return, the task measure) or `received` (what the agent
  was given after reward shaping replaced rewards; the paper's remark that reward-shaping
  agents score lower "because ... perfect is 800" points here);
- spread: `agents` (sample std over agents of each agent's mean return: today's `std_return`),
  `curve` (sample std over episodes of the mean learning curve, i.e. of the per-episode mean
  over agents: high when the curve starts low and rises) or `episodes` (sample std over every
  agent x episode return).

The mean is the same for every spread (a balanced agents x episodes design). Intervals come
from a percentile bootstrap over agents (whole learning histories resampled with
replacement, so a curve's episodes stay together), vectorised over chunks of resamples (in
bounded memory: `CHUNK_BYTES`), seeded by the scenario and condition names: the same episodes
always give the same intervals.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

BOOTSTRAP_SAMPLES = 2000
BOOTSTRAP_SEED = 20220  # with the cell's names; intervals are a function of the episodes alone
LEVEL = 0.95
MEASURES = ("env", "received")
SPREADS = ("agents", "curve", "episodes")
# The paper's four conditions, in its Table's order.
PAPER_CONDITIONS = ("autonomous", "policy_shaping", "reward_shaping", "policy_and_reward_shaping")


@dataclass(frozen=True)
class Reading:
    """One reading of the paper's Table: a measure and a spread."""

    measure: str
    spread: str

    @property
    def mean_column(self) -> str:
        return "mean_return" if self.measure == "env" else "mean_received"

    @property
    def std_column(self) -> str:
        base = {"agents": "std", "curve": "std_curve", "episodes": "std_episodes"}[self.spread]
        if self.spread == "agents":
            return "std_return" if self.measure == "env" else "std_received"
        return base if self.measure == "env" else f"{base}_received"

    @property
    def label(self) -> str:
        what = "environment" if self.measure == "env" else "received"
        how = {"agents": "over agents", "curve": "of the mean curve", "episodes": "over episodes"}
        return f"{what} return, spread {how[self.spread]}"

    @property
    def short(self) -> str:
        return f"{self.measure}/{self.spread}"


READINGS = tuple(Reading(m, s) for m in MEASURES for s in SPREADS)
TODAY = Reading("env", "agents")  # what the summary reported before readings existed


def spread(x: np.ndarray, kind: str) -> np.ndarray:
    """The spread `kind` of returns x shaped (..., agents, episodes), over the last two axes."""
    if kind == "agents":
        return x.mean(axis=-1).std(axis=-1, ddof=1)
    if kind == "curve":
        return x.mean(axis=-2).std(axis=-1, ddof=1)
    if kind == "episodes":
        flat = x.reshape(*x.shape[:-2], -1)
        return flat.std(axis=-1, ddof=1)
    raise ValueError(f"unknown spread {kind!r}; one of {SPREADS}")


@dataclass
class CellStatistics:
    """Point estimates and bootstrap replicates of one scenario x condition, every reading."""

    scenario: str
    condition: str
    returns: dict[str, np.ndarray]  # measure -> (agents, episodes)
    point: dict[str, float]  # column -> value
    replicates: dict[str, np.ndarray]  # column -> (BOOTSTRAP_SAMPLES,)

    def interval(self, column: str, level: float = LEVEL) -> tuple[float, float]:
        """Percentile bootstrap interval of a column (nan, nan with one agent)."""
        reps = self.replicates[column]
        if not np.isfinite(reps).all():
            return float("nan"), float("nan")
        lo, hi = np.quantile(reps, [(1 - level) / 2, (1 + level) / 2])
        return float(lo), float(hi)


def bootstrap_rng(scenario: str, condition: str) -> np.random.Generator:
    key = (zlib.crc32(scenario.encode()), zlib.crc32(condition.encode()))
    return np.random.default_rng(np.random.SeedSequence(BOOTSTRAP_SEED, spawn_key=key))


def cell_statistics(
    scenario: str,
    condition: str,
    env: np.ndarray,
    received: np.ndarray,
    samples: int = BOOTSTRAP_SAMPLES,
) -> CellStatistics:
    """Every reading's mean and spread of one cell, from its (agents, episodes) returns.

    The resamples are drawn and evaluated a chunk at a time (`chunk_rows`): the generator's
    stream is the same however it is cut, and each resample goes through the same numpy
    reductions as the whole (samples, agents, episodes) array would, so the replicates are
    the same bits in bounded memory.
    """
    returns = {
        "env": np.ascontiguousarray(env, float),
        "received": np.ascontiguousarray(received, float),
    }
    agents, episodes = returns["env"].shape
    rng = bootstrap_rng(scenario, condition)
    defined = {"agents": agents > 1, "curve": episodes > 1, "episodes": agents * episodes > 1}
    point: dict[str, float] = {}
    reps: dict[str, np.ndarray] = {}
    for measure, x in returns.items():
        point[Reading(measure, "agents").mean_column] = float(x.mean())
        for kind in SPREADS:
            point[Reading(measure, kind).std_column] = (
                float(spread(x, kind)) if defined[kind] else 0.0
            )
        for col in (Reading(measure, "agents").mean_column, *_spread_columns(measure)):
            reps[col] = np.full(samples, np.nan)
    # Without reward shaping what the agents received is what the world paid, bit for bit:
    # its replicates are env's (the same draws of the same values), so they are copied.
    same = _same_bits(returns["env"], returns["received"])
    resampled = {"env": returns["env"]} if same else returns
    agent_means = {m: x.mean(axis=-1) for m, x in resampled.items()}
    exact = {m: sums_are_exact(x) for m, x in resampled.items()}
    if all(exact.values()):  # nothing is gathered: a chunk holds its draws and their sums
        rows = max(1, CHUNK_BYTES // max(1, agents * 8))
        buffer = np.empty((0, agents, episodes))
    else:
        rows = chunk_rows(agents, episodes)
        buffer = np.empty((min(rows, samples), agents, episodes))  # gathered returns, reused
    for start in range(0, samples, rows):
        stop = min(start + rows, samples)
        idx = rng.integers(0, agents, size=(stop - start, agents))
        for measure, x in resampled.items():
            chunk = {c: r[start:stop] for c, r in reps.items()}
            boot = buffer[: stop - start]
            _resample(measure, x, agent_means[measure], idx, boot, exact[measure], defined, chunk)
    if same:
        env_columns = (Reading("env", "agents").mean_column, *_spread_columns("env"))
        received_columns = (Reading("received", "agents").mean_column, *_spread_columns("received"))
        for env_column, column in zip(env_columns, received_columns, strict=True):
            reps[column][:] = reps[env_column]
    return CellStatistics(scenario, condition, returns, point, reps)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two float arrays hold the same bits (-0.0 is not 0.0; a NaN equals itself)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


# The gather buffer of one chunk of resamples (see chunk_rows): small enough to stay in a
# core's cache, which makes a chunk's passes over it about twice as fast as 4 MiB chunks.
CHUNK_BYTES = 2**20


def chunk_rows(agents: int, episodes: int) -> int:
    """Resamples per chunk: as many as fit CHUNK_BYTES of gathered returns (at least one).

    The bootstrap holds this buffer, one temporary of its size, and the chunk's indices
    (agents x 8 bytes per resample), whatever the number of resamples."""
    return max(1, CHUNK_BYTES // max(1, agents * episodes * 8))


def _spread_columns(measure: str) -> list[str]:
    return [Reading(measure, kind).std_column for kind in SPREADS]


def sums_are_exact(x: np.ndarray) -> bool:
    """Whether every sum of values of x is exact in float64, in any order: all are multiples
    of 2**-8 (the grid's returns are multiples of 0.5) and no sum can reach 2**53."""
    scaled = x * 256.0
    if x.size == 0 or not np.all(np.rint(scaled) == scaled):
        return False
    return x.size * float(np.abs(scaled).max()) < 2.0**52  # an agent drawn every time


def _resample(
    measure: str,
    x: np.ndarray,
    agent_means: np.ndarray,
    idx: np.ndarray,
    boot: np.ndarray,
    exact: bool,
    defined: dict[str, bool],
    out: dict[str, np.ndarray],
) -> None:
    """One chunk of resamples of one measure into `out` (views of the replicates).

    The operations are numpy's own for x[idx].mean((1, 2)) and `spread`, row by row: an
    agent's mean is the same whether gathered before or after, and the flat mean and variance
    are numpy's two-pass `_var`, done in place on the gathered chunk. Where sums are `exact`
    in any order, the sums over resampled agents (curve, mean) are added in draw order by a
    compiled loop (`pairwise.resampled_sums`): the same values, without gathering for them;
    the spread over all episodes is a compiled pass in numpy's pairwise order."""
    rows, agents = idx.shape
    episodes = x.shape[1]
    n_flat = agents * episodes
    from dronecoach.experiment.pairwise import (
        gathered_std,
        gathered_sums,
        resampled_sums,
        squared_deviation_sums,
    )

    if defined["agents"]:  # agent_means[idx].std(axis=-1, ddof=1), numpy's order
        gathered_std(agent_means, idx, out[Reading(measure, "agents").std_column])

    if exact:
        curve, mean = np.empty((rows, episodes)), np.empty((rows, 1))
        resampled_sums(x, idx, curve, mean[:, 0])
        if defined["curve"]:
            np.true_divide(curve, agents, out=curve)
            out[Reading(measure, "curve").std_column][:] = curve.std(axis=-1, ddof=1)
        np.true_divide(mean, n_flat, out=mean)
        if not defined["episodes"]:
            out[Reading(measure, "agents").mean_column][:] = mean[:, 0]
            return
    if not exact:
        if defined["curve"]:
            np.take(x, idx, axis=0, out=boot, mode="clip")  # x[idx]; indices are in range
            out[Reading(measure, "curve").std_column][:] = spread(boot, "curve")
        mean = np.empty((rows, 1))
        gathered_sums(x, idx, mean[:, 0])  # np.add.reduce(x[idx].reshape(rows, -1), axis=1)
        np.true_divide(mean, n_flat, out=mean)
    out[Reading(measure, "agents").mean_column][:] = mean[:, 0]
    if defined["episodes"]:
        # The flat variance as numpy's two-pass _var does it on the gathered chunk, fused:
        # the squared deviations summed in numpy's pairwise order (`pairwise`).
        var = np.empty(rows)
        squared_deviation_sums(x, idx, np.ascontiguousarray(mean[:, 0]), var)
        np.true_divide(var, n_flat - 1, out=var)
        out[Reading(measure, "episodes").std_column][:] = np.sqrt(var)


def statistics_by_cell(
    agents: Sequence, executor=None, items: list | None = None
) -> dict[tuple[str, str], CellStatistics]:
    """CellStatistics per (scenario, condition) of AgentResults, in the order they come; with
    an `executor` (parallel.Executor) the cells are computed on its workers, one per item
    (the same numbers: each cell's draws are seeded by its names). `items`: the agents'
    `cell_items`, where they are already built."""
    items = cell_items(agents) if items is None else items
    if executor is not None and executor.workers > 1 and len(items) > 1:
        cells = executor.run(cell_statistics_of, items)
    else:
        cells = [cell_statistics_of(item) for item in items]
    return {(c.scenario, c.condition): c for c in cells}


def cell_items(agents: Sequence) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """One (scenario, condition, env, received) work item per cell of AgentResults, in the
    order the cells come; env and received are (agents, episodes) returns."""
    groups: dict[tuple[str, str], list] = {}
    for a in agents:
        groups.setdefault((a.scenario, a.condition), []).append(a)
    return [
        (scenario, condition, *_returns(group)) for (scenario, condition), group in groups.items()
    ]


def _returns(group: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """(agents, episodes) env and received returns of AgentResults (read column-wise): where
    every agent holds an EpisodeTable of one length, both are columns of one stack of their
    stats (the same values as the agents' columns, without a copy per agent and column)."""
    from dronecoach.learning.qlearning import STATS, EpisodeTable  # loaded where agents are

    names = ("env_return", "received_return")
    tables = [a.episodes for a in group]
    if tables and all(type(t) is EpisodeTable for t in tables):
        n = len(tables[0])
        if all(len(t) == n for t in tables):
            stacked = np.stack([t.stats for t in tables])  # (agents, episodes, stats)
            env, received = (np.ascontiguousarray(stacked[:, :, STATS.index(m)]) for m in names)
            return env, received
    env, received = (np.array([a.column(m) for a in group]).reshape(len(group), -1) for m in names)
    return env, received


def cell_statistics_of(item: tuple[str, str, np.ndarray, np.ndarray]) -> CellStatistics:
    """cell_statistics of one (scenario, condition, env, received) work item."""
    return cell_statistics(*item)


# --- The paper's claims under a reading ----------------------------------------------------


@dataclass(frozen=True)
class Claim:
    """A claim of the paper about which condition is extreme in a statistic."""

    text: str
    condition: str
    statistic: str  # "mean" or "spread"
    highest: bool


PAPER_CLAIMS = (
    Claim("Policy shaping gives the highest average reward", "policy_shaping", "mean", True),
    Claim("Reward shaping gives the lowest average reward", "reward_shaping", "mean", False),
    Claim(
        "Policy + reward shaping gives the lowest standard deviation",
        "policy_and_reward_shaping",
        "spread",
        False,
    ),
    Claim("Autonomous agents show the highest standard deviation", "autonomous", "spread", True),
)

HOLDS, HOLDS_NOISY, FAILS_NOISY, FAILS = (
    "holds",
    "holds (within noise)",
    "fails (within noise)",
    "fails",
)


@dataclass(frozen=True)
class Verdict:
    """A claim in one scenario under one reading: the verdict and the evidence."""

    claim: Claim
    scenario: str
    reading: Reading
    verdict: str
    extreme: str  # the condition that is extreme here
    margin: float  # claimed condition minus runner-up (sign: in the claim's favour > 0)
    margin_low: float
    margin_high: float

    @property
    def holds(self) -> bool:
        return self.verdict in (HOLDS, HOLDS_NOISY)


def judge_claim(
    claim: Claim, scenario: str, reading: Reading, cells: dict[tuple[str, str], CellStatistics]
) -> Verdict | None:
    """Does the claimed condition have the extreme statistic among the paper's conditions?

    `holds` when its bootstrap 95 % interval of the difference to every other condition lies on
    the claimed side of 0; `within noise` when the point estimates say so but an interval
    reaches across 0; `fails` when another condition is extreme and clearly so.
    """
    if not all((scenario, c) in cells for c in PAPER_CONDITIONS):
        return None
    col = reading.mean_column if claim.statistic == "mean" else reading.std_column
    sign = 1.0 if claim.highest else -1.0
    value = {c: sign * cells[(scenario, c)].point[col] for c in PAPER_CONDITIONS}
    reps = {c: sign * cells[(scenario, c)].replicates[col] for c in PAPER_CONDITIONS}
    extreme = max(PAPER_CONDITIONS, key=lambda c: value[c])
    others = [c for c in PAPER_CONDITIONS if c != claim.condition]
    runner_up = max(others, key=lambda c: value[c])
    margin = value[claim.condition] - value[runner_up]
    diffs = {c: reps[claim.condition] - reps[c] for c in others}
    if all(np.isfinite(d).all() for d in diffs.values()):
        bounds = {c: np.quantile(d, [(1 - LEVEL) / 2, (1 + LEVEL) / 2]) for c, d in diffs.items()}
        lo, hi = (float(b) for b in bounds[runner_up])
        # Holds clearly: above every other condition; fails clearly: below the extreme one.
        clear = all(b[0] > 0 for b in bounds.values()) if margin > 0 else hi < 0
    else:
        lo = hi = float("nan")
        clear = False
    if margin > 0:
        verdict = HOLDS if clear else HOLDS_NOISY
    else:
        verdict = FAILS if clear else FAILS_NOISY
    return Verdict(claim, scenario, reading, verdict, extreme, margin, lo, hi)


def verdicts(
    cells: dict[tuple[str, str], CellStatistics], readings: Sequence[Reading] = READINGS
) -> list[Verdict]:
    """Every paper claim in every scenario under every reading (where all four conditions ran)."""
    scenarios = list(dict.fromkeys(s for s, _ in cells))
    out = []
    for reading in readings:
        for claim in PAPER_CLAIMS:
            for scenario in scenarios:
                v = judge_claim(claim, scenario, reading, cells)
                if v is not None:
                    out.append(v)
    return out


# --- Which reading fits the paper's pattern ------------------------------------------------


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x))
    r[order] = np.arange(len(x))
    return r


def spearman(a: Sequence[float], b: Sequence[float]) -> float:
    """Rank correlation (no ties expected among the paper's values)."""
    ra, rb = _ranks(np.asarray(a, float)), _ranks(np.asarray(b, float))
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


@dataclass(frozen=True)
class ReadingFit:
    """How well one reading's numbers follow the pattern of the paper's Table."""

    reading: Reading
    claims_held: int
    claims_tested: int
    rank_mean: float  # Spearman correlation of our means with the paper's, over the cells
    rank_spread: float  # same for the spreads
    spread_ratio: float  # median of our spread / the paper's


def reading_fits(
    cells: dict[tuple[str, str], CellStatistics],
    paper: dict[tuple[str, str], tuple[float, float]],
    readings: Sequence[Reading] = READINGS,
) -> list[ReadingFit]:
    """One ReadingFit per reading, best first: most paper claims held, then the rank
    correlation of spreads, then of means."""
    keys = [k for k in paper if k in cells]
    all_verdicts = verdicts(cells, readings)
    fits = []
    for reading in readings:
        vs = [v for v in all_verdicts if v.reading == reading]
        ours_mean = [cells[k].point[reading.mean_column] for k in keys]
        ours_std = [cells[k].point[reading.std_column] for k in keys]
        fits.append(
            ReadingFit(
                reading,
                sum(v.holds for v in vs),
                len(vs),
                spearman(ours_mean, [paper[k][0] for k in keys]) if len(keys) > 2 else np.nan,
                spearman(ours_std, [paper[k][1] for k in keys]) if len(keys) > 2 else np.nan,
                float(np.median([o / paper[k][1] for o, k in zip(ours_std, keys, strict=True)]))
                if keys
                else np.nan,
            )
        )

    def key(f: ReadingFit):
        return (
            -f.claims_held,
            -np.nan_to_num(f.rank_spread, nan=-2),
            -np.nan_to_num(f.rank_mean, nan=-2),
        )

    return sorted(fits, key=key)
