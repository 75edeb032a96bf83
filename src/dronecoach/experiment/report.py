"""The run report: learning curves (the paper's Fig. 5), execution time (Fig. 7), our table
beside the paper's Table, and a check of which of the paper's claims hold here."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dronecoach.experiment.advice_effect import advice_effect_section
from dronecoach.experiment.config import WorldConfig
from dronecoach.experiment.readings import (
    PAPER_CLAIMS,
    READINGS,
    CellStatistics,
    reading_fits,
    verdicts,
)
from dronecoach.experiment.results import ExperimentResult
from dronecoach.experiment.step_limit import step_limit_warning
from dronecoach.learning.qlearning import EpisodeStats
from dronecoach.reporting import Painter, md_table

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


def channel_sections(
    result: ExperimentResult, out: Path, painter: Painter, baseline: ExperimentResult | None = None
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
    rows, drawn = [], []
    for kind, m, labels, exp in (
        ("action advice", act, ACTION_NAMES, None if expected is None else expected[0]),
        ("evaluations", ev, EVALUATION_NAMES, None if expected is None else expected[1]),
    ):
        n = int(m.sum())
        right = int(np.trace(m[:, : len(labels)]))
        rejected = int(m[:, -1].sum())
        exp_right = "–" if exp is None else f"{100 * np.mean(np.diag(exp[:, : len(labels)])):.1f} %"
        rows.append(
            [
                kind,
                n,
                f"{100 * right / max(n, 1):.1f} %",
                f"{100 * (n - right - rejected) / max(n, 1):.1f} %",
                f"{100 * rejected / max(n, 1):.1f} %",
                exp_right,
            ]
        )
        if n:
            drawn.append(kind.split()[0])
            painter.draw(
                "dronecoach.reporting:plot_confusion",
                m,
                labels,
                [*labels, "nothing"],
                out / f"channel_{drawn[-1]}.png",
                f"{name}: {kind} (counts over the run)",
            )
    sections = [
        f"## The advice channel: {name}",
        "What the agents received against what the trainer meant, counted over every piece of "
        "advice in this run; *expected* is the channel's own rate of delivering the intended "
        "command, averaged over commands (each recording equally likely).",
        md_table(["advice", "given", "as intended", "misheard", "rejected", "expected"], rows),
    ]
    sections += [f"![{k}](channel_{k}.png)" for k in drawn]
    if baseline is not None:
        advised = {
            (a.scenario, a.condition)
            for a in result.agents
            if any(e.action_advice_intended + e.reward_advice_intended for e in a.episodes)
        }
        painter.draw(
            "dronecoach.experiment.figures:channel_comparison",
            result.curves,
            baseline.curves,
            advised,
            out / "channel_vs_direct.png",
            name,
        )
        ours = {(r["scenario"], r["condition"]): r for r in result.summary}
        base = {(r["scenario"], r["condition"]): r for r in baseline.summary}
        cmp_rows = [
            [
                s,
                c.replace("_", " "),
                f"{base[(s, c)]['mean_return']:.1f}",
                f"{ours[(s, c)]['mean_return']:.1f}",
                f"{ours[(s, c)]['mean_return'] - base[(s, c)]['mean_return']:+.1f}",
                f"[{ours[(s, c)]['ci95_low']:.1f}, {ours[(s, c)]['ci95_high']:.1f}]",
            ]
            for (s, c) in ours
            if (s, c) in base
        ]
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
        [
            s,
            c.replace("_", " "),
            f"{PAPER_TABLE[(s, c)][0]:.1f}" if (s, c) in PAPER_TABLE else "–",
            _ci(cells[(s, c)], "mean_return"),
            _ci(cells[(s, c)], "mean_received"),
        ]
        for s, c in keys
    ]
    spread_rows = [
        [
            s,
            c.replace("_", " "),
            f"{PAPER_TABLE[(s, c)][1]:.1f}" if (s, c) in PAPER_TABLE else "–",
            *(_ci(cells[(s, c)], r.std_column) for r in READINGS),
        ]
        for s, c in keys
    ]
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
        [
            f.reading.short,
            f.reading.label,
            f"{f.claims_held} / {f.claims_tested}",
            f"{f.rank_mean:+.2f}",
            f"{f.rank_spread:+.2f}",
            f"{f.spread_ratio:.2f}",
        ]
        for f in fits
    ]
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
                v = next(
                    x
                    for x in all_v
                    if x.claim == claim and x.scenario == scenario and x.reading == r
                )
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
        out.append(
            (
                "Policy shaping gives the highest average reward in both scenarios.",
                all(b == "policy_shaping" for b in best.values()),
                "highest here: " + ", ".join(f"{s}: {b}" for s, b in best.items()),
            )
        )
        low = {s: min(paper4, key=lambda c: by[(s, c)]["std_return"]) for s in scenarios}
        out.append(
            (
                "Policy and reward shaping together give the lowest standard deviation.",
                all(b == "policy_and_reward_shaping" for b in low.values()),
                "lowest here: " + ", ".join(f"{s}: {b}" for s, b in low.items()),
            )
        )
    if have("autonomous", "reward_shaping"):
        diffs = {
            s: by[(s, "reward_shaping")]["mean_received_return"]
            - by[(s, "autonomous")]["mean_return"]
            for s in scenarios
        }
        out.append(
            (
                "Reward-shaping agents collect less reward than autonomous ones (perfect = 800 < 1000).",
                all(d < 0 for d in diffs.values()),
                "received (reward shaping) minus autonomous: "
                + ", ".join(f"{s}: {d:+.1f}" for s, d in diffs.items()),
            )
        )
    if have("autonomous", "policy_and_reward_shaping"):
        ratio = {
            s: by[(s, "policy_and_reward_shaping")]["total_steps"]
            / by[(s, "autonomous")]["total_steps"]
            for s in scenarios
        }
        out.append(
            (
                "Policy plus reward shaping trains faster than autonomous (paper: 55.5 % and 45.0 % "
                "shorter).",
                all(r < 1 for r in ratio.values()),
                "total steps vs autonomous: "
                + ", ".join(f"{s}: {100 * (1 - r):.1f} % shorter" for s, r in ratio.items()),
            )
        )
    if have("autonomous") and len(scenarios) == 2:
        o, p = (
            by[("open", "autonomous")]["total_steps"],
            by[("pillars", "autonomous")]["total_steps"],
        )
        out.append(
            (
                "Agents need less time in the scenario with obstacles (smaller state space).",
                p < o,
                f"autonomous total steps: open {o}, pillars {p}",
            )
        )
    return out


def write_report(
    result: ExperimentResult,
    out: Path,
    baseline: ExperimentResult | None = None,
    painter: Painter | None = None,
) -> Path:
    """report.md in the run folder, its figures through `painter` (default: drawn here, now;
    the caller closes a painter it passes); returns the report's path."""
    out.mkdir(parents=True, exist_ok=True)
    own = painter is None
    painter = painter or Painter()
    cfg = result.config
    painter.draw(  # first: it needs no statistics, so it is drawn while they are computed
        "dronecoach.experiment.figures:learning_curves",
        result.curves,
        out / "learning_curves.png",
        f"{cfg.name}: {cfg.agents} agents x {cfg.episodes} episodes",
    )
    summary = result.summary
    painter.draw(
        "dronecoach.experiment.figures:execution_time", summary, out / "execution_time.png"
    )

    ours = []
    for r in summary:
        paper = PAPER_TABLE.get((r["scenario"], r["condition"]))
        ours.append(
            [
                r["scenario"],
                r["condition"].replace("_", " "),
                f"{paper[0]:.1f}" if paper else "–",
                f"{paper[1]:.1f}" if paper else "–",
                f"{r['mean_return']:.1f}",
                f"{r['std_return']:.1f}",
                f"[{r['ci95_low']:.1f}, {r['ci95_high']:.1f}]",
                f"{r['mean_received_return']:.1f}",
                f"{r['mean_steps']:.1f}",
                f"{100 * r['reached_rate']:.1f} %",
                f"{r['wall_seconds']:.3f}",
            ]
        )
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
        "paper's Table), with its Student-t 95 % interval (the readings below use bootstrap "
        "intervals); *received* is the return after reward shaping replaced rewards.",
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
        *readings_sections(result.cells),
        *advice_effect_section(result.cells),
        "## Learning curves (paper Fig. 5)",
        "Mean return over the agents per episode; the band is one standard deviation over the "
        "agents. Top: the environment's return; bottom: the return the agents received (the "
        "trainer's evaluations in place of rewards).",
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
        "Caveat: differences smaller than the 95 % intervals above are not evidence either way."
        + (
            " The exact grid world is much easier than a simulated quadrotor: every agent "
            "reaches the exit within a few hundred steps even in its first episode, so returns "
            "sit close to 1000 and the spread between conditions is small ([world] adds "
            "actuation noise)."
            if cfg.backend == "grid" and cfg.world == WorldConfig()
            else ""
        ),
        *(channel_sections(result, out, painter, baseline) if cfg.channel.kind != "direct" else []),
    ]
    path = out / "report.md"
    path.write_text("\n\n".join(sections) + "\n")
    if own:
        painter.close()
    return path
