"""Are the claim verdicts stable? The same experiment under several root seeds, each claim
judged under every reading (`dronecoach.experiment.readings`), and the share of seeds for
which it holds."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from dronecoach.experiment.config import ExperimentConfig
from dronecoach.experiment.protocol import run_experiment
from dronecoach.experiment.readings import HOLDS, READINGS, statistics_by_cell, verdicts
from dronecoach.experiment.results import write_csv
from dronecoach.parallel.base import Executor

COLUMNS = ("seed", "reading", "claim", "scenario", "verdict", "holds", "margin", "low", "high")


def claims_across_seeds(
    config: ExperimentConfig, seeds: Sequence[int], executor: Executor | None = None
) -> list[dict]:
    """One row per seed x reading x claim x scenario."""
    rows = []
    for seed in seeds:
        result = run_experiment(config.model_copy(update={"seed": seed}), executor)
        for v in verdicts(statistics_by_cell(result.agents)):
            rows.append(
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
