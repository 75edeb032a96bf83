"""Result tables: one row per episode, one summary row per scenario x condition, and files.

Summary statistics: each agent's mean episode return, then the mean and sample standard
deviation of those over the agents; ci95 is the Student-t interval of that mean. `return` is
the environment's reward summed over the episode (the task's measure); `received_return` is
what the agent was actually given after reward shaping. The paper's Table can be read several
ways (`dronecoach.experiment.readings`): the summary also gives the received mean and the
spread of the mean learning curve and over all episodes, for both returns, each with a
bootstrap 95 % interval (`<column>_low`, `<column>_high`).
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from dronecoach.channels import ChannelTable
from dronecoach.core.transitions import TransitionTable
from dronecoach.experiment.config import ExperimentConfig
from dronecoach.experiment.readings import (
    READINGS,
    CellStatistics,
    cell_items,
    cell_statistics,
    statistics_by_cell,
)
from dronecoach.experiment.reliability import aggregate
from dronecoach.experiment.tasks import AgentResult
from dronecoach.learning.qlearning import STATS, EpisodeTable
from dronecoach.learning.trainer import save_q

EPISODE_COLUMNS = (
    "scenario",
    "condition",
    "agent",
    "episode",
    "return",
    "received_return",
    "steps",
    "collisions",
    "reached",
    "action_advice_intended",
    "action_advice_delivered",
    "action_advice_different",
    "reward_advice_intended",
    "reward_advice_delivered",
    "reward_advice_different",
    "advice_intended",
    "advice_delivered",
    "advice_different",
    "advice_misheard",
    "advice_rejected",
    "wall_seconds",
)
SUMMARY_COLUMNS = (
    "scenario",
    "condition",
    "agents",
    "episodes",
    "mean_return",
    "std_return",
    "ci95_low",
    "ci95_high",
    "mean_received_return",
    "mean_steps",
    "reached_rate",
    "total_steps",
    "advice_intended",
    "advice_delivered",
    "advice_different",
    "wall_seconds",
)
# Every reading of the paper's Table (`mean_received` equals `mean_received_return`, kept under
# its old name): the spreads, then their bootstrap intervals.
SPREAD_COLUMNS = tuple(r.std_column for r in READINGS)
READING_COLUMNS = (
    "mean_received",
    "ci95_received_low",
    "ci95_received_high",
    *(c for c in SPREAD_COLUMNS if c != "std_return"),
    *(f"{c}_{end}" for c in SPREAD_COLUMNS for end in ("low", "high")),
)
SUMMARY_COLUMNS = SUMMARY_COLUMNS + READING_COLUMNS


# Per scenario and condition, in the agents' order: (environment return, received return),
# each an agents x episodes array. What the learning-curve figures are drawn from.
Curves = dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]


@dataclass
class ExperimentResult:
    """All agents of an experiment, the trainers used, and how long each phase took."""

    config: ExperimentConfig
    agents: list[AgentResult]
    trainers: dict[str, np.ndarray] = field(default_factory=dict)
    tables: dict[str, TransitionTable] = field(default_factory=dict)
    channel: ChannelTable | None = None
    wall_seconds: float = 0.0
    channel_name: str = "direct"
    channel_seconds: float = 0.0
    # The cells' bootstrap started on an executor's workers (`compute_cells`): waits for it.
    _pending: Callable[[], list] | None = field(default=None, repr=False, compare=False)

    @cached_property
    def cells(self) -> dict[tuple[str, str], CellStatistics]:
        """Every reading's statistics per scenario x condition (bootstrapped once)."""
        if self._pending is not None:
            return self._collect()[0]
        return statistics_by_cell(self.agents, items=self._cell_items)

    @cached_property
    def aggregates(self) -> dict[tuple[str, str], dict]:
        """Per scenario x condition, `reliability.aggregate` of the agents' mean returns (the
        report's IQM and its stratified-bootstrap interval)."""
        if self._pending is not None:
            return self._collect()[1]
        return {(s, c): cell_aggregate(s, c, env) for s, c, env, _ in self._cell_items}

    def compute_cells(self, executor) -> None:
        """Start bootstrapping the cells on the executor's workers, one cell per item (its
        readings and its IQM interval, `cell_work`), and return: `cells` and `aggregates`
        wait for them, so this process can draw and tabulate meanwhile. With one worker
        they stay lazy (the report starts its figures first)."""
        if executor.workers > 1 and "cells" not in self.__dict__ and self._pending is None:
            items = self._cell_items
            if len(items) > 1:
                self._pending = executor.start(cell_work, items)

    def _collect(self) -> tuple[dict, dict]:
        done, self._pending = self._pending(), None
        self.__dict__["cells"] = {(c.scenario, c.condition): c for c, _ in done}
        self.__dict__["aggregates"] = {(c.scenario, c.condition): agg for c, agg in done}
        return self.__dict__["cells"], self.__dict__["aggregates"]

    @cached_property
    def curves(self) -> Curves:
        """The learning curves of every scenario x condition (what the figures draw)."""
        return curves_of(self.agents, self._cell_items)

    @cached_property
    def _cell_items(self) -> list:
        """Each cell's (scenario, condition, env, received) returns, built once for the
        cells' bootstrap, the IQM intervals and the curves."""
        return cell_items(self.agents)

    @cached_property
    def step_limit_warning(self) -> str | None:
        """`step_limit.step_limit_warning` of this run, counted once (the report writes it and
        the command prints it)."""
        from dronecoach.experiment.step_limit import step_limit_warning

        return step_limit_warning(self.agents, self.config.max_steps, self.tables)

    @cached_property
    def summary(self) -> list[dict]:
        """The summary table's rows (summary.csv)."""
        return summary_rows(self.agents, self.cells)


