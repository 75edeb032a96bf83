"""The run report: learning curves (the paper's Fig. 5), execution time (Fig. 7), our table
beside the paper's Table, and a check of which of the paper's claims hold here."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib.ticker
import numpy as np

from dronecoach.experiment.protocol import ExperimentResult
from dronecoach.experiment.readings import (
    PAPER_CLAIMS,
    READINGS,
    CellStatistics,
    reading_fits,
    statistics_by_cell,
    verdicts,
)
from dronecoach.experiment.results import summary_rows
from dronecoach.experiment.step_limit import step_limit_warning
from dronecoach.experiment.tasks import AgentResult
from dronecoach.learning.qlearning import EpisodeStats
from dronecoach.reporting import figure, md_table, plot_confusion, save

# Millán-Arias et al., SCCC 2022, Table "Average and standard deviation of the reward obtained
# by the agents" (../shared/seed/000_94342873eb72d253.txt); scenario "open" is "Without
# obstacles", "pillars" is "With obstacles". tests/test_report.py checks these against the seed.
PAPER_TABLE: dict[tuple[str, str], tuple[float, float]] = {
    ("open", "autonomous"): (854.7, 264.6),
    ("open", "policy_shaping"): (952.2, 64.8),
    ("open", "reward_shaping"): (738.6, 147.1),
    ("open", "policy_and_reward_shaping"): (808.2, 40.5),
    ("pillars", "autonomous"): (902.4, 200.0),
    ("pillars", "policy_shaping"): (979.6, 50.4),
    ("pillars", "reward_shaping"): (765.5, 139.2),
    ("pillars", "policy_and_reward_shaping"): (819.1, 35.8),
}
# Execution times in hours given in the paper's text (the others are only in its Fig. 7).
PAPER_HOURS = {
    ("open", "autonomous"): 48.5,
    ("pillars", "autonomous"): 23.8,
    ("open", "policy_and_reward_shaping"): 21.6,
    ("pillars", "policy_and_reward_shaping"): 13.1,
}
COLORS = {
    "autonomous": "tab:blue",
    "policy_shaping": "tab:orange",
    "reward_shaping": "tab:green",
    "policy_and_reward_shaping": "tab:red",
}


def _color(condition: str, i: int) -> str:
    return COLORS.get(condition, f"C{i + 4}")


def _groups(agents: Sequence[AgentResult]) -> dict[str, dict[str, list[AgentResult]]]:
    out: dict[str, dict[str, list[AgentResult]]] = {}
    for a in agents:
        out.setdefault(a.scenario, {}).setdefault(a.condition, []).append(a)
    return out


def plot_learning_curves(agents: Sequence[AgentResult], path: Path, title: str = "") -> None:
    """Mean return per episode per condition, band = one standard deviation over agents.

    Top row: the environment's return; bottom row: the return the agents received (after
    reward shaping), which is what the paper's reward-shaping curves show.
    """
    groups = _groups(agents)
    fig = figure(figsize=(5.5 * len(groups), 7))
    axes = fig.subplots(2, len(groups), squeeze=False)
    for col, (scenario, conds) in enumerate(groups.items()):
        for row, attr in enumerate(("env_return", "received_return")):
            ax = axes[row, col]
            for i, (cond, group) in enumerate(conds.items()):
                values = np.array([[getattr(e, attr) for e in a.episodes] for a in group])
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
    save(fig, path)


def plot_execution_time(summary: list[dict], path: Path) -> None:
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
            ax.bar(np.arange(len(scenarios)) + i * width, vals, width, color=_color(cond, i),
                   label=cond.replace("_", " "))  # fmt: skip
        ax.set_xticks(np.arange(len(scenarios)) + width * (len(conditions) - 1) / 2, scenarios)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(conditions), fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.2, top=0.96, wspace=0.25)
    save(fig, path)


def plot_channel_comparison(
    voice: Sequence[AgentResult], direct: Sequence[AgentResult], path: Path, channel: str
) -> None:
    """Learning curves of the advised conditions through this channel (solid) and through the
    lossless direct channel with the same seeds (dashed)."""
    groups_v, groups_d = _groups(voice), _groups(direct)
    fig = figure(figsize=(5.5 * len(groups_v), 3.8))
    axes = fig.subplots(1, len(groups_v), squeeze=False)
    for ax, (scenario, conds) in zip(axes[0], groups_v.items(), strict=True):
        for i, (cond, group) in enumerate(conds.items()):
            if not any(
                e.action_advice_intended + e.reward_advice_intended
                for a in group
                for e in a.episodes
            ):
                continue
            for agents, style, label in (
                (group, "-", channel),
                (groups_d[scenario][cond], "--", "direct"),
            ):
                values = np.array([[e.env_return for e in a.episodes] for a in agents])
                x = np.arange(1, values.shape[1] + 1)
                ax.plot(x, values.mean(axis=0), style, color=_color(cond, i), lw=1.6,
                        label=f"{cond.replace('_', ' ')} ({label})")  # fmt: skip
        ax.set_title(scenario, fontsize=10)
        ax.set_xlabel("episode")
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        ax.set_ylabel("mean environment return")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    save(fig, path)


def channel_sections(
    result: ExperimentResult, out: Path, baseline: ExperimentResult | None = None
) -> list[str]:
    """The channel's observed confusion, its expected delivery rates, and (with a baseline run
    through the direct channel) how much learning the channel's errors cost."""
    from dronecoach.core.actions import ACTION_NAMES, EVALUATION_NAMES

    name = result.channel_name
    episodes = [e for a in result.agents for e in a.episodes]
    empty = EpisodeStats()
    act = sum((e.action_confusion for e in episodes), empty.action_confusion)
    ev = sum((e.evaluation_confusion for e in episodes), empty.evaluation_confusion)
    expected = result.channel.confusion() if result.channel is not None else None
    rows = []
    for kind, m, labels, exp in (
        ("action advice", act, ACTION_NAMES, None if expected is None else expected[0]),
        ("evaluations", ev, EVALUATION_NAMES, None if expected is None else expected[1]),
    ):
        n = int(m.sum())
        right = int(np.trace(m[:, : len(labels)]))
        rejected = int(m[:, -1].sum())
        exp_right = "–" if exp is None else f"{100 * np.mean(np.diag(exp[:, : len(labels)])):.1f} %"
        rows.append([kind, n, f"{100 * right / max(n, 1):.1f} %",
                     f"{100 * (n - right - rejected) / max(n, 1):.1f} %",
                     f"{100 * rejected / max(n, 1):.1f} %", exp_right])  # fmt: skip
        if n:
            fname = f"channel_{kind.split()[0]}.png"
            plot_confusion(m, labels, [*labels, "nothing"], out / fname,
                           f"{name}: {kind} (counts over the run)")  # fmt: skip
    sections = [
        f"## The advice channel: {name}",
        "What the agents received against what the trainer meant, counted over every piece of "
        "advice in this run; *expected* is the channel's own rate of delivering the intended "
        "command, averaged over commands (each recording equally likely).",
        md_table(["advice", "given", "as intended", "misheard", "rejected", "expected"], rows),
    ]
    sections += [f"![{k}](channel_{k}.png)" for k in ("action", "evaluations")
                 if (out / f"channel_{k}.png").exists()]  # fmt: skip
    if baseline is not None:
        plot_channel_comparison(result.agents, baseline.agents, out / "channel_vs_direct.png", name)
        ours = {(r["scenario"], r["condition"]): r for r in summary_rows(result.agents)}
        base = {(r["scenario"], r["condition"]): r for r in summary_rows(baseline.agents)}
        cmp_rows = [
            [s, c.replace("_", " "), f"{base[(s, c)]['mean_return']:.1f}",
             f"{ours[(s, c)]['mean_return']:.1f}",
             f"{ours[(s, c)]['mean_return'] - base[(s, c)]['mean_return']:+.1f}",
             f"[{ours[(s, c)]['ci95_low']:.1f}, {ours[(s, c)]['ci95_high']:.1f}]"]
            for (s, c) in ours if (s, c) in base
        ]  # fmt: skip
        sections += [
            "### Learning through this channel against the direct channel",
            "The same config and seeds with the lossless direct channel (the autonomous "
            "condition is identical by construction).",
            md_table(["scenario", "condition", "direct", name, "difference", "95 % CI"], cmp_rows),
            "![channel vs direct](channel_vs_direct.png)",
        ]
    return sections


