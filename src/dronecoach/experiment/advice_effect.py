"""Does advice matter more in one world than another? Each advised condition's difference of
mean return to the autonomous agents, with its bootstrap 95 % interval, per scenario.

The interval comes from the cells' bootstrap replicates (`readings.cell_statistics`: agents
resampled within each cell, independently), so the difference's replicates are the
differences of the replicates. Its *signal-to-noise* is the difference divided by the
interval's half-width: above 1 the interval excludes 0. Comparing that ratio between worlds
says where the same advice separates the conditions more clearly, whatever the scale of the
returns (a house episode can cost hundreds of steps; an arena episode about 20).
"""

from __future__ import annotations

import numpy as np

from dronecoach.experiment.readings import LEVEL, PAPER_CONDITIONS, CellStatistics, Reading
from dronecoach.reporting import md_table

BASE = PAPER_CONDITIONS[0]  # autonomous
TASK = Reading("env", "agents")  # the environment's return: the task measure


def advice_effects(
    cells: dict[tuple[str, str], CellStatistics], reading: Reading = TASK
) -> list[dict]:
    """Per scenario x advised condition: difference of mean to autonomous, interval, ratio."""
    col = reading.mean_column
    scenarios = list(dict.fromkeys(s for s, _ in cells))
    rows = []
    for scenario in scenarios:
        base = cells.get((scenario, BASE))
        if base is None:
            continue
        for cond in PAPER_CONDITIONS[1:]:
            cell = cells.get((scenario, cond))
            if cell is None:
                continue
            diff = cell.point[col] - base.point[col]
            reps = cell.replicates[col] - base.replicates[col]
            if np.isfinite(reps).all():
                lo, hi = (float(v) for v in np.quantile(reps, [(1 - LEVEL) / 2, (1 + LEVEL) / 2]))
            else:
                lo = hi = float("nan")
            half = (hi - lo) / 2
            rows.append(
                {
                    "scenario": scenario,
                    "condition": cond,
                    "difference": diff,
                    "low": lo,
                    "high": hi,
                    "ratio": diff / half if half > 0 else float("nan"),
                    "clear": bool(lo > 0 or hi < 0),
                }
            )
    return rows


def advice_effect_section(cells: dict[tuple[str, str], CellStatistics]) -> list[str]:
    """The report's section: the table, and which world advice matters most in (markdown)."""
    rows = advice_effects(cells)
    if not rows:
        return []
    table = md_table(
        ["scenario", "condition", "minus autonomous", "95 % CI", "difference / half-width"],
        [
            [
                r["scenario"],
                r["condition"],
                f"{r['difference']:+.1f}",
                f"[{r['low']:.1f}, {r['high']:.1f}]",
                f"{r['ratio']:+.2f}" + (" (clear)" if r["clear"] else ""),
            ]
            for r in rows
        ],
    )
    lines = [
        "## Does advice matter more in one world? (environment return)",
        "Each advised condition's mean return minus the autonomous agents', with a bootstrap "
        "95 % interval over agents, and the difference divided by the interval's half-width "
        "(beyond ±1 the interval excludes 0; the ratio compares worlds whose returns have "
        "different scales).",
        table,
    ]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    bullets = []
    if len(scenarios) > 1:
        for cond in PAPER_CONDITIONS[1:]:
            by = {r["scenario"]: r for r in rows if r["condition"] == cond}
            if len(by) < 2:
                continue
            best = max(by, key=lambda s: np.nan_to_num(abs(by[s]["ratio"]), nan=-1.0))
            others = ", ".join(f"{s} {by[s]['ratio']:+.2f}" for s in by if s != best)
            bullets.append(
                f"- {cond.replace('_', ' ')}: the largest effect relative to its interval is in "
                f"**{best}** ({by[best]['ratio']:+.2f}; {others})"
                + ("" if by[best]["clear"] else ", and even there the interval includes 0")
                + "."
            )
    return lines + (["\n".join(bullets)] if bullets else [])
