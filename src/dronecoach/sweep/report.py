"""Sweep outputs, rebuilt from the store: runs.csv, cells.csv, trainers.csv, report.md + PNGs.

`runs.csv` has one row per run of the plan (finished or failed), in plan order, with only
deterministic columns (no wall times), so a resumed sweep's file equals an uninterrupted one
byte for byte. `cells.csv` aggregates the finished runs of each combination of axis values:
mean and sample std of the runs' mean episode return, its Student-t 95 % interval, mean steps.
Plots average over the axes they do not show (said under each figure).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronecoach.experiment.results import mean_ci, write_csv
from dronecoach.reporting import md_table
from dronecoach.sweep.pools import pool_choices
from dronecoach.sweep.spec import SCHEDULE_AXES, Plan, axis_value_label, cell_label
from dronecoach.sweep.store import Store

RUN_METRICS = (
    "mean_return",
    "final_return",
    "mean_steps",
    "final_steps",
    "reached_rate",
    "mean_received_return",
    "collisions",
    "advice_intended",
    "advice_delivered",
    "advice_different",
)
CELL_METRICS = (
    "runs",
    "mean_return",
    "std_return",
    "ci95_low",
    "ci95_high",
    "mean_steps",
    "final_return",
    "reached_rate",
    "failed",
)
TRAINER_COLUMNS = (
    "pool",
    "scenario",
    "episodes",
    "agents",
    "trainer_agent",
    "trainer_mean_return",
    "pool_mean_return",
)


def run_rows(plan: Plan, store: Store, episodes: list[list] | None = None) -> list[dict]:
    """One row per run: axis values, replicate, key, status, error, metrics; `episodes`, if
    given, gets the per-episode rows of the finished runs (`episode_columns`)."""
    rows = []
    stored: dict = {}
    for at, run in enumerate(plan.runs):
        if at % 2000 == 0:  # the outcomes a block of runs at a time, without Q-tables
            stored = store.get((r.key for r in plan.runs[at : at + 2000]), with_q=False)
        row = {"run": run.index, **cell_label(run.cell), "replicate": run.replicate}
        row["seed"] = run.config.seed
        row["key"] = run.key
        o = stored.get(run.key)
        if o is None:
            row["status"] = "missing"
        elif not o.ok:
            row["status"], row["error"] = "failed", o.error
        else:
            eps = o.episodes or []
            if episodes is not None:
                episodes.extend(_episode_rows(plan, run, eps))
            row["status"] = "ok"
            row.update(
                mean_return=float(np.mean([e.env_return for e in eps])),
                final_return=eps[-1].env_return,
                mean_steps=float(np.mean([e.steps for e in eps])),
                final_steps=eps[-1].steps,
                reached_rate=float(np.mean([e.reached for e in eps])),
                mean_received_return=float(np.mean([e.received_return for e in eps])),
                collisions=sum(e.collisions for e in eps),
                advice_intended=sum(
                    e.action_advice_intended + e.reward_advice_intended for e in eps
                ),
                advice_delivered=sum(
                    e.action_advice_delivered + e.reward_advice_delivered for e in eps
                ),
                advice_different=sum(
                    e.action_advice_different + e.reward_advice_different for e in eps
                ),
            )
        rows.append(row)
    return rows


_EPISODE_SET = frozenset(
    (
        "scenario",
        "condition",
        "agent",
        "episode",
    )
)


def episode_columns(plan: Plan) -> list[str]:
    """The sweep's episodes.csv: `run` and the axis values, then the run folder's episode
    columns (one schema for runs, sweeps and teach sessions; no per-episode wall time here)."""
    from dronecoach.experiment.results import EPISODE_COLUMNS

    axes = [a for a in plan.axes if a not in _EPISODE_SET]
    return ["run", *axes, *(c for c in EPISODE_COLUMNS if c != "wall_seconds")]


def _episode_rows(plan: Plan, run, eps) -> list[list]:
    from dronecoach.experiment.tasks import scenario_label

    cell = cell_label(run.cell)
    head = [run.index, *(cell[a] for a in plan.axes if a not in _EPISODE_SET)]
    scenario, condition = scenario_label(run.config.scenarios[0]), run.condition.name
    rows = []
    for i, e in enumerate(eps):
        ai, ad, af = e.action_advice_intended, e.action_advice_delivered, e.action_advice_different
        ri, rd, rf = e.reward_advice_intended, e.reward_advice_delivered, e.reward_advice_different
        rows.append(
            [*head, scenario, condition, run.replicate, i, e.env_return, e.received_return,
             e.steps, e.collisions, int(e.reached), ai, ad, af, ri, rd, rf,
             ai + ri, ad + rd, af + rf, af + rf, ai + ri - ad - rd]
        )  # fmt: skip
    return rows


def _aggregate(rows: Sequence[dict]) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]
    out = {"runs": len(ok), "failed": sum(r["status"] == "failed" for r in rows)}
    if ok:
        mean, std, lo, hi = mean_ci([r["mean_return"] for r in ok])
        out.update(
            mean_return=mean,
            std_return=std,
            ci95_low=lo,
            ci95_high=hi,
            mean_steps=float(np.mean([r["mean_steps"] for r in ok])),
            final_return=float(np.mean([r["final_return"] for r in ok])),
            reached_rate=float(np.mean([r["reached_rate"] for r in ok])),
        )
    return out


def group_rows(rows: Sequence[dict], by: Sequence[str]) -> list[dict]:
    """Aggregate run rows by some axis columns (first-seen order)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in by), []).append(r)
    return [{**dict(zip(by, k, strict=True)), **_aggregate(g)} for k, g in groups.items()]


