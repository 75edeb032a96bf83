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

from dronecoach.reporting import PALETTE, figure, save

if TYPE_CHECKING:  # the figure process imports this module alone: keep it light
    from dronecoach.experiment.results import Curves

# The paper's conditions keep their colours in every figure; others take the next ones.
COLORS = {
    "autonomous": PALETTE[0],
    "policy_shaping": PALETTE[1],
    "reward_shaping": PALETTE[2],
    "policy_and_reward_shaping": PALETTE[3],
}
TRAINER_COLOR = PALETTE[-1]


# Other conditions: the palette's remaining colours first (its yellow is too light for lines).
_OTHERS = (PALETTE[4], PALETTE[5], PALETTE[2], PALETTE[3], PALETTE[1], PALETTE[0])


def _color(condition: str, i: int) -> str:
    return COLORS.get(condition, _OTHERS[i % len(_OTHERS)])


def mean_interval(values: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Per column of (agents, episodes): the mean and the half-width of its Student-t interval
    (0 with one agent)."""
    from scipy.special import stdtrit

    values = np.asarray(values, float)
    n = values.shape[0]
    mean = values.mean(axis=0)
    if n < 2:
        return mean, np.zeros_like(mean)
    half = stdtrit(n - 1, 0.5 + level / 2) * values.std(axis=0, ddof=1) / np.sqrt(n)
    return mean, half


def learning_curves(
    curves: Curves, path: Path, title: str = "", trainer: dict[str, np.ndarray] | None = None
) -> Path:
    """Mean return per episode per condition, band = the 95 % interval of that mean over
    agents; `trainer`: per scenario, the learning curve of the agent chosen as trainer (the
    paper's Fig. 5 draws it). Every panel shares one y-axis so scenarios compare by eye.

    Top row: the environment's return; bottom row: the return the agents received (after
    reward shaping), which is what the paper's reward-shaping curves show.
    """
    trainer = trainer or {}
    fig = figure(figsize=(5.5 * len(curves), 7))
    axes = fig.subplots(2, len(curves), squeeze=False, sharey=True)
    agents = max((v[0].shape[0] for conds in curves.values() for v in conds.values()), default=0)
    for col, (scenario, conds) in enumerate(curves.items()):
        for row in range(2):
            ax = axes[row, col]
            for i, (cond, both) in enumerate(conds.items()):
                values = both[row]
                mean, half = mean_interval(values)
                x = np.arange(1, values.shape[1] + 1)
                ax.plot(x, mean, color=_color(cond, i), label=cond.replace("_", " "), lw=1.8)
                ax.fill_between(x, mean - half, mean + half, color=_color(cond, i), alpha=0.18)
            if scenario in trainer:
                t = np.asarray(trainer[scenario])
                x = np.arange(1, len(t) + 1)
                ax.plot(x, t, color=TRAINER_COLOR, lw=1.2, ls="--", label="trainer (own curve)")
            kind = "environment return" if row == 0 else "received return (after shaping)"
            ax.set_title(f"{scenario}: {kind}", fontsize=10)
            ax.set_xlabel("episode")
            ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
            ax.set_ylabel("return per episode (reward units)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle(
        (f"{title}\n" if title else "")
        + f"mean over agents (n = {agents}), band: 95 % interval of the mean",
        fontsize=11,
    )
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.07, top=0.88, wspace=0.12, hspace=0.32)
    return save(fig, path)


def execution_time(per_agent: dict[tuple[str, str], tuple[list, list]], path: Path) -> Path:
    """Wall time and steps of each agent's training per condition and scenario (the paper's
    Fig. 7): the mean over agents with its 95 % interval, the agents as dots. `per_agent`:
    (scenario, condition) -> (wall seconds per agent, total steps per agent)."""
    scenarios = list(dict.fromkeys(s for s, _ in per_agent))
    conditions = list(dict.fromkeys(c for _, c in per_agent))
    fig = figure(figsize=(11, 4.4))
    axes = fig.subplots(1, 2)
    wall_max = max((max(v[0], default=0) for v in per_agent.values()), default=0)
    scale, unit = (1000.0, "ms") if wall_max < 1 else (1.0, "s")
    width = 0.8 / max(len(conditions), 1)
    for ax, col, factor, label in (
        (axes[0], 0, scale, f"wall time per agent ({unit})"),
        (axes[1], 1, 1, "agent steps per agent (all episodes)"),
    ):
        for i, cond in enumerate(conditions):
            for j, scenario in enumerate(scenarios):
                if (scenario, cond) not in per_agent:
                    continue
                vals = np.asarray(per_agent[(scenario, cond)][col], float) * factor
                mean, half = mean_interval(vals[:, None])
                x = j + (i - (len(conditions) - 1) / 2) * width
                ax.scatter(
                    np.full(len(vals), x), vals, s=6, color=_color(cond, i), alpha=0.35, lw=0
                )
                ax.errorbar(
                    x, mean[0], yerr=half[0], fmt="o", color=_color(cond, i), ms=5, capsize=3,
                    label=cond.replace("_", " ") if j == 0 else None,
                )  # fmt: skip
        ax.set_xticks(range(len(scenarios)), scenarios)
        ax.set_xlabel("scenario")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    if 0 < wall_max < 0.01:  # a few ms: the timer's noise is the size of the differences
        axes[0].text(
            0.02, 0.97, "under 10 ms per agent: mostly timer noise;\nthe steps (right) are the measure",
            transform=axes[0].transAxes, va="top", fontsize=7, color="0.3",
        )  # fmt: skip
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(conditions), fontsize=8, frameon=False)
    fig.suptitle(
        "Training cost per agent: mean with 95 % interval over agents (dots: agents)", fontsize=11
    )
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.22, top=0.9, wspace=0.25)
    return save(fig, path)


def channel_comparison(
    voice: Curves, direct: Curves, advised: set[tuple[str, str]], path: Path, channel: str
) -> Path:
    """Per advised condition (rows) and scenario (columns), the difference of environment
    return per episode through this channel minus the lossless direct channel with the same
    seeds: the mean of the agents' paired differences with its 95 % interval. One panel per
    condition, so lines never pile up; every panel shares its y-axis."""
    conds = list(dict.fromkeys(c for _, c in sorted(advised, key=lambda k: k[1])))
    order = [c for s in voice for c in voice[s] if c in conds]
    conds = list(dict.fromkeys(order))
    fig = figure(figsize=(4.8 * len(voice), 2.6 * max(len(conds), 1) + 0.8))
    axes = fig.subplots(max(len(conds), 1), len(voice), squeeze=False, sharey=True, sharex=True)
    for col, (scenario, by_cond) in enumerate(voice.items()):
        for row, cond in enumerate(conds):
            ax = axes[row, col]
            if (scenario, cond) in advised and cond in direct.get(scenario, {}):
                diff = by_cond[cond][0] - direct[scenario][cond][0]
                mean, half = mean_interval(diff)
                x = np.arange(1, diff.shape[1] + 1)
                ax.plot(x, mean, color=_color(cond, row), lw=1.6)
                ax.fill_between(x, mean - half, mean + half, color=_color(cond, row), alpha=0.2)
            ax.axhline(0, color="0.3", lw=0.8)
            ax.set_title(f"{scenario}: {cond.replace('_', ' ')}", fontsize=9)
            ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(f"{channel} − direct\n(env return)", fontsize=8)
            if row == len(conds) - 1:
                ax.set_xlabel("episode")
    fig.suptitle(
        f"Cost of the {channel} channel: paired difference per episode, mean over agents "
        "with 95 % interval",
        fontsize=10,
    )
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
