"""The fit's outputs: settings.csv (every setting ranked), residuals.csv (the best setting's
residual per cell), paper-fitted.toml (the best setting as an experiment file), fit.png (ours
against the paper's, best setting) and report.md (best settings, residuals, sensitivity, which
claims hold there)."""

from __future__ import annotations

from pathlib import Path

from dronecoach.experiment.results import write_csv
from dronecoach.fit.runner import (
    FitSpec,
    Setting,
    claims_at,
    fitted_axes,
    fitted_config,
    parse_reading,
    sensitivity,
    write_preset,
)
from dronecoach.reporting import md_table
from dronecoach.sweep.spec import Plan


def _fmt(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _table(header: list[str], rows: list[list]) -> list[str]:
    return md_table(header, [[_fmt(c) for c in r] for r in rows]).splitlines()


def plot_fit(setting: Setting, path: Path, title: str) -> None:
    """Ours (with 95 % intervals) against the paper's value, means and spreads: colour =
    scenario, marker = condition, hollow = the paper's value outside our interval (all in
    the legend), the diagonal = agreement."""
    from matplotlib.lines import Line2D

    from dronecoach.reporting import PALETTE, figure, save

    fig = figure(figsize=(11, 4.8), layout="constrained")
    axes = fig.subplots(1, 2)
    table = setting.score.table_residuals
    markers = ["o", "s", "^", "D", "v", "P"]
    scenarios = list(dict.fromkeys(r.name.split(" / ")[0] for r in table))
    conditions = list(dict.fromkeys(r.name.split(" / ")[1] for r in table))
    for ax, what in zip(axes, ("mean", "std"), strict=True):
        rs = [r for r in table if r.name.endswith(what)]
        for r in rs:
            scenario, condition = r.name.split(" / ")[:2]
            color = PALETTE[scenarios.index(scenario) % len(PALETTE)]
            ax.errorbar(
                r.paper,
                r.ours,
                yerr=[[r.ours - r.low], [r.high - r.ours]],
                fmt=markers[conditions.index(condition) % len(markers)],
                color=color,
                capsize=3,
                ms=6,
                mfc="white" if not r.inside else color,
            )
        lo = min(min(r.low for r in rs), min(r.paper for r in rs))
        hi = max(max(r.high for r in rs), max(r.paper for r in rs))
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        ax.set_xlabel(f"paper's {what} (reward units)")
        ax.set_ylabel(f"ours: {what} with 95 % interval")
        ax.set_title(f"{'means' if what == 'mean' else 'spreads'}: ours against the paper's")
        ax.grid(alpha=0.3)
    handles = [
        Line2D([], [], color=PALETTE[i % len(PALETTE)], marker="o", ls="", label=s)
        for i, s in enumerate(scenarios)
    ]
    handles += [
        Line2D(
            [], [], color="0.3", marker=markers[i % len(markers)], ls="", label=c.replace("_", " ")
        )
        for i, c in enumerate(conditions)
    ]
    handles += [
        Line2D([], [], color="0.3", marker="o", mfc="white", ls="", label="paper outside our interval"),
        Line2D([], [], color="k", ls="--", lw=0.8, label="ours = paper"),
    ]  # fmt: skip
    fig.legend(handles=handles, loc="outside right center", fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=10)
    save(fig, path)


def write_fit_report(spec: FitSpec, plan: Plan, settings: list[Setting], out: Path) -> dict:
    reading = parse_reading(spec.reading)
    axes = fitted_axes(plan)
    paths = {
        "settings": out / "settings.csv",
        "residuals": out / "residuals.csv",
        "preset": out / "paper-fitted.toml",
        "figure": out / "fit.png",
        "report": out / "report.md",
    }
    rows = []
    for rank, s in enumerate(settings, 1):
        rows.append(
            {
                "rank": rank,
                **s.values,
                "score": s.score.score,
                "inside": s.score.inside,
                "cells": len(s.score.table_residuals),
            }
        )
    write_csv(paths["settings"], rows, ["rank", *axes, "score", "inside", "cells"])
    best = settings[0]
    res_rows = [r.__dict__ | {"inside": r.inside} for r in best.score.residuals]
    write_csv(paths["residuals"], res_rows, ["name", "paper", "ours", "low", "high", "z", "inside"])
    shown = ", ".join(f"{k} = {v!r}" for k, v in best.values.items()) or "the base"
    write_preset(
        paths["preset"],
        fitted_config(plan, best),
        f"The paper's protocol with the unstated choices fitted to its Table ({spec.reading}):\n"
        f"{shown}; score {best.score.score:.2f} (rms residual in interval half-widths), "
        f"{best.score.inside} of {len(best.score.table_residuals)} Table values inside our "
        f"95 % intervals.\nWritten by `dronecoach fit` ({spec.name}).",
    )
    plot_fit(best, paths["figure"], f"{spec.name}: best setting ({shown})")

    lines = [
        f"# Fit `{spec.name}`: which world explains the paper?",
        "",
        f"{len(settings)} settings over {', '.join(axes) or 'no axis'}; each runs the paper's "
        f"four conditions in {', '.join(str(v) for v in plan.axes['scenario'])} with "
        f"{plan.spec.seeds} agents x {plan.base.episodes} episodes. Reading fitted: "
        f"**{reading.label}** ({reading.short}). Score: root mean square of the residuals "
        "z = (paper - ours) / (our 95 % interval's half-width on the paper's side), over the "
        f"Table's values and the paper's three run-time ratios (weight {spec.time_weight:g}); "
        "|z| <= 1: the paper's value lies in our interval.",
        "",
        "## Best settings",
        "",
        *_table(
            ["rank", *axes, "score", "Table values inside"],
            [
                [r["rank"], *(r[a] for a in axes), r["score"], f"{r['inside']} / {r['cells']}"]
                for r in rows[:10]
            ],
        ),
        "",
        f"## Residual per cell (best setting: {shown})",
        "",
        *_table(
            ["value", "paper", "ours", "95 % interval", "z", "inside"],
            [
                [
                    r.name,
                    r.paper,
                    r.ours,
                    f"[{r.low:.3g}, {r.high:.3g}]",
                    r.z,
                    "yes" if r.inside else "no",
                ]
                for r in best.score.residuals
            ],
        ),
        "",
        "![ours against the paper's](fit.png)",
        "",
    ]
    resist = [r.name for r in best.score.table_residuals if not r.inside]
    if resist:
        lines += [
            f"Cells that resist (paper outside our interval at the best setting): "
            f"{', '.join(resist)}; the median |z| of those is "
            f"{sorted(abs(r.z) for r in best.score.table_residuals if not r.inside)[len(resist) // 2]:.1f}.",
            "",
        ]
    else:
        lines += ["Every Table value lies inside our 95 % interval at the best setting.", ""]
    lines += [
        "## Sensitivity",
        "",
        "The best score reachable with one axis held at each value (the others free):",
        "",
    ]
    for axis, prof in sensitivity(plan, settings).items():
        lines += [f"- `{axis}`: " + ", ".join(f"{v!r} -> {sc:.2f}" for v, sc in prof)]
    lines += ["", f"## The paper's claims at the best setting ({reading.short})", ""]
    lines += _table(
        ["claim", "scenario", "verdict", "margin", "95 % interval"],
        [
            [
                v.claim.text,
                v.scenario,
                v.verdict,
                v.margin,
                f"[{v.margin_low:.3g}, {v.margin_high:.3g}]",
            ]
            for v in claims_at(best, reading)
        ],
    )
    paths["report"].write_text("\n".join(lines) + "\n")
    return paths