def _ci(cell: CellStatistics, col: str) -> str:
    lo, hi = cell.interval(col)
    return f"{cell.point[col]:.1f} [{lo:.1f}, {hi:.1f}]"


def readings_sections(cells: dict[tuple[str, str], CellStatistics]) -> list[str]:
    """The paper's Table under every reading, which reading fits its pattern, and each claim's
    verdict under each reading (bootstrap 95 % intervals over agents)."""
    keys = [k for k in cells if k in PAPER_TABLE] or list(cells)
    mean_rows = [
        [s, c.replace("_", " "), f"{PAPER_TABLE[(s, c)][0]:.1f}" if (s, c) in PAPER_TABLE
         else "–", _ci(cells[(s, c)], "mean_return"), _ci(cells[(s, c)], "mean_received")]
        for s, c in keys
    ]  # fmt: skip
    spread_rows = [
        [s, c.replace("_", " "), f"{PAPER_TABLE[(s, c)][1]:.1f}" if (s, c) in PAPER_TABLE else "–",
         *(_ci(cells[(s, c)], r.std_column) for r in READINGS)]
        for s, c in keys
    ]  # fmt: skip
    sections = [
        "## The paper's Table under each reading",
        "The paper does not say which return it averages nor which standard deviation it gives. "
        "*env* is the environment's return, *received* the return after reward shaping replaced "
        "rewards; the spread is over *agents* (each agent's mean return), over the episodes of "
        "the mean learning *curve*, or over all *episodes*. Brackets: bootstrap 95 % interval "
        "over agents (2000 resamples of whole learning histories).",
        md_table(["scenario", "condition", "paper mean", "env mean", "received mean"], mean_rows),
        md_table(["scenario", "condition", "paper std", *(r.short for r in READINGS)], spread_rows),
    ]
    fits = reading_fits(cells, PAPER_TABLE)
    if not any(f.claims_tested for f in fits):
        return sections
    fit_rows = [
        [f.reading.short, f.reading.label, f"{f.claims_held} / {f.claims_tested}",
         f"{f.rank_mean:+.2f}", f"{f.rank_spread:+.2f}", f"{f.spread_ratio:.2f}"]
        for f in fits
    ]  # fmt: skip
    best = fits[0]
    runner = fits[1] if len(fits) > 1 else None
    why = (
        f"**{best.reading.label}** ({best.reading.short}) matches the paper's pattern best "
        f"here: {best.claims_held} of its {best.claims_tested} scenario x claim cases hold as "
        f"the paper states them; rank correlation with the paper's cells {best.rank_spread:+.2f} "
        f"for spreads, {best.rank_mean:+.2f} for means"
    )
    if runner is not None:
        why += (
            f" (next: {runner.reading.short}, {runner.claims_held} cases, spread rank "
            f"correlation {runner.rank_spread:+.2f})"
        )
    ratios = {f.reading.short: f.spread_ratio for f in fits}
    why += (
        ". Sizes: our spreads are "
        + ", ".join(f"{ratios[r.short]:.2f}x ({r.short})" for r in READINGS if r.measure == "env")
        + " the paper's (median over cells). The paper's text decides the measure, not these "
        "numbers: it explains the reward-shaping rows by the trainer's 800 for the target, "
        "which only the received return shows. The spread it leaves open; a learning curve "
        "that rises (autonomous) or is held flat by advice gives its 264.6 against 40.5, while "
        "the spread of per-agent means shrinks as episodes are averaged. Which spread wins "
        "here depends on this world's curves: compare the readings' rows above."
    )
    sections += [
        "### Which reading matches the paper",
        "Per reading: how many of the paper's claims (x scenarios) hold here, and the rank "
        "correlation of our eight cells' means and spreads with the paper's; *ratio* is the "
        "median of our spread over the paper's.",
        md_table(
            ["reading", "meaning", "claims held", "rank corr means", "rank corr spreads", "ratio"],
            fit_rows,
        ),
        why,
    ]
    all_v = verdicts(cells)
    scenarios = list(dict.fromkeys(v.scenario for v in all_v))
    rows = []
    for claim in PAPER_CLAIMS:
        for scenario in scenarios:
            row = [claim.text, scenario]
            for r in READINGS:
                v = next(x for x in all_v if x.claim == claim and x.scenario == scenario
                         and x.reading == r)  # fmt: skip
                extra = "" if v.holds else f"; {v.extreme.replace('_', ' ')} is"
                row.append(f"{v.verdict} ({v.margin:+.1f}{extra})")
            rows.append(row)
    sections += [
        "### The paper's claims under each reading",
        "*holds*: the claimed condition is extreme and the bootstrap 95 % interval of its "
        "difference to every other condition excludes 0; *within noise*: the point estimates "
        "agree (or disagree) but an interval crosses 0. In brackets the margin to the runner-up "
        "(positive: in the claim's favour).",
        md_table(["claim", "scenario", *(r.short for r in READINGS)], rows),
    ]
    return sections