def cell_aggregate(scenario: str, condition: str, env: np.ndarray) -> dict:
    """`reliability.aggregate` of one cell's (agents, episodes) environment returns: each
    agent's mean return (a row's mean: the bits `tasks.return_moments` gives), seeded by the
    cell's names."""
    return aggregate(np.ascontiguousarray(env, float).mean(axis=-1), (scenario, condition))


def cell_work(item: tuple[str, str, np.ndarray, np.ndarray]) -> tuple[CellStatistics, dict]:
    """One cell's work item (`readings.cell_items`) on a worker: its readings' statistics and
    its IQM aggregate, both seeded by the cell's names (the same numbers anywhere)."""
    scenario, condition, env, received = item
    return cell_statistics(scenario, condition, env, received), cell_aggregate(
        scenario, condition, env
    )


def wall_sums(agents: Sequence[AgentResult]) -> list[float]:
    """`float(sum(a.wall_seconds))` of each agent, the same bits: where every agent holds one
    float64 array of one length, added column by column from 0, as Python's sum adds each
    agent's values left to right."""
    walls = [a.wall_seconds for a in agents]
    if (
        walls
        and all(isinstance(w, np.ndarray) and w.dtype == np.float64 and w.ndim == 1 for w in walls)
        and len({len(w) for w in walls}) == 1
    ):
        table = np.stack(walls)
        acc = np.zeros(len(walls))
        for column in table.T:
            acc += column
        return acc.tolist()
    return [float(sum(w)) for w in walls]


def sequential_sum(values: Sequence[float]) -> float:
    """`float(sum(values))` as Python adds NumPy floats: left to right from 0 (np.add's
    accumulate is sequential; Python 3.12's sum of plain floats would compensate)."""
    return float(np.add.accumulate(np.concatenate(([0.0], np.asarray(values, float))))[-1])


def stacked_stats(group: Sequence[AgentResult]) -> np.ndarray | None:
    """The learners' stats of a group of agents as one (agents, episodes, len(STATS)) array,
    or None where their episode counts differ (or there are no agents)."""
    tables = [EpisodeTable.of(a.episodes).stats for a in group]
    if not tables or len({len(t) for t in tables}) != 1:
        return None
    return np.stack(tables)