def _numeric(values: Sequence) -> bool:
    return len(values) > 1 and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in values
    )


def _plots(plan: Plan, rows: list[dict], out: Path) -> list[tuple[str, str]]:
    """Heat maps over L_a x L_rho (or the first two numeric axes) and line plots per axis;
    (file name, caption) of each."""
    axes = plan.axes
    numeric = [a for a, v in axes.items() if _numeric(v)]
    facet = "scenario" if "scenario" in axes else None
    facets = (
        sorted({r[facet] for r in rows}, key=[r[facet] for r in rows].index) if facet else [None]
    )
    # Both advice axes make the heat map even when their values are schedules (shown by label).
    pair = SCHEDULE_AXES if set(SCHEDULE_AXES) <= set(axes) else tuple(numeric[:2])
    view = _View(plan, rows, out, facet, facets)
    heat = _heatmaps(view, *pair) if len(pair) == 2 else []
    return heat + [_line_plot(view, axis) for axis in numeric]


@dataclass(frozen=True)
class _View:
    """What every sweep figure is drawn from: the runs, faceted by scenario if it varies."""

    plan: Plan
    rows: list[dict]
    out: Path
    facet: str | None
    facets: list

    def others(self, shown: Sequence[str | None]) -> list[str]:
        return [a for a in self.plan.axes if a not in shown]

    def facet_rows(self, f) -> list[dict]:
        return [r for r in self.rows if self.facet is None or r[self.facet] == f]


def _tick(v) -> str:
    return f"{v:g}" if isinstance(v, int | float) else str(v)


def _axis_label(axis: str) -> str:
    return {
        "policy_shaping": "L_a (policy shaping)",
        "reward_shaping": "L_rho (reward shaping)",
    }.get(axis, axis)


