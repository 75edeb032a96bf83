"""Are the claim verdicts stable? The same experiment under several root seeds, each claim
judged under every reading (`dronecoach.experiment.readings`), and the share of seeds for
which it holds."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from dronecoach.experiment.config import ExperimentConfig
from dronecoach.experiment.protocol import run_experiment
from dronecoach.experiment.readings import HOLDS, READINGS, statistics_by_cell, verdicts
from dronecoach.experiment.results import write_csv
from dronecoach.parallel.base import Executor

COLUMNS = ("seed", "reading", "claim", "scenario", "verdict", "holds", "margin", "low", "high")
SPEC = "claims.toml"  # the experiment a claims folder was made from (output_folder.FOLDER_KINDS)
JOURNAL = "claims_seeds.jsonl"  # one line per finished seed: what --resume keeps
OUTPUTS = (JOURNAL, "claims_by_seed.csv", "claims_share.md")


def claims_spec(config: ExperimentConfig) -> str:
    """What a claims folder is made from: the resolved experiment, its root seed left out
    (each seed replaces it). A folder made from another experiment is refused."""
    return config.model_copy(update={"seed": 0}).to_toml()


def read_journal(path: Path) -> dict[int, list[dict]]:
    """The rows of every finished seed in a claims journal; a line cut by an interruption is
    skipped (its seed runs again)."""
    done: dict[int, list[dict]] = {}
    if not path.exists():
        return done
    for line in path.read_text("utf-8").splitlines():
        try:
            entry = json.loads(line)
            done[int(entry["seed"])] = list(entry["rows"])
        except (ValueError, KeyError, TypeError):
            continue
    return done


def append_journal(path: Path, seed: int, rows: Sequence[dict]) -> None:
    import os

    with path.open("a", encoding="utf-8") as f:
        f.write(json.dumps({"seed": seed, "rows": list(rows)}) + "\n")
        f.flush()
        os.fsync(f.fileno())


def claims_across_seeds(
    config: ExperimentConfig,
    seeds: Sequence[int],
    executor: Executor | None = None,
    done: Mapping[int, list[dict]] | None = None,
    on_seed: Callable[[int, list[dict]], None] | None = None,
    on_agent: Callable[[object], None] | None = None,
    base_dir: Path | None = None,
) -> list[dict]:
    """One row per seed x reading x claim x scenario. Seeds in `done` are taken from it, not
    run; `on_seed(seed, rows)` is called as each seed finishes, `on_agent` as each agent."""
    rows = []
    for seed in seeds:
        if done and seed in done:
            rows += done[seed]
            continue
        result = run_experiment(
            config.model_copy(update={"seed": seed}), executor, on_agent, base_dir
        )
        seed_rows = []
        for v in verdicts(statistics_by_cell(result.agents)):
            seed_rows.append(
                {
                    "seed": seed,
                    "reading": v.reading.short,
                    "claim": v.claim.text,
                    "scenario": v.scenario,
                    "verdict": v.verdict,
                    "holds": int(v.holds),
                    "margin": v.margin,
                    "low": v.margin_low,
                    "high": v.margin_high,
                }
            )
        if on_seed is not None:
            on_seed(seed, seed_rows)
        rows += seed_rows
    return rows


def shares(rows: Sequence[dict]) -> list[dict]:
    """Per reading x claim x scenario: share of seeds it holds, and holds clearly."""
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["reading"], r["claim"], r["scenario"]), []).append(r)
    return [
        {
            "reading": k[0],
            "claim": k[1],
            "scenario": k[2],
            "seeds": len(g),
            "holds": sum(r["holds"] for r in g) / len(g),
            "clearly": sum(r["verdict"] == HOLDS for r in g) / len(g),
        }
        for k, g in groups.items()
    ]


def write_claim_shares(rows: Sequence[dict], out: Path, name: str, seeds: Sequence[int]) -> Path:
    """claims_by_seed.csv and claims_share.md (claims x readings: held share, clear share)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "claims_by_seed.csv", list(rows), COLUMNS)
    table = {(s["reading"], s["claim"], s["scenario"]): s for s in shares(rows)}
    keys = list(dict.fromkeys((s["claim"], s["scenario"]) for s in table.values()))
    readings = [r.short for r in READINGS]
    lines = [
        f"# `{name}`: the paper's claims across root seeds {seeds[0]}..{seeds[-1]}"
        if list(seeds) == list(range(seeds[0], seeds[-1] + 1))
        else f"# `{name}`: the paper's claims across seeds {', '.join(map(str, seeds))}",
        "",
        f"Share of {len(seeds)} seeds for which each claim holds under each reading; in "
        "brackets the share for which it holds clearly (the bootstrap 95 % interval of the "
        "difference to every other condition excludes 0).",
        "",
        "| claim | scenario | " + " | ".join(readings) + " |",
        "|" + "---|" * (2 + len(readings)),
    ]
    for claim, scenario in keys:
        cells = []
        for r in readings:
            s = table.get((r, claim, scenario))
            cells.append(
                "–" if s is None else f"{100 * s['holds']:.0f} % ({100 * s['clearly']:.0f} %)"
            )
        lines.append(f"| {claim} | {scenario} | " + " | ".join(cells) + " |")
    path = out / "claims_share.md"
    path.write_text("\n".join(lines) + "\n")
    return path
