"""The run report: learning curves (the paper's Fig. 5), execution time (Fig. 7), our table
beside the paper's Table, and a check of which of the paper's claims hold here."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dronecoach.experiment.advice_effect import advice_effect_section
from dronecoach.experiment.config import WorldConfig, schedule_peak
from dronecoach.experiment.readings import (
    PAPER_CLAIMS,
    PAPER_CONDITIONS,
    READINGS,
    CellStatistics,
    reading_fits,
    verdicts,
)
from dronecoach.experiment.results import ExperimentResult, step_totals, wall_sums
from dronecoach.experiment.tasks import scenario_label
from dronecoach.learning.qlearning import EpisodeStats, EpisodeTable
from dronecoach.reporting import REJECTED, Painter, md_table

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
    empty = EpisodeStats()
    act, ev = empty.action_confusion, empty.evaluation_confusion
    for a in result.agents:  # summed agent by agent from the tables (no object per episode)
        a_act, a_ev = EpisodeTable.of(a.episodes).confusion_totals()
        act, ev = act + a_act, ev + a_ev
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
                [*labels, REJECTED],
                out / f"channel_{drawn[-1]}.png",
                f"{name}: {kind} (counts over the run; colour: share of the row)",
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
            if (a.column("action_advice_intended") + a.column("reward_advice_intended")).any()
        }
        painter.draw(
            "dronecoach.experiment.figures:channel_comparison",
            result.curves,
            baseline.curves,
            advised,
            out / "channel_vs_direct.png",
            name,
        )
        from dronecoach.experiment.reliability import difference

        ours, base = agent_scores(result), agent_scores(baseline)
        cmp_rows = []
        for s, c in ours:
            if (s, c) not in base or (s, c) not in advised:
                continue
            paired = len(ours[(s, c)]) == len(base[(s, c)])
            d = difference(base[(s, c)], ours[(s, c)], paired, (s, c, "channel"))
            cmp_rows.append(
                [
                    s,
                    c.replace("_", " "),
                    f"{base[(s, c)].mean():.1f}",
                    f"{ours[(s, c)].mean():.1f}",
                    d.mean.show(),
                    d.improvement.show(2),
                    d.verdict,
                ]
            )
        sections += [
            "### Learning through this channel against the direct channel",
            "The same config and seeds with the lossless direct channel (the autonomous "
            "condition is identical by construction). *difference*: this channel minus direct, "
            "the mean of the agents' paired differences (same seeds) with its bootstrap 95 % "
            "interval; *P(better)*: probability that an agent through this channel beats one "
            "through the direct channel.",
            md_table(
                [
                    "scenario",
                    "condition",
                    "direct",
                    name,
                    "difference [95 % CI]",
                    "P(better)",
                    "verdict",
                ],
                cmp_rows,
            ),
            "![channel vs direct](channel_vs_direct.png)",
        ]
    return sections


def _ci(cell: CellStatistics, col: str) -> str:
    """A statistic with its bootstrap interval; n/a where one agent cannot give it."""
    lo, hi = cell.interval(col)
    if cell.returns["env"].shape[0] < 2:  # one agent: no resampling over agents
        agents_spread = col in ("std_return", "std_received")
        return "n/a" if agents_spread else f"{cell.point[col]:.1f} [n/a]"
    return f"{cell.point[col]:.1f} [{lo:.1f}, {hi:.1f}]"


def chosen_reading(cells: dict[tuple[str, str], CellStatistics]):
    """The reading that fits the paper's pattern best here (None where no claim is testable)."""
    fits = reading_fits(cells, PAPER_TABLE)
    return fits[0].reading if fits and fits[0].claims_tested else None


def paper_protocol(config) -> bool:
    """Is this experiment the paper's protocol (its four conditions, by name and by which
    advice each gives, in its scenarios), or does it name `compare_to = "paper"`? Only then
    does the report set its numbers beside the paper's Table and claims."""
    if getattr(config, "compare_to", None) == "paper":
        return True
    pattern = {
        c.name: (schedule_peak(c.policy_shaping) > 0, schedule_peak(c.reward_shaping) > 0)
        for c in config.conditions
    }
    paper = dict(zip(PAPER_CONDITIONS, ((0, 0), (1, 0), (0, 1), (1, 1)), strict=True))
    scenarios = {scenario_label(s) for s in config.scenarios}
    return pattern == {k: (bool(a), bool(b)) for k, (a, b) in paper.items()} and scenarios <= {
        "open",
        "pillars",
    }