def _heatmaps(view: _View, x: str, y: str) -> list[tuple[str, str]]:
    """One figure per metric, a panel per scenario, every panel on one colour scale (one
    colour bar), what was averaged over written on the figure."""
    from dronecoach.reporting import figure, save

    axes, facets, facet, out, plan = view.plan.axes, view.facets, view.facet, view.out, view.plan
    figures: list[tuple[str, str]] = []
    rest = view.others((x, y, facet))
    averaged = f"averaged over {', '.join(rest)} and seeds" if rest else "mean over seeds"
    for metric, label, cmap in (
        ("mean_return", "mean episode return", "viridis"),
        ("mean_steps", "mean steps per episode", "magma_r"),
    ):
        xs = [axis_value_label(x, v) for v in axes[x]]
        ys = [axis_value_label(y, v) for v in axes[y]]
        grids = []
        for f in facets:
            cells = {(c[x], c[y]): c for c in group_rows(view.facet_rows(f), (x, y))}
            grids.append(
                np.array([[cells.get((xv, yv), {}).get(metric, np.nan) for xv in xs] for yv in ys])
            )
        finite = np.concatenate([g[np.isfinite(g)] for g in grids]) if grids else np.array([])
        vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        fig = figure(figsize=(4.2 * len(facets) + 1.2, 4.3), layout="constrained")
        panels = fig.subplots(1, len(facets), squeeze=False)
        for panel, f, grid in zip(panels[0], facets, grids, strict=True):
            im = panel.imshow(grid, origin="lower", cmap=cmap, aspect="auto", vmin=vmin, vmax=vmax)
            panel.set_xticks(range(len(xs)), [_tick(v) for v in xs], rotation=30, ha="right")
            panel.set_yticks(range(len(ys)), [_tick(v) for v in ys])
            panel.set_xlabel(_axis_label(x))
            panel.set_ylabel(_axis_label(y))
            panel.set_title(f if f is not None else plan.spec.name)
            if grid.size <= 64:
                for (j, i), v in np.ndenumerate(grid):
                    if np.isfinite(v):
                        light = im.norm(v) > 0.5 if cmap == "viridis" else im.norm(v) < 0.5
                        panel.text(
                            i,
                            j,
                            f"{v:.0f}",
                            ha="center",
                            va="center",
                            color="k" if light else "w",
                            fontsize=7,
                        )
        fig.colorbar(im, ax=list(panels[0]), label=f"{label} (one scale for every panel)")
        fig.suptitle(f"{plan.spec.name}: {label}, {averaged}", fontsize=10)
        name = f"heatmap_{metric}.png"
        save(fig, out / name)
        figures.append((name, f"{label} over {x} x {y}, {averaged}"))
    return figures


MAX_LINES = 8  # lines per panel before the rest of the axes are pooled (and said so)


def _line_plot(view: _View, axis: str) -> tuple[str, str]:
    """Mean return over one axis: a panel per scenario, a line per combination of the other
    axes (not pooled over them: pooling mixes, e.g., careless trainers into every point),
    ticks at the axis values, a shared y-axis."""
    from dronecoach.reporting import PALETTE, figure, save

    axes, facets, facet, out = view.plan.axes, view.facets, view.facet, view.out
    others = view.others((axis, facet))
    # Lines for combinations of the other axes, as many of them as fit MAX_LINES.
    shown: list[str] = []
    combos = 1
    for a in others:
        if combos * len(axes[a]) > MAX_LINES:
            break
        shown.append(a)
        combos *= len(axes[a])
    pooled = [a for a in others if a not in shown]
    fig = figure(figsize=(4.6 * len(facets) + 0.4, 4.2), layout="constrained")
    panels = fig.subplots(1, len(facets), squeeze=False, sharey=True)[0]
    xs_all = list(axes[axis])
    for panel, f in zip(panels, facets, strict=True):
        sub = view.facet_rows(f)
        groups = group_rows(sub, (*shown, axis)) if shown else group_rows(sub, (axis,))
        keys = list(dict.fromkeys(tuple(c[a] for a in shown) for c in groups))
        for i, key in enumerate(keys):
            agg = {c[axis]: c for c in groups if c["runs"] and tuple(c[a] for a in shown) == key}
            xs = [v for v in xs_all if v in agg]
            color = PALETTE[i % (len(PALETTE) - 1)]
            label = ", ".join(f"{a}={_tick(v)}" for a, v in zip(shown, key, strict=True))
            panel.plot(xs, [agg[v]["mean_return"] for v in xs], marker="o", color=color,
                       label=label or "mean return")  # fmt: skip
            panel.fill_between(
                xs,
                [agg[v]["ci95_low"] for v in xs],
                [agg[v]["ci95_high"] for v in xs],
                color=color,
                alpha=0.18,
            )
        panel.set_xticks(xs_all, [_tick(v) for v in xs_all])
        panel.set_xlabel(_axis_label(axis))
        panel.set_title(f if f is not None else view.plan.spec.name, fontsize=10)
        panel.grid(alpha=0.3)
    panels[0].set_ylabel("mean episode return (95 % CI over seeds)")
    if shown:
        panels[0].legend(fontsize=7)
    what = "mean over seeds" + (f", pooled over {', '.join(pooled)}" if pooled else "")
    fig.suptitle(f"{view.plan.spec.name}: mean return over {axis} ({what})", fontsize=10)
    name = f"line_{axis.replace('.', '_')}.png"
    save(fig, out / name)
    caption = f"mean return over {axis}"
    caption += f", one line per {', '.join(shown)}" if shown else ""
    caption += f", pooled over {', '.join(pooled)}" if pooled else ""
    return name, caption


