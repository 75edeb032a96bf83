"""A study with people: several `dronecoach teach` sessions gathered into one report.

Each session folder holds session.json (its participant ID, scenario, backend, seed),
episodes.csv (one row per episode of the taught agent) and advice.jsonl (every piece of advice
and its fate). `gather` reads them; `write_study` writes
- participants.csv: one row per participant (and what the sessions took, `teach --advice`:
  sessions, episodes, mean return, steps, reached, advice by kind and by channel, voice
  advice accepted and rejected);
- study_episodes.csv: the tidy table, one row per participant x session x episode;
- learning_curves.png: every participant's curve beside the simulated conditions of the
  paper's protocol on the same scenario (grid, lossless channel);
- power.png / power.md: how many participants per condition each of the paper's claims would
  need, from the simulated effect sizes (`experiment.power` with participants in place of
  agents);
- study.md: all of the above in one report.
"""

from __future__ import annotations

import csv
import json
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from dronecoach.errors import UserError

ANONYMOUS = "(no ID)"
PARTICIPANT_COLUMNS = (
    "participant",
    "scenario",
    "advice_taken",
    "sessions",
    "episodes",
    "mean_return",
    "mean_received_return",
    "mean_steps",
    "reached_rate",
    "advice_action",
    "advice_evaluation",
    "advice_button",
    "advice_key",
    "advice_voice",
    "advice_api",
    "voice_accepted",
    "voice_rejected",
)
STUDY_EPISODE_COLUMNS = (  # study_episodes.csv: one row per participant episode
    "participant",
    "session",
    "scenario",
    "backend",
    "advice_taken",
    "episode",
    "return",
    "received_return",
    "steps",
    "collisions",
    "reached",
    "action_advice_delivered",
    "reward_advice_delivered",
)
POWER_PARTICIPANTS = (5, 10, 20, 40, 80)
POWER_SEEDS = tuple(range(5))


@dataclass
class Session:
    """One teach session as read back from its folder."""

    folder: Path
    participant: str
    scenario: str  # its label (a built-in name or a map file's stem)
    backend: str
    episodes: list[dict]
    advice: list[dict] = field(default_factory=list)
    source: str = ""  # the scenario as teach was given it (name or map path), to simulate
    advice_taken: str = "both"  # what the session took (teach --advice): both, actions, evaluations


def session_folders(paths: Sequence[Path]) -> list[Path]:
    """Session folders (with session.json) among `paths` and their direct sub-folders (a
    teach --out folder holds one per session); UserError naming a path that has none."""
    found: list[Path] = []
    for p in map(Path, paths):
        if not p.is_dir():
            raise UserError(f"{p}: not a folder; give teach session folders or their parent")
        if (p / "session.json").is_file():
            found.append(p)
            continue
        subs = sorted(q for q in p.iterdir() if (q / "session.json").is_file())
        if not subs:
            raise UserError(f"{p}: no teach session here (no session.json in it or below it)")
        found += subs
    return list(dict.fromkeys(f.resolve() for f in found))


def read_session(folder: Path) -> Session:
    """A session folder; UserError naming the file that is unreadable."""
    try:
        meta = json.loads((folder / "session.json").read_text("utf-8"))
    except (OSError, ValueError) as exc:
        raise UserError(f"{folder / 'session.json'}: cannot read it ({exc})") from None
    episodes: list[dict] = []
    path = folder / "episodes.csv"
    if path.exists():
        with path.open(newline="", encoding="utf-8") as f:
            episodes = list(csv.DictReader(f))
    advice = []
    log = folder / "advice.jsonl"
    if log.exists():
        for line in log.read_text("utf-8").splitlines():
            try:
                advice.append(json.loads(line))
            except ValueError:
                continue  # a line cut by a crash
    return Session(
        folder,
        meta.get("participant") or ANONYMOUS,
        str(meta.get("scenario_label") or meta.get("scenario") or "?"),
        str(meta.get("backend", "?")),
        episodes,
        advice,
        str(meta.get("scenario") or ""),
        str(meta.get("advice_taken", "both")),  # sessions before teach --advice took both
    )


def gather(paths: Sequence[Path]) -> list[Session]:
    """Every session under `paths`, in participant then folder order."""
    sessions = [read_session(f) for f in session_folders(paths)]
    return sorted(sessions, key=lambda s: (s.participant, s.folder.name))