def readings_sections(
    cells: dict[tuple[str, str], CellStatistics], paper: bool = True
) -> list[str]:
    """The paper's Table under every reading, which reading fits its pattern (bootstrap 95 %
    intervals over agents); with `paper` False, every cell's readings without the paper's."""
    if not paper:
        return [
            "## Spread under each reading",
            "The spread over *agents* (each agent's mean return), over the episodes of the "
            "mean learning *curve*, or over all *episodes*, of the environment's return (*env*) "
            "and of the return received after reward shaping. Brackets: bootstrap 95 % "
            "interval over agents; n/a where a spread needs more agents.",
            md_table(
                ["scenario", "condition", *(r.short for r in READINGS)],
                [
                    [s, c, *(_ci(cell, r.std_column) for r in READINGS)]
                    for (s, c), cell in cells.items()
                ],
            ),
        ]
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
    return sections


def claim_sections(cells: dict[tuple[str, str], CellStatistics], summary: list[dict]) -> list[str]:
    """One table of the paper's claims: those about means and spreads under the reading that
    fits best (with every reading's verdict beside it), then those about time."""
    reading = chosen_reading(cells)
    rows = []
    all_v = verdicts(cells) if reading is not None else []
    for claim in PAPER_CLAIMS:
        for scenario in dict.fromkeys(v.scenario for v in all_v):
            by = {v.reading: v for v in all_v if v.claim == claim and v.scenario == scenario}
            v = by[reading]
            extra = "" if v.holds else f"; {v.extreme.replace('_', ' ')} is"
            others = ", ".join(
                f"{r.short}: {by[r].verdict}" for r in READINGS if r != reading and r in by
            )
            rows.append([claim.text, scenario, f"{v.verdict} ({v.margin:+.1f}{extra})", others])
    for text, ok, why in claims(summary, reading_claims=False):
        rows.append([text, "both", {True: "holds", False: "does not hold", None: "n/a"}[ok], why])
    if not rows:
        return [
            "## Which of the paper's claims hold here",
            "The paper's four conditions are not all in this run; no claim to check.",
        ]
    shown = f"{reading.label} ({reading.short})" if reading is not None else "–"
    return [
        f"## Which of the paper's claims hold here (reading: {shown})",
        "Claims about means and spreads are judged under the reading that fits the paper's "
        "pattern best (above); the other readings' verdicts stand beside. *holds*: the claimed "
        "condition is extreme and the bootstrap 95 % interval of its difference to every other "
        "condition excludes 0; *within noise*: the point estimates agree (or disagree) but an "
        "interval crosses 0; in brackets the margin to the runner-up (positive: in the "
        "claim's favour). Claims about time use the total agent steps.",
        md_table(["claim", "scenario", "here", "other readings"], rows),
    ]


def claims(summary: list[dict], reading_claims: bool = True) -> list[tuple[str, bool | None, str]]:
    """The paper's main claims on point estimates (environment return, std over agents), each
    with whether our numbers agree and the evidence; `reading_claims` False leaves out those
    about means and spreads (the report judges them under a reading, `claim_sections`)."""
    by = {(r["scenario"], r["condition"]): r for r in summary}
    scenarios = [s for s in ("open", "pillars") if any(k[0] == s for k in by)]
    out = []

    def have(*conds: str) -> bool:
        return all((s, c) in by for s in scenarios for c in conds) and bool(scenarios)

    paper4 = ("autonomous", "policy_shaping", "reward_shaping", "policy_and_reward_shaping")
    if have(*paper4) and reading_claims:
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


def _num(x: float, digits: int = 1) -> str:
    return f"{x:.{digits}f}" if np.isfinite(x) else "n/a"


def _interval(lo: float, hi: float) -> str:
    return f"[{lo:.1f}, {hi:.1f}]" if np.isfinite(lo) and np.isfinite(hi) else "n/a"