def claims(summary: list[dict]) -> list[tuple[str, bool | None, str]]:
    """The paper's main claims, each with whether our numbers agree and the evidence."""
    by = {(r["scenario"], r["condition"]): r for r in summary}
    scenarios = [s for s in ("open", "pillars") if any(k[0] == s for k in by)]
    out = []

    def have(*conds: str) -> bool:
        return all((s, c) in by for s in scenarios for c in conds) and bool(scenarios)

    paper4 = ("autonomous", "policy_shaping", "reward_shaping", "policy_and_reward_shaping")
    if have(*paper4):
        best = {s: max(paper4, key=lambda c: by[(s, c)]["mean_return"]) for s in scenarios}
        out.append((
            "Policy shaping gives the highest average reward in both scenarios.",
            all(b == "policy_shaping" for b in best.values()),
            "highest here: " + ", ".join(f"{s}: {b}" for s, b in best.items()),
        ))  # fmt: skip
        low = {s: min(paper4, key=lambda c: by[(s, c)]["std_return"]) for s in scenarios}
        out.append((
            "Policy and reward shaping together give the lowest standard deviation.",
            all(b == "policy_and_reward_shaping" for b in low.values()),
            "lowest here: " + ", ".join(f"{s}: {b}" for s, b in low.items()),
        ))  # fmt: skip
    if have("autonomous", "reward_shaping"):
        diffs = {
            s: by[(s, "reward_shaping")]["mean_received_return"]
            - by[(s, "autonomous")]["mean_return"]
            for s in scenarios
        }
        out.append((
            "Reward-shaping agents collect less reward than autonomous ones (perfect = 800 < 1000).",
            all(d < 0 for d in diffs.values()),
            "received (reward shaping) minus autonomous: "
            + ", ".join(f"{s}: {d:+.1f}" for s, d in diffs.items()),
        ))  # fmt: skip
    if have("autonomous", "policy_and_reward_shaping"):
        ratio = {
            s: by[(s, "policy_and_reward_shaping")]["total_steps"]
            / by[(s, "autonomous")]["total_steps"]
            for s in scenarios
        }
        out.append((
            "Policy plus reward shaping trains faster than autonomous (paper: 55.5 % and 45.0 % "
            "shorter).",
            all(r < 1 for r in ratio.values()),
            "total steps vs autonomous: " + ", ".join(f"{s}: {100 * (1 - r):.1f} % shorter"
                                                     for s, r in ratio.items()),
        ))  # fmt: skip
    if have("autonomous") and len(scenarios) == 2:
        o, p = (
            by[("open", "autonomous")]["total_steps"],
            by[("pillars", "autonomous")]["total_steps"],
        )
        out.append((
            "Agents need less time in the scenario with obstacles (smaller state space).",
            p < o,
            f"autonomous total steps: open {o}, pillars {p}",
        ))  # fmt: skip
    return out