def episode_table(sessions: Sequence[Session]) -> list[dict]:
    """The tidy table: one row per participant x session x episode."""
    rows = []
    for s in sessions:
        for i, e in enumerate(s.episodes):
            rows.append(
                {
                    "participant": s.participant,
                    "session": s.folder.name,
                    "scenario": s.scenario,
                    "backend": s.backend,
                    "advice_taken": s.advice_taken,
                    "episode": i,
                    "return": float(e["return"]),
                    "received_return": float(e["received_return"]),
                    "steps": int(e["steps"]),
                    "collisions": int(e.get("collisions", 0) or 0),
                    "reached": int(e.get("reached", 0) or 0),
                    "action_advice_delivered": int(e.get("action_advice_delivered", 0) or 0),
                    "reward_advice_delivered": int(e.get("reward_advice_delivered", 0) or 0),
                }
            )
    return rows


def participant_table(sessions: Sequence[Session]) -> list[dict]:
    """One row per participant, scenario and what the sessions took (a participant taught
    under two `teach --advice` settings is two rows): outcomes and the advice they gave."""
    groups: dict[tuple[str, str, str], list[Session]] = {}
    for s in sessions:
        groups.setdefault((s.participant, s.scenario, s.advice_taken), []).append(s)
    rows = []
    for (participant, scenario, taken), group in groups.items():
        eps = [e for s in group for e in s.episodes]
        advice = [a for s in group for a in s.advice]
        given = [a for a in advice if a.get("status") == "applied"]
        kinds = Counter(a.get("kind") for a in given)
        sources = Counter(a.get("source") for a in given)
        voice = [a for a in advice if a.get("source") == "voice"]

        def mean(key: str, rows=eps) -> float:
            return sum(float(e[key]) for e in rows) / len(rows) if rows else float("nan")

        rows.append(
            {
                "participant": participant,
                "scenario": scenario,
                "advice_taken": taken,
                "sessions": len(group),
                "episodes": len(eps),
                "mean_return": mean("return"),
                "mean_received_return": mean("received_return"),
                "mean_steps": mean("steps"),
                "reached_rate": mean("reached"),
                "advice_action": kinds.get("action", 0),
                "advice_evaluation": kinds.get("evaluation", 0),
                **{
                    f"advice_{src}": sources.get(src, 0)
                    for src in ("button", "key", "voice", "api")
                },
                "voice_accepted": sum(a.get("status") == "applied" for a in voice),
                "voice_rejected": sum(a.get("status") == "rejected" for a in voice),
            }
        )
    return rows


def _write_csv(path: Path, rows: list[dict], columns: Sequence[str]) -> None:
    from dronecoach.experiment.results import write_csv

    write_csv(path, rows, columns)


def participant_curves(sessions: Sequence[Session], scenario: str) -> dict[str, list[float]]:
    """Return per episode of each participant on `scenario`, one curve per participant and
    setting (as participants.csv's rows): "P01", or "P01 (actions)" for a one-kind session."""
    by: dict[str, list[float]] = {}
    for s in sessions:
        if s.scenario == scenario:
            name = s.participant
            if s.advice_taken != "both":
                name += f" ({s.advice_taken})"
            by.setdefault(name, []).extend(float(e["return"]) for e in s.episodes)
    return by