def per_agent_cost(result: ExperimentResult) -> dict[tuple[str, str], tuple[list, list]]:
    """(scenario, condition) -> (wall seconds per agent, total steps per agent)."""
    groups: dict[tuple[str, str], list] = {}
    for a in result.agents:
        groups.setdefault((a.scenario, a.condition), []).append(a)
    out: dict[tuple[str, str], tuple[list, list]] = {}
    for key, group in groups.items():
        out[key] = (wall_sums(group), step_totals(group))
    return out


def agent_scores(result: ExperimentResult) -> dict[tuple[str, str], np.ndarray]:
    """Each agent's mean environment return per scenario x condition (rliable's run score)."""
    from dronecoach.experiment.tasks import return_moments

    groups: dict[tuple[str, str], list] = {}
    for a in result.agents:
        groups.setdefault((a.scenario, a.condition), []).append(a)
    return {k: np.array(return_moments(group)[0]) for k, group in groups.items()}


def trainer_curves(result: ExperimentResult) -> dict[str, np.ndarray]:
    """Per scenario, the environment-return learning curve of the autonomous agent chosen as
    trainer (the paper's Fig. 5 draws it beside the conditions); empty for trainer files."""
    from dronecoach.experiment.protocol import pick_trainer

    cfg = result.config
    plain = [c.name for c in cfg.conditions if not c.advised]
    if cfg.trainer.source != "best_autonomous" or not result.trainers or not plain:
        return {}
    out = {}
    for scenario in dict.fromkeys(a.scenario for a in result.agents):
        pool = [a for a in result.agents if a.scenario == scenario and a.condition == plain[0]]
        if pool:
            out[scenario] = pick_trainer(pool).column("env_return")
    return out


