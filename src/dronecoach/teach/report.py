"""A taught session's report.md: its learning curve beside simulated-trainer agents of the same
scenario (the paper's four conditions, run by `dronecoach.experiment` with its own seed)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from dronecoach.experiment.results import ExperimentResult
from dronecoach.teach.session import ADVICE_TAKEN_AS, ERROR_FILE, TeachSession, atomic_write

BASELINE_AGENTS = 20


def simulated_baseline(
    scenario: str, agents: int = BASELINE_AGENTS, episodes: int = 20, seed: int | None = None
) -> ExperimentResult:
    """The paper's protocol on one scenario (grid backend, direct channel): the comparison."""
    from dronecoach.experiment.config import load_config
    from dronecoach.experiment.protocol import run_experiment

    config = load_config("paper")
    update = {"scenarios": [str(scenario)], "agents": agents, "episodes": episodes}
    if seed is not None:
        update["seed"] = seed
    return run_experiment(config.model_copy(update=update))


def baseline_curves(result: ExperimentResult) -> dict[str, list[float]]:
    """Mean environment return per episode, per condition (what the page draws)."""
    import numpy as np

    out: dict[str, list[list[float]]] = {}
    for a in result.agents:
        out.setdefault(a.condition, []).append([e.env_return for e in a.episodes])
    return {c: [round(float(v), 2) for v in np.mean(rows, axis=0)] for c, rows in out.items()}


def write_report(session: TeachSession, baseline: ExperimentResult | None = None) -> Path:
    """report.md (and learning_curve.png when there is anything to draw) in the session folder;
    one writer at a time per session (the figure and the report are not shared files)."""
    with session.report_lock:
        return _write_report(session, baseline)


def _write_report(session: TeachSession, baseline: ExperimentResult | None) -> Path:
    from dronecoach.experiment.figures import learning_curves
    from dronecoach.experiment.results import curves_of, summary_rows
    from dronecoach.reporting import md_table

    baseline = baseline if baseline is not None else session.baseline_result
    folder, meta = session.folder, session.meta
    taught = session.agent("taught by a person")
    agents = [*(baseline.agents if baseline else []), *([taught] if taught.episodes else [])]
    sections = [
        f"# Taught session {folder.name}",
        f"Scenario **{meta.get('scenario_label')}**, backend **{meta.get('backend')}**, "
        f"language {meta.get('lang')}, seed {meta.get('seed')}, started {meta.get('started')}. "
        f"{len(taught.episodes)} complete episode(s), "
        f"{sum(e.steps for e in taught.episodes)} steps. "
        f"Advice taken: {ADVICE_TAKEN_AS[session.advice_taken]}.",
    ]
    if session.error is not None:
        sections.append(
            f"**The learner stopped with an error** ({session.error}; traceback in "
            f"`{ERROR_FILE}`): this report holds the episodes completed before it."
        )
    if agents:
        learning_curves(
            curves_of(agents), folder / "learning_curve.png", "taught vs. simulated trainer"
        )
        rows = [
            [
                r["condition"].replace("_", " "),
                r["agents"],
                r["episodes"],
                f"{r['mean_return']:.1f}",
                f"{r['std_return']:.1f}",
                f"{r['mean_received_return']:.1f}",
                f"{r['mean_steps']:.1f}",
                f"{100 * r['reached_rate']:.0f} %",
            ]
            for r in summary_rows(agents)
        ]
        sections += [
            "## Mean return: the taught agent beside the paper's conditions",
            "Simulated conditions: the paper's protocol (`dronecoach run paper`) on this scenario "
            f"with the grid backend and a lossless channel, "
            f"{len(baseline.agents) // max(1, len(baseline.config.conditions)) if baseline else 0}"
            " agents each; the trainer is the best autonomous agent. A single taught agent has "
            "no spread; compare its curve with the bands.",
            md_table(
                [
                    "condition",
                    "agents",
                    "episodes",
                    "mean return",
                    "std",
                    "received",
                    "steps/episode",
                    "reached",
                ],
                rows,
            ),
            "![learning curve](learning_curve.png)",
        ]
    if baseline is None:
        sections.append("No simulated baseline was run for this session (`--no-baseline`).")
    if taught.episodes:
        sections += [
            "## Episodes of the taught agent",
            md_table(
                [
                    "episode",
                    "return",
                    "received",
                    "steps",
                    "reached",
                    "actions advised",
                    "evaluations given",
                ],
                [
                    [
                        i,
                        f"{e.env_return:.1f}",
                        f"{e.received_return:.1f}",
                        e.steps,
                        "yes" if e.reached else "no",
                        e.action_advice_delivered,
                        e.reward_advice_delivered,
                    ]
                    for i, e in enumerate(taught.episodes)
                ],
            ),
        ]
    counts = advice_counts(folder / "advice.jsonl")
    if counts:
        sections += [
            "## Advice given",
            md_table(
                ["source", "status", "count"],
                [[src, status, n] for (src, status), n in sorted(counts.items())],
            ),
        ]
    path = folder / "report.md"
    text = "\n\n".join(sections) + "\n"
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return path


def advice_counts(log: Path) -> Counter:
    """(source, status) -> count over an advice log; unreadable lines are skipped."""
    counts: Counter = Counter()
    if not log.exists():
        return counts
    for line in log.read_text("utf-8").splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue  # a line cut by a crash
        counts[(row.get("source"), row.get("status"))] += 1
    return counts