def plot_study_curves(sessions: Sequence[Session], baseline, out: Path, scenario: str) -> Path:
    """Each participant's return per episode over the simulated conditions' mean curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 4.2))
    if baseline is not None:
        curves: dict[str, list[list[float]]] = {}
        for a in baseline.agents:
            curves.setdefault(a.condition, []).append([e.env_return for e in a.episodes])
        for cond, rows in curves.items():
            x = np.asarray(rows)
            m, sd = x.mean(axis=0), x.std(axis=0)
            t = np.arange(len(m))
            ax.plot(t, m, lw=1.5, label=f"simulated: {cond.replace('_', ' ')}")
            ax.fill_between(t, m - sd, m + sd, alpha=0.12)
    for participant, returns in participant_curves(sessions, scenario).items():
        ax.plot(range(len(returns)), returns, "k--", marker="o", ms=3, lw=1, alpha=0.8)
        if returns:
            ax.annotate(participant, (len(returns) - 1, returns[-1]), fontsize=7)
    ax.plot([], [], "k--", marker="o", ms=3, lw=1, label="participants (one line each)")
    ax.set_xlabel("episode")
    ax.set_ylabel("return (environment)")
    ax.set_title(f"{scenario}: participants beside the simulated conditions")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def write_study(
    sessions: Sequence[Session],
    out: Path,
    simulate: bool = True,
    power_participants: Sequence[int] = POWER_PARTICIPANTS,
    power_seeds: Sequence[int] = POWER_SEEDS,
    executor=None,
) -> dict[str, Path]:
    """Every output of the study (see the module docstring) into `out`."""
    from dronecoach.experiment.power import plot_power, power_markdown, power_rows
    from dronecoach.reporting import md_table

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"participants": out / "participants.csv", "episodes": out / "study_episodes.csv"}
    people = participant_table(sessions)
    _write_csv(paths["participants"], people, PARTICIPANT_COLUMNS)
    _write_csv(paths["episodes"], episode_table(sessions), STUDY_EPISODE_COLUMNS)
    scenarios = list(dict.fromkeys(s.scenario for s in sessions))
    sections = [
        "# Study: taught sessions side by side",
        f"{len(sessions)} session(s) of {len({s.participant for s in sessions})} participant(s); "
        f"scenario(s) {', '.join(scenarios)}. `study_episodes.csv` is the tidy table (one row "
        "per participant x session x episode, for pandas or R); `participants.csv` the table "
        "below.",
        "## Participants",
        md_table(
            [
                "participant",
                "scenario",
                "sessions",
                "episodes",
                "mean return",
                "steps/episode",
                "reached",
                "actions",
                "evaluations",
                "button / key / voice / api",
                "voice accepted / rejected",
            ],
            [
                [
                    r["participant"],
                    r["scenario"],
                    r["sessions"],
                    r["episodes"],
                    f"{r['mean_return']:.1f}",
                    f"{r['mean_steps']:.1f}",
                    f"{100 * r['reached_rate']:.0f} %" if r["episodes"] else "–",
                    r["advice_action"],
                    r["advice_evaluation"],
                    f"{r['advice_button']} / {r['advice_key']} / {r['advice_voice']} / "
                    f"{r['advice_api']}",
                    f"{r['voice_accepted']} / {r['voice_rejected']}",
                ]
                for r in people
            ],
        ),
        "Advice counts are the advice that reached the agent (status applied), by kind and by "
        "channel; voice accepted / rejected counts every spoken command by its fate.",
    ]
    for scenario in scenarios:
        mine = [s for s in sessions if s.scenario == scenario]
        episodes = max(len(s.episodes) for s in mine)
        source = next((s.source for s in mine if s.source), scenario)
        simulated = simulate and episodes > 0
        baseline = None
        if simulated:
            from dronecoach.teach.report import simulated_baseline

            baseline = simulated_baseline(source, episodes=max(episodes, 2))
        fig = plot_study_curves(
            sessions, baseline, out / f"learning_curves_{scenario}.png", scenario
        )
        paths[f"curves_{scenario}"] = fig
        sections += [
            f"## Learning curves: {scenario}",
            "Each participant's return per episode (dashed) beside the mean curves of the "
            "paper's four conditions simulated on the same scenario (grid backend, lossless "
            "channel, 20 agents; band: one standard deviation)"
            + ("" if baseline is not None else "; no simulation was run")
            + ".",
            f"![learning curves]({fig.name})",
        ]
        if simulated:
            from dronecoach.experiment.config import load_config

            config = load_config("paper").model_copy(
                update={
                    "scenarios": [source],
                    "episodes": max(episodes, 2),
                    "name": f"{scenario} (simulated)",
                }
            )
            result = power_rows(config, power_participants, power_seeds, executor)
            figure = plot_power(result, out / f"power_{scenario}.png", unit="participants")
            paths[f"power_{scenario}"] = figure
            sections += [
                power_markdown(
                    result,
                    unit="participants",
                    extra="The effect sizes are the simulated agents': a person who advises "
                    "like the simulated trainer gives these odds; a real study's spread between "
                    "people is larger, so read them as a lower bound.",
                ).replace("# ", f"## Power: {scenario} — ", 1),
                f"![power]({figure.name})",
            ]
    report = out / "study.md"
    report.write_text("\n\n".join(sections) + "\n", encoding="utf-8")
    paths["report"] = report
    return paths