def comparison_sections(result: ExperimentResult) -> list[str]:
    """The user's conditions against the first one without advice (or the first one): per
    scenario the difference of the mean return, its bootstrap interval, the IQM difference
    and the probability of improvement; agents of different conditions have different seeds,
    so the intervals are unpaired."""
    from dronecoach.experiment.reliability import difference

    cfg = result.config
    scores = agent_scores(result)
    names = [c.name for c in cfg.conditions]
    if len(names) < 2:
        return []
    ref = next((c.name for c in cfg.conditions if not c.advised), names[0])
    rows, lines = [], []
    for scenario in dict.fromkeys(s for s, _ in scores):
        for cond in names:
            if cond == ref or (scenario, cond) not in scores or (scenario, ref) not in scores:
                continue
            d = difference(
                scores[(scenario, ref)], scores[(scenario, cond)], False, (scenario, ref, cond)
            )
            rows.append(
                [scenario, cond, ref, d.mean.show(), d.iqm.show(), d.improvement.show(2), d.verdict]
            )
            phrase = {
                "higher": "higher than",
                "lower": "lower than",
                "no clear difference": "not clearly different from",
            }.get(d.verdict)
            lines.append(
                f"- {scenario}: **{cond}** is {phrase} {ref} ({d.mean.show()})."
                if phrase
                else f"- {scenario}: **{cond}** minus {ref}: {d.mean.show()} (one agent per "
                "condition: no interval, no verdict)."
            )
    return [
        f"## Conditions against {ref}",
        "Difference in mean environment return (the task's measure) of each condition minus "
        f"{ref}, per scenario: the difference of means and of interquartile means (IQM) with "
        "bootstrap 95 % intervals over agents (unpaired: each condition's agents have their "
        "own seeds), and the probability that an agent of the condition beats one of "
        f"{ref} (Agarwal et al. 2021). *higher*/*lower*: the interval excludes 0.",
        md_table(
            ["scenario", "condition", "against", "mean diff", "IQM diff", "P(better)", "verdict"],
            rows,
        ),
        "Verdicts (mean environment return, difference [95 % CI]):\n" + "\n".join(lines),
    ]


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
    paper = paper_protocol(cfg)
    painter.draw(  # first: it needs no statistics, so it is drawn while they are computed
        "dronecoach.experiment.figures:learning_curves",
        result.curves,
        out / "learning_curves.png",
        f"{cfg.name}: mean over {cfg.agents} agents x {cfg.episodes} episodes",
        trainer_curves(result),
    )
    painter.draw(
        "dronecoach.experiment.figures:execution_time",
        per_agent_cost(result),
        out / "execution_time.png",
    )
    warning = result.step_limit_warning
    summary = result.summary  # waits for the cells where they are computed elsewhere
    aggregates = result.aggregates
    rows = []
    for r in summary:
        key = (r["scenario"], r["condition"])
        agg = aggregates[key]
        row = [r["scenario"], r["condition"].replace("_", " ") if paper else r["condition"]]
        if paper:
            ref = PAPER_TABLE.get(key)
            row += [f"{ref[0]:.1f}" if ref else "–", f"{ref[1]:.1f}" if ref else "–"]
        row += [
            f"{r['mean_return']:.1f}",
            _num(r["std_return"]),
            _interval(r["ci95_low"], r["ci95_high"]),
            f"{agg['iqm']:.1f} " + (_interval(*agg["iqm_ci"]) if agg["runs"] > 1 else "[n/a]"),
            f"{r['mean_received_return']:.1f}",
            f"{r['mean_steps']:.1f}",
            f"{100 * r['reached_rate']:.1f} %",
            f"{r['wall_seconds']:.3f}",
        ]
        rows.append(row)
    header = ["scenario", "condition"] + (["paper mean", "paper std"] if paper else [])
    header += [
        "mean return",
        "std",
        "95 % CI",
        "IQM [95 % CI]",
        "received",
        "steps/episode",
        "reached",
        "wall s",
    ]
    trainers = ", ".join(result.trainers) or "none (no advised condition)"
    few = cfg.agents < 2
    table_text = (
        "Mean and standard deviation over agents of each agent's mean episode return"
        + (" (as in the paper's Table)" if paper else "")
        + ", with its Student-t 95 % interval, and the interquartile mean (IQM, the mean of "
        "the middle half of the agents) with its bootstrap 95 % interval over agents; "
        "*received* is the return after reward shaping replaced rewards."
        + (" With one agent per condition there is no spread or interval (n/a)." if few else "")
    )
    curve_title = "## Learning curves (paper Fig. 5)" if paper else "## Learning curves"
    time_title = "## Execution time (paper Fig. 7)" if paper else "## Execution time"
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
        *(
            [
                f"> **Note:** trainer accuracy {cfg.trainer.accuracy} < 1: a wrong evaluation "
                "is drawn uniformly among the other evaluations, so a step may be judged "
                f"*perfect* (+{cfg.shaping.perfect:g}) anywhere; received returns can then "
                'exceed environment returns ([trainer] wrong_evaluation = "adjacent" keeps '
                "errors one grade off)."
            ]
            if cfg.trainer.accuracy < 1
            and cfg.trainer.wrong_evaluation == "uniform"
            and any(schedule_peak(c.reward_shaping) > 0 for c in cfg.conditions)
            else []
        ),
        "## Average reward: ours beside the paper's"
        if paper
        else "## Average reward per condition",
        table_text,
        md_table(header, rows),
        *readings_sections(result.cells, paper),
        *advice_effect_section(result.cells),
        *([] if paper else comparison_sections(result)),
        curve_title,
        "Mean return over the agents per episode; the band is the 95 % interval of that mean "
        "(Student-t over agents); the black line is the autonomous agent chosen as trainer. "
        "Top: the environment's return; bottom: the return the agents received (the "
        "trainer's evaluations in place of rewards). Panels share their y-axis.",
        "![learning curves](learning_curves.png)",
        time_title,
        (
            "The paper reports hours of simulator time (autonomous 48.5 h open / 23.8 h pillars; "
            "policy + reward shaping 21.6 h / 13.1 h). Here the same comparison as wall time "
            "of the agents' training and as total agent steps, the machine-independent measure."
            if paper
            else "Wall time of the agents' training and total agent steps (the "
            "machine-independent measure) per scenario and condition."
        ),
        "![execution time](execution_time.png)",
        *(claim_sections(result.cells, summary) if paper else []),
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