def _write_table(path: Path, header: list[str], rows: list[list]) -> None:
    """A CSV of plain rows, atomically (temporary file, then rename)."""
    import csv

    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
    tmp.replace(path)


def _cells(rows: Sequence[dict], columns: Sequence[str]) -> list[list[str]]:
    def fmt(v) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    return [[fmt(r.get(c, "")) for c in columns] for r in rows]


def write_outputs(plan: Plan, store: Store, out: Path, plots: bool = True) -> dict[str, Path]:
    """All sweep outputs from what the store holds now; returns the paths by role."""

    axis_cols = list(plan.axes)
    episodes: list[list] = []
    rows = run_rows(plan, store, episodes)
    run_cols = ["run", *axis_cols, "replicate", "seed", "key", "status", "error", *RUN_METRICS]
    cells = group_rows(rows, axis_cols) if axis_cols else [_aggregate(rows)]
    trainers = pool_choices(plan, store)
    paths = {
        "runs": out / "runs.csv",
        "cells": out / "cells.csv",
        "trainers": out / "trainers.csv",
        "report": out / "report.md",
        "episodes": out / "episodes.csv",
    }
    write_csv(paths["runs"], rows, run_cols)
    write_csv(paths["cells"], cells, [*axis_cols, *CELL_METRICS])
    write_csv(paths["trainers"], trainers, TRAINER_COLUMNS)
    _write_table(paths["episodes"], episode_columns(plan), episodes)
    figures = _plots(plan, rows, out) if plots and any(r["status"] == "ok" for r in rows) else []
    for name, _ in figures:
        paths[name] = out / name

    ok = sum(r["status"] == "ok" for r in rows)
    failed = [r for r in rows if r["status"] == "failed"]
    lines = [
        f"# Sweep `{plan.spec.name}`",
        "",
        f"{len(rows)} runs ({plan.cells} cells x {plan.spec.seeds} seeds): {ok} finished, "
        f"{len(failed)} failed, {len(rows) - ok - len(failed)} missing; "
        f"{len(plan.pools)} trainer pools.",
        "",
        "A run is one agent's training for one cell (combination of axis values) and one seed "
        "(agent index). Cell statistics are over the runs' mean episode returns; the interval "
        "is Student-t 95 %.",
        "",
        "## Axes",
        "",
        *(f"- `{a}`: {', '.join(map(str, v))}" for a, v in plan.axes.items()),
        "",
    ]
    for name, caption in figures:
        lines += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    done_cells = [c for c in cells if c.get("runs")]
    if done_cells:
        # Per scenario (returns are not comparable across maps), cells with the same numbers
        # (an unadvised run shared by advice settings) shown once.
        by_scenario: dict = {}
        for c in sorted(done_cells, key=lambda c: -c["mean_return"]):
            seen = by_scenario.setdefault(c.get("scenario"), {})
            seen.setdefault(tuple(c[m] for m in CELL_METRICS[:6]), c)
        best = [c for group in by_scenario.values() for c in list(group.values())[:5]]
        lines += [
            "## Best cells by mean return" + (", per scenario" if len(by_scenario) > 1 else ""),
            "",
            md_table(cols := [*axis_cols, *CELL_METRICS[:6]], _cells(best, cols)),
            "",
        ]
    if trainers:
        lines += [
            "## Trainers",
            "",
            md_table(TRAINER_COLUMNS, _cells(trainers, TRAINER_COLUMNS)),
            "",
        ]
    if failed:
        lines += ["## Failed runs", ""]
        lines += [f"- run {r['run']} (`{r['key']}`): {r['error']}" for r in failed[:20]]
        if len(failed) > 20:
            lines.append(f"- ... {len(failed) - 20} more in runs.csv")
        lines.append("")
    tmp = paths["report"].with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines))
    tmp.replace(paths["report"])
    (out / "axes.json").write_text(json.dumps(plan.axes, indent=1))
    return paths