def step_totals(group: Sequence[AgentResult]) -> list[int]:
    """`int(a.column("steps").sum())` of each agent: counts, so where every sum is exact
    (whole numbers, no total near 2**53) one array sum over the group gives the same."""
    table = stacked_stats(group)
    if table is not None:
        steps = table[:, :, STEPS_SLOT]
        if steps.size == 0:
            return [0] * len(group)
        if np.all(np.rint(steps) == steps) and steps.size * np.abs(steps).max() < 2.0**53:
            return steps.sum(axis=1).astype(np.int64).tolist()
    return [int(a.column("steps").sum()) for a in group]


def curves_of(agents: Sequence[AgentResult], items: list | None = None) -> Curves:
    """The learning curves of every scenario x condition, agent by agent: the cells' returns
    (`readings.cell_items`, or `items` where they are already built), by scenario."""
    curves: Curves = {}
    for scenario, condition, env, received in cell_items(agents) if items is None else items:
        curves.setdefault(scenario, {})[condition] = (env, received)
    return curves


def episode_rows(agents: Iterable[AgentResult]) -> list[dict]:
    """The per-episode table."""
    return [dict(zip(EPISODE_COLUMNS, row, strict=True)) for row in episode_tuples(agents)]


# episodes.csv's integer columns after the two returns (steps .. reward_advice_different), as
# slots of the learners' stats vector
_INT_STATS = [
    STATS.index(n)
    for n in EPISODE_COLUMNS[
        EPISODE_COLUMNS.index("steps") : EPISODE_COLUMNS.index("reward_advice_different") + 1
    ]
]
_RETURNS = [STATS.index("env_return"), STATS.index("received_return")]
STEPS_SLOT = STATS.index("steps")


def episode_tuples(agents: Iterable[AgentResult]) -> list[tuple]:
    """The per-episode table's rows as tuples in EPISODE_COLUMNS order (what a writer needs
    without building a dict per row), read column-wise from each agent's EpisodeTable."""
    rows = []
    for a in agents:
        stats = EpisodeTable.of(a.episodes).stats
        if len(stats) != len(a.wall_seconds):
            raise ValueError(f"{len(stats)} episodes but {len(a.wall_seconds)} wall times")
        counts = stats[:, _INT_STATS].astype(np.int64)
        intended = counts[:, 3] + counts[:, 6]
        delivered = counts[:, 4] + counts[:, 7]
        different = counts[:, 5] + counts[:, 8]
        ints = np.column_stack(
            [counts, intended, delivered, different, different, intended - delivered]
        ).tolist()  # the last two: advice_misheard, advice_rejected
        returns = stats[:, _RETURNS].tolist()
        head = (a.scenario, a.condition, a.agent)
        rows += [
            (*head, i, *r, *n, wall)
            for i, (r, n, wall) in enumerate(zip(returns, ints, a.wall_seconds, strict=True))
        ]
    return rows


def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float, float]:
    """(mean, sample std, ci low, ci high) of values; the interval is Student-t."""
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if len(x) < 2:
        return mean, 0.0, mean, mean
    std = float(x.std(ddof=1))
    from scipy.special import stdtrit  # the Student-t quantile; scipy.stats costs 1.4 s to import

    half = float(stdtrit(len(x) - 1, 0.5 + level / 2)) * std / np.sqrt(len(x))
    return mean, std, mean - half, mean + half