def write_report(
    result: ExperimentResult, out: Path, baseline: ExperimentResult | None = None
) -> Path:
    """Figures and report.md in the run folder; returns the report's path."""
    out.mkdir(parents=True, exist_ok=True)
    cfg = result.config
    summary = summary_rows(result.agents)
    plot_learning_curves(result.agents, out / "learning_curves.png",
                         f"{cfg.name}: {cfg.agents} agents x {cfg.episodes} episodes")  # fmt: skip
    plot_execution_time(summary, out / "execution_time.png")

    ours = []
    for r in summary:
        paper = PAPER_TABLE.get((r["scenario"], r["condition"]))
        ours.append([
            r["scenario"], r["condition"].replace("_", " "),
            f"{paper[0]:.1f}" if paper else "–", f"{paper[1]:.1f}" if paper else "–",
            f"{r['mean_return']:.1f}", f"{r['std_return']:.1f}",
            f"[{r['ci95_low']:.1f}, {r['ci95_high']:.1f}]", f"{r['mean_received_return']:.1f}",
            f"{r['mean_steps']:.1f}", f"{100 * r['reached_rate']:.1f} %",
            f"{r['wall_seconds']:.3f}",
        ])  # fmt: skip
    claim_rows = [
        [text, {True: "holds", False: "does not hold", None: "n/a"}[ok], why]
        for text, ok, why in claims(summary)
    ]
    trainers = ", ".join(result.trainers) or "none (no advised condition)"
    warning = step_limit_warning(result.agents, cfg.max_steps, result.tables)
    sections = [
        f"# {cfg.name}: results",
        f"Backend **{cfg.backend}**, channel **{result.channel_name}**, seed {cfg.seed}; "
        f"{len(cfg.scenarios)} scenario(s) x {len(cfg.conditions)} condition(s) x {cfg.agents} "
        f"agents x {cfg.episodes} episodes, step limit {cfg.max_steps}. Trainer: "
        f"{cfg.trainer.source} (judge {cfg.trainer.judge}, availability "
        f"{cfg.trainer.availability}, accuracy {cfg.trainer.accuracy}); trainers for {trainers}. "
        f"Whole run: {result.wall_seconds:.2f} s"
        + (
            f", after {result.channel_seconds:.1f} s building the channel."
            if result.channel_seconds > 0.05
            else "."
        ),
        *([f"> **Warning:** {warning}"] if warning else []),
        "## Average reward: ours beside the paper's",
        "Mean and standard deviation over agents of each agent's mean episode return (as in the "
        "paper's Table); *received* is the return after reward shaping replaced rewards.",
        md_table(
            [
                "scenario",
                "condition",
                "paper mean",
                "paper std",
                "mean return",
                "std",
                "95 % CI",
                "received",
                "steps/episode",
                "reached",
                "wall s",
            ],
            ours,
        ),
        *readings_sections(statistics_by_cell(result.agents)),
        "## Learning curves (paper Fig. 5)",
        "![learning curves](learning_curves.png)",
        "## Execution time (paper Fig. 7)",
        "The paper reports hours of simulator time (autonomous 48.5 h open / 23.8 h pillars; "
        "policy + reward shaping 21.6 h / 13.1 h). Here the same comparison as wall time of the "
        "agents' training and as total agent steps, the machine-independent measure.",
        "![execution time](execution_time.png)",
        "## Which of the paper's claims hold here (point estimates, environment return)",
        md_table(["claim", "here", "evidence"], claim_rows)
        if claim_rows
        else "The paper's four conditions are not all in this run; no claim to check.",
        "Caveat: differences smaller than the 95 % intervals above are not evidence either way. "
        "The grid model is deterministic and much easier than a simulated quadrotor: every agent "
        "reaches the exit within a few hundred steps even in its first episode, so returns sit "
        "close to 1000 and the spread between conditions is small.",
        *(channel_sections(result, out, baseline) if cfg.channel.kind != "direct" else []),
    ]
    path = out / "report.md"
    path.write_text("\n\n".join(sections) + "\n")
    return path
