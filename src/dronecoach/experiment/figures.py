"""The run report's figures: learning curves (the paper's Fig. 5), execution time (Fig. 7), and
a lossy channel's curves against the direct channel's.

Each takes plain data (`Curves`, summary rows), never agents, so it can be drawn in the
report's figure process (`reporting.Painter`) from a small message.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.ticker
import numpy as np

from dronecoach.reporting import figure, save

if TYPE_CHECKING:  # the figure process imports this module alone: keep it light
    from dronecoach.experiment.results import Curves

COLORS = {
    "autonomous": "tab:blue",
    "policy_shaping": "tab:orange",
    "reward_shaping": "tab:green",
    "policy_and_reward_shaping": "tab:red",
}


def _color(condition: str, i: int) -> str:
    return COLORS.get(condition, f"C{i + 4}")


def learning_curves(curves: Curves, path: Path, title: str = "") -> Path:
    """Mean return per episode per condition, band = one standard deviation over agents.

    Top row: the environment's return; bottom row: the return the agents received (after
    reward shaping), which is what the paper's reward-shaping curves show.
    """
    fig = figure(figsize=(5.5 * len(curves), 7))
    axes = fig.subplots(2, len(curves), squeeze=False)
    for col, (scenario, conds) in enumerate(curves.items()):
        for row in range(2):
            ax = axes[row, col]
            for i, (cond, both) in enumerate(conds.items()):
                values = both[row]
                mean, std = values.mean(axis=0), values.std(axis=0)
                x = np.arange(1, values.shape[1] + 1)
                ax.plot(x, mean, color=_color(cond, i), label=cond.replace("_", " "), lw=1.8)
                ax.fill_between(x, mean - std, mean + std, color=_color(cond, i), alpha=0.15)
            kind = "environment return" if row == 0 else "received return (after shaping)"
            ax.set_title(f"{scenario}: {kind}", fontsize=10)
            ax.set_xlabel("episode")
            ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
            ax.set_ylabel("mean return over agents")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="lower right")
    top = 0.9 if title else 0.95
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.07, top=top, wspace=0.22, hspace=0.32)
    return save(fig, path)


def execution_time(summary: list[dict], path: Path) -> Path:
    """Wall time and total agent steps per condition and scenario (the paper's Fig. 7)."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in summary))
    conditions = list(dict.fromkeys(r["condition"] for r in summary))
    by = {(r["scenario"], r["condition"]): r for r in summary}
    fig = figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2)
    width = 0.8 / len(conditions)
    wall_max = max((r["wall_seconds"] for r in summary), default=0)
    scale, unit = (1000.0, "ms") if wall_max < 1 else (1.0, "s")
    for ax, key, factor, label in (
        (axes[0], "wall_seconds", scale, f"wall time of the agents' training ({unit})"),
        (axes[1], "total_steps", 1, "total agent steps"),
    ):
        for i, cond in enumerate(conditions):
            vals = [by[(s, cond)][key] * factor if (s, cond) in by else 0 for s in scenarios]
            x = np.arange(len(scenarios)) + i * width
            ax.bar(x, vals, width, color=_color(cond, i), label=cond.replace("_", " "))
        ax.set_xticks(np.arange(len(scenarios)) + width * (len(conditions) - 1) / 2, scenarios)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(conditions), fontsize=8, frameon=False)
    fig.suptitle("Execution time per scenario and condition", fontsize=11)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.2, top=0.9, wspace=0.25)
    return save(fig, path)


def channel_comparison(
    voice: Curves, direct: Curves, advised: set[tuple[str, str]], path: Path, channel: str
) -> Path:
    """Environment-return curves of the advised conditions through this channel (solid) and
    through the lossless direct channel with the same seeds (dashed)."""
    fig = figure(figsize=(5.5 * len(voice), 3.8))
    axes = fig.subplots(1, len(voice), squeeze=False)
    for ax, (scenario, conds) in zip(axes[0], voice.items(), strict=True):
        for i, cond in enumerate(conds):
            if (scenario, cond) not in advised:
                continue
            for curves, style, label in ((voice, "-", channel), (direct, "--", "direct")):
                values = curves[scenario][cond][0]
                x = np.arange(1, values.shape[1] + 1)
                name = f"{cond.replace('_', ' ')} ({label})"
                ax.plot(x, values.mean(axis=0), style, color=_color(cond, i), lw=1.6, label=name)
        ax.set_title(scenario, fontsize=10)
        ax.set_xlabel("episode")
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        ax.set_ylabel("mean environment return")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return save(fig, path)


def warm_up() -> None:
    """Draw a small labelled figure into memory: the figure process pays matplotlib's first-draw
    costs (fonts, text layout, the Agg renderer) before the run's figures arrive."""
    import io

    fig = figure(figsize=(3, 2))
    ax = fig.subplots()
    ax.plot([1, 2], [1, 2], label="warm")
    ax.fill_between([1, 2], [0, 1], [2, 3], alpha=0.15)
    ax.set_title("warm")
    ax.set_xlabel("episode")
    ax.legend()
    fig.savefig(io.BytesIO(), format="png")