def summary_rows(
    agents: Sequence[AgentResult], cells: dict[tuple[str, str], CellStatistics] | None = None
) -> list[dict]:
    """One row per scenario x condition, in the order the agents come (`cells`: the readings'
    statistics when already computed)."""
    groups: dict[tuple[str, str], list[AgentResult]] = {}
    for a in agents:
        groups.setdefault((a.scenario, a.condition), []).append(a)
    stats = cells if cells is not None else statistics_by_cell(agents)
    rows = []
    for (scenario, condition), group in groups.items():
        # Agent-wise means row by row (numpy reduces each row as it would the agent alone).
        table = np.stack([EpisodeTable.of(a.episodes).stats for a in group])
        means = table[:, :, _RETURNS[0]].copy().mean(axis=-1)
        mean, std, lo, hi = mean_ci(means.tolist())
        received = table[:, :, _RETURNS[1]].copy().mean(axis=-1).tolist()
        _, _, rlo, rhi = mean_ci(received)
        flat = table.reshape(-1, table.shape[-1])
        counts = flat[:, _INT_STATS].astype(np.int64)
        steps = counts[:, 0]
        cell = stats[(scenario, condition)]
        row = {
            "scenario": scenario,
            "condition": condition,
            "agents": len(group),
            "episodes": table.shape[1],
            "mean_return": mean,
            "std_return": std,
            "ci95_low": lo,
            "ci95_high": hi,
            "mean_received_return": float(np.mean(received)),
            "mean_steps": float(np.mean(steps)),
            "reached_rate": float(np.mean(counts[:, 2] != 0)),
            "total_steps": int(steps.sum()),
            "advice_intended": int(counts[:, 3].sum() + counts[:, 6].sum()),
            "advice_delivered": int(counts[:, 4].sum() + counts[:, 7].sum()),
            "advice_different": int(counts[:, 5].sum() + counts[:, 8].sum()),
            "wall_seconds": sequential_sum(wall_sums(group)),
            "mean_received": float(np.mean(received)),
            "ci95_received_low": rlo,
            "ci95_received_high": rhi,
        }
        for col in SPREAD_COLUMNS:
            if col != "std_return":  # today's value stays the one mean_ci gives
                row[col] = cell.point[col]
            row[f"{col}_low"], row[f"{col}_high"] = cell.interval(col)
        if len(group) < 2:  # one agent: no spread over agents, no interval of a mean
            for col in ("std_return", "std_received", "ci95_low", "ci95_high"):
                row[col] = float("nan")
            row["ci95_received_low"] = row["ci95_received_high"] = float("nan")
        rows.append(row)
    return rows


def write_csv(path: Path, rows: list[dict], columns: Sequence[str]) -> None:
    """Write rows atomically (temporary file, then rename)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(columns), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)


def write_summary_json(path: Path, result: ExperimentResult) -> None:
    """summary.json: the summary rows (summary.csv's columns; null where a statistic is not
    defined, e.g. a spread over one agent) with the run's name, seed and channel, for tools
    that read JSON rather than CSV."""
    import json
    import math

    def clean(v):
        if isinstance(v, float | np.floating):
            return float(v) if math.isfinite(v) else None
        return int(v) if isinstance(v, np.integer) else v

    cfg = result.config
    data = {
        "name": cfg.name,
        "seed": cfg.seed,
        "backend": cfg.backend,
        "channel": result.channel_name,
        "columns": list(SUMMARY_COLUMNS),
        "rows": [{c: clean(r.get(c)) for c in SUMMARY_COLUMNS} for r in result.summary],
    }
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


def write_results(result: ExperimentResult, out: Path, episodes: bool = True) -> dict[str, Path]:
    """Write the run folder (config, tables, trainers); returns the paths by role.
    `episodes=False`: episodes.csv is already written (a run folder's journal wrote it)."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "config": out / "config.toml",
        "episodes": out / "episodes.csv",
        "summary": out / "summary.csv",
        "summary_json": out / "summary.json",
    }
    paths["config"].write_text(result.config.to_toml())
    if episodes:
        write_csv(paths["episodes"], episode_rows(result.agents), EPISODE_COLUMNS)
    write_csv(paths["summary"], result.summary, SUMMARY_COLUMNS)
    write_summary_json(paths["summary_json"], result)
    for label, q in result.trainers.items():
        paths[f"trainer_{label}"] = out / f"trainer_{label}.npz"
        save_q(paths[f"trainer_{label}"], q, result.tables[label])
    return paths
