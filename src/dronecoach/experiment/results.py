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
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from dronecoach.experiment.protocol import ExperimentResult
from dronecoach.experiment.readings import READINGS, statistics_by_cell
from dronecoach.experiment.tasks import AgentResult
from dronecoach.learning.trainer import save_q

EPISODE_COLUMNS = (
    "scenario", "condition", "agent", "episode", "return", "received_return", "steps",
    "collisions", "reached", "action_advice_intended", "action_advice_delivered",
    "action_advice_different", "reward_advice_intended", "reward_advice_delivered",
    "reward_advice_different", "advice_intended", "advice_delivered", "advice_different",
    "advice_misheard", "advice_rejected", "wall_seconds",
)  # fmt: skip
SUMMARY_COLUMNS = (
    "scenario", "condition", "agents", "episodes", "mean_return", "std_return", "ci95_low",
    "ci95_high", "mean_received_return", "mean_steps", "reached_rate", "total_steps",
    "advice_intended", "advice_delivered", "advice_different", "wall_seconds",
)  # fmt: skip
# Every reading of the paper's Table (`mean_received` equals `mean_received_return`, kept under
# its old name): the spreads, then their bootstrap intervals.
SPREAD_COLUMNS = tuple(r.std_column for r in READINGS)
READING_COLUMNS = (
    "mean_received", "ci95_received_low", "ci95_received_high",
    *(c for c in SPREAD_COLUMNS if c != "std_return"),
    *(f"{c}_{end}" for c in SPREAD_COLUMNS for end in ("low", "high")),
)  # fmt: skip
SUMMARY_COLUMNS = SUMMARY_COLUMNS + READING_COLUMNS


def episode_rows(agents: Iterable[AgentResult]) -> list[dict]:
    """The per-episode table."""
    rows = []
    for a in agents:
        for i, (e, wall) in enumerate(zip(a.episodes, a.wall_seconds, strict=True)):
            intended = e.action_advice_intended + e.reward_advice_intended
            delivered = e.action_advice_delivered + e.reward_advice_delivered
            different = e.action_advice_different + e.reward_advice_different
            rows.append(
                {
                    "scenario": a.scenario,
                    "condition": a.condition,
                    "agent": a.agent,
                    "episode": i,
                    "return": e.env_return,
                    "received_return": e.received_return,
                    "steps": e.steps,
                    "collisions": e.collisions,
                    "reached": int(e.reached),
                    "action_advice_intended": e.action_advice_intended,
                    "action_advice_delivered": e.action_advice_delivered,
                    "action_advice_different": e.action_advice_different,
                    "reward_advice_intended": e.reward_advice_intended,
                    "reward_advice_delivered": e.reward_advice_delivered,
                    "reward_advice_different": e.reward_advice_different,
                    "advice_intended": intended,
                    "advice_delivered": delivered,
                    "advice_different": different,
                    "advice_misheard": different,
                    "advice_rejected": intended - delivered,
                    "wall_seconds": wall,
                }
            )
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


def summary_rows(agents: Sequence[AgentResult]) -> list[dict]:
    """One row per scenario x condition, in the order the agents come."""
    groups: dict[tuple[str, str], list[AgentResult]] = {}
    for a in agents:
        groups.setdefault((a.scenario, a.condition), []).append(a)
    stats = statistics_by_cell(agents)
    rows = []
    for (scenario, condition), group in groups.items():
        mean, std, lo, hi = mean_ci([a.mean_return for a in group])
        received = [float(np.mean([e.received_return for e in a.episodes])) for a in group]
        _, _, rlo, rhi = mean_ci(received)
        eps = [e for a in group for e in a.episodes]
        cell = stats[(scenario, condition)]
        row = {
            "scenario": scenario,
            "condition": condition,
            "agents": len(group),
            "episodes": len(group[0].episodes),
            "mean_return": mean,
            "std_return": std,
            "ci95_low": lo,
            "ci95_high": hi,
            "mean_received_return": float(np.mean(received)),
            "mean_steps": float(np.mean([e.steps for e in eps])),
            "reached_rate": float(np.mean([e.reached for e in eps])),
            "total_steps": int(sum(e.steps for e in eps)),
            "advice_intended": sum(
                e.action_advice_intended + e.reward_advice_intended for e in eps
            ),
            "advice_delivered": sum(
                e.action_advice_delivered + e.reward_advice_delivered for e in eps
            ),
            "advice_different": sum(
                e.action_advice_different + e.reward_advice_different for e in eps
            ),
            "wall_seconds": float(sum(sum(a.wall_seconds) for a in group)),
            "mean_received": float(np.mean(received)),
            "ci95_received_low": rlo,
            "ci95_received_high": rhi,
        }
        for col in SPREAD_COLUMNS:
            if col != "std_return":  # today's value stays the one mean_ci gives
                row[col] = cell.point[col]
            row[f"{col}_low"], row[f"{col}_high"] = cell.interval(col)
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


def write_results(result: ExperimentResult, out: Path) -> dict[str, Path]:
    """Write the run folder (config, tables, trainers); returns the paths by role."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "config": out / "config.toml",
        "episodes": out / "episodes.csv",
        "summary": out / "summary.csv",
    }
    paths["config"].write_text(result.config.to_toml())
    write_csv(paths["episodes"], episode_rows(result.agents), EPISODE_COLUMNS)
    write_csv(paths["summary"], summary_rows(result.agents), SUMMARY_COLUMNS)
    for label, q in result.trainers.items():
        paths[f"trainer_{label}"] = out / f"trainer_{label}.npz"
        save_q(paths[f"trainer_{label}"], q, result.tables[label])
    return paths
