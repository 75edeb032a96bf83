"""How many agents a claim needs: the share of root seeds for which each of the paper's claims
holds clearly, against the number of agents per condition.

For each number of agents N and root seed, the experiment is the one `dronecoach run` gives
with `agents = N` and that seed: the trainer is the best of its N unadvised agents. A claim
holds *clearly* when the bootstrap 95 % interval of the difference to every other condition
excludes 0 on the claimed side (`readings.judge_claim`). The *power* at N is the share of
seeds where it does; the answer a study plan needs is the smallest N with power >= 80 %.

Cheap because nested: an agent's stream depends only on the root seed and its names, so the
first N agents of a run with more agents are the N-agent run's agents. The unadvised pool is
trained once at the largest N; the advised conditions once per distinct trainer (the best
of the first N pool agents changes only a few times as N grows), at the largest N that trainer
serves. `tests/test_power.py` holds the result to separate `run_experiment` calls.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronecoach.experiment.config import ExperimentConfig
from dronecoach.experiment.protocol import build_channel, make_trainer, pick_trainer
from dronecoach.experiment.readings import (
    HOLDS,
    PAPER_CLAIMS,
    Reading,
    cell_statistics,
    verdicts,
)
from dronecoach.experiment.results import write_csv
from dronecoach.experiment.tasks import AgentResult, make_tasks, run_tasks, scenario_label
from dronecoach.learning import kernel
from dronecoach.parallel import Executor, chunked
from dronecoach.parallel.local import SerialExecutor

TARGET_POWER = 0.8
# The reading of the headline table and figure: the one the paper's numbers fit best
# (README, docs/science.md); power.csv has every reading.
HEADLINE = Reading("received", "curve")
BY_SEED_COLUMNS = ("agents", "seed", "reading", "claim", "scenario", "verdict", "clearly")
COLUMNS = ("reading", "claim", "scenario", "agents", "seeds", "holds", "clearly")

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class PowerResult:
    """Rows per agents x seed x reading x claim x scenario, and the experiment's name."""

    name: str
    agents: tuple[int, ...]
    seeds: tuple[int, ...]
    rows: list[dict]


def _run(executor: Executor, tasks: list, progress: Progress | None, what: str) -> list:
    if not tasks:
        return []
    chunks = chunked(tasks, max(1, executor.workers) * 8)
    done = [0]

    def on_done(_i, chunk):
        done[0] += len(chunk)
        if progress:
            progress(what, done[0], len(tasks))

    ran = executor.run(run_tasks, chunks, on_done)
    return [r for chunk in ran for r in chunk]


def power_rows(
    config: ExperimentConfig,
    agents: Sequence[int],
    seeds: Sequence[int],
    executor: Executor | None = None,
    progress: Progress | None = None,
) -> PowerResult:
    """Run the nested experiments of every seed and judge every claim at every N."""
    agents = tuple(sorted(set(int(n) for n in agents)))
    if not agents or agents[0] < 2:
        raise ValueError("the power analysis needs numbers of agents >= 2")
    executor = executor or SerialExecutor()
    if config.backend == "grid":
        kernel.warm_up()
    plain = [c for c in config.conditions if not c.advised]
    advised = [c for c in config.conditions if c.advised]
    if not plain and advised and config.trainer.source != "files":
        raise ValueError("the best_autonomous trainer needs an unadvised condition")
    channel = build_channel(config).channel.table()
    top = agents[-1]
    # Phase 1 of every seed at once: the unadvised pools at the largest N.
    cfgs = {s: config.model_copy(update={"seed": s, "agents": top}) for s in seeds}
    pool_tasks = [t for s in seeds for t in make_tasks(cfgs[s], plain)]
    pools = _run(executor, pool_tasks, progress, "unadvised agents")
    by_seed: dict[int, list[AgentResult]] = {s: [] for s in seeds}
    for task, result in zip(pool_tasks, pools, strict=True):
        by_seed[task.seed].append(result)
    # Phase 2: each N's trainer per seed and scenario; phase 3 once per distinct trainer.
    plan: dict[tuple[int, str, int | None], int] = {}  # (seed, scenario, trainer agent) -> N
    trainer_of: dict[tuple[int, str, int], tuple[int | None, object]] = {}
    for s in seeds:
        for scenario in config.scenarios:
            label = scenario_label(scenario)
            for n in agents:
                if not advised:
                    continue
                if config.trainer.source == "files":
                    key, q = None, None
                else:
                    pool = [
                        r
                        for r in by_seed[s]
                        if r.scenario == label and r.condition == plain[0].name and r.agent < n
                    ]
                    best = pick_trainer(pool)
                    key, q = best.agent, best.q
                trainer_of[(s, scenario, n)] = (key, q)
                plan[(s, scenario, key)] = max(plan.get((s, scenario, key), 0), n)
    advised_tasks, owners = [], []
    for (s, scenario, key), n in plan.items():
        _, q = next(v for k, v in trainer_of.items() if k[:2] == (s, scenario) and v[0] == key)
        if q is None:
            from dronecoach.experiment.protocol import trainer_q

            q = trainer_q(config, scenario, None)
        cfg = config.model_copy(update={"seed": s, "agents": n, "scenarios": [scenario]})
        tasks = make_tasks(cfg, advised, {scenario: make_trainer(config, q)}, channel)
        advised_tasks += tasks
        owners += [(s, scenario, key)] * len(tasks)
    ran = _run(executor, advised_tasks, progress, "advised agents")
    advised_by: dict[tuple[int, str, int | None], list[AgentResult]] = {}
    for owner, result in zip(owners, ran, strict=True):
        advised_by.setdefault(owner, []).append(result)
    # Judge every claim of every (N, seed): the bootstraps run on the executor too.
    jobs = []
    for s in seeds:
        for n in agents:
            results = [r for r in by_seed[s] if r.agent < n]
            for scenario in config.scenarios if advised else ():
                key = trainer_of[(s, scenario, n)][0]
                results += [r for r in advised_by[(s, scenario, key)] if r.agent < n]
            jobs.append((n, s, _returns(results, config)))
    judged = _run_jobs(executor, jobs, progress)
    rows = [row for chunk in judged for row in chunk]
    return PowerResult(config.name, agents, tuple(seeds), rows)


def _returns(results: list[AgentResult], config: ExperimentConfig) -> list[tuple]:
    """(scenario, condition, env returns, received returns) per cell, in the config's order."""
    order = {c.name: i for i, c in enumerate(config.conditions)}
    scen = {scenario_label(sc): i for i, sc in enumerate(config.scenarios)}
    groups: dict[tuple[str, str], list[AgentResult]] = {}
    for r in sorted(results, key=lambda r: (scen[r.scenario], order[r.condition], r.agent)):
        groups.setdefault((r.scenario, r.condition), []).append(r)
    return [
        (
            sc,
            cond,
            np.array([a.column("env_return") for a in g]).reshape(len(g), -1),
            np.array([a.column("received_return") for a in g]).reshape(len(g), -1),
        )
        for (sc, cond), g in groups.items()
    ]


def judge_jobs(jobs: list[tuple]) -> list[list[dict]]:
    """Rows of every claim under every reading for each (N, seed, cells) job (a worker's)."""
    out = []
    for n, seed, cells in jobs:
        stats = {(sc, c): cell_statistics(sc, c, env, rec) for sc, c, env, rec in cells}
        out.append(
            [
                {
                    "agents": n,
                    "seed": seed,
                    "reading": v.reading.short,
                    "claim": v.claim.text,
                    "scenario": v.scenario,
                    "verdict": v.verdict,
                    "clearly": int(v.verdict == HOLDS),
                }
                for v in verdicts(stats)
            ]
        )
    return out


def _run_jobs(executor: Executor, jobs: list, progress: Progress | None) -> list[list[dict]]:
    chunks = chunked(jobs, max(1, executor.workers) * 4)
    done = [0]

    def on_done(_i, chunk):
        done[0] += len(chunk)
        if progress:
            progress("bootstrapped (agents, seed)", done[0], len(jobs))

    return [rows for chunk in executor.run(judge_jobs, chunks, on_done) for rows in chunk]


def power_table(result: PowerResult) -> list[dict]:
    """Per reading x claim x scenario x N: share of seeds it holds, and holds clearly."""
    groups: dict[tuple[str, str, str, int], list[dict]] = {}
    for r in result.rows:
        groups.setdefault((r["reading"], r["claim"], r["scenario"], r["agents"]), []).append(r)
    return [
        {
            "reading": k[0],
            "claim": k[1],
            "scenario": k[2],
            "agents": k[3],
            "seeds": len(g),
            "holds": sum(r["verdict"].startswith("holds") for r in g) / len(g),
            "clearly": sum(r["clearly"] for r in g) / len(g),
        }
        for k, g in groups.items()
    ]


def needed(table: Sequence[dict], reading: str, target: float = TARGET_POWER) -> dict:
    """(claim, scenario) -> the smallest N whose clear share reaches `target`, or None."""
    out: dict[tuple[str, str], int | None] = {}
    for row in sorted(table, key=lambda r: r["agents"]):
        if row["reading"] != reading:
            continue
        key = (row["claim"], row["scenario"])
        out.setdefault(key, None)
        if out[key] is None and row["clearly"] >= target:
            out[key] = row["agents"]
    return out


def power_markdown(
    result: PowerResult, reading: Reading = HEADLINE, unit: str = "agents", extra: str = ""
) -> str:
    """The headline table: clear share per claim and scenario at every N, and the N needed."""
    table = power_table(result)
    need = needed(table, reading.short)
    top = result.agents[-1]
    seeds = result.seeds
    lines = [
        f"# `{result.name}`: how many {unit} each claim needs",
        "",
        f"Share of {len(seeds)} root seeds ({', '.join(map(str, seeds))}) for which each of the "
        f"paper's claims holds clearly (every bootstrap 95 % interval of the difference to "
        f"another condition excludes 0), reading *{reading.label}*, against the number of "
        f"{unit} per condition; the last column is the smallest number at which it holds in "
        f">= {TARGET_POWER:.0%} of seeds. `power.csv` has every reading. {extra}".rstrip(),
        "",
        "| claim | scenario | " + " | ".join(f"{n}" for n in result.agents) + f" | {unit} needed |",
        "|" + "---|" * (3 + len(result.agents)),
    ]
    cells = {
        (r["claim"], r["scenario"], r["agents"]): r for r in table if r["reading"] == reading.short
    }
    for (claim, scenario), n in need.items():
        shares = [
            f"{100 * cells[(claim, scenario, a)]['clearly']:.0f} %"
            if (claim, scenario, a) in cells
            else "–"
            for a in result.agents
        ]
        verdict = str(n) if n is not None else f"not reached at {top}"
        lines.append(f"| {claim} | {scenario} | " + " | ".join(shares) + f" | {verdict} |")
    return "\n".join(lines) + "\n"


def plot_power(
    result: PowerResult, out: Path, reading: Reading = HEADLINE, unit: str = "agents"
) -> Path:
    """One panel per scenario: clear share of seeds against N (log axis), a line per claim."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = [r for r in power_table(result) if r["reading"] == reading.short]
    scenarios = list(dict.fromkeys(r["scenario"] for r in table))
    fig, axes = plt.subplots(
        1, max(1, len(scenarios)), figsize=(4.2 * max(1, len(scenarios)), 3.6), squeeze=False
    )
    for ax, scenario in zip(axes[0], scenarios, strict=False):
        for claim in PAPER_CLAIMS:
            rows = sorted(
                (r for r in table if r["scenario"] == scenario and r["claim"] == claim.text),
                key=lambda r: r["agents"],
            )
            if rows:
                ax.plot(
                    [r["agents"] for r in rows],
                    [100 * r["clearly"] for r in rows],
                    marker="o",
                    label=claim.text,
                )
        ax.axhline(100 * TARGET_POWER, color="0.5", ls="--", lw=1)
        ax.set_xscale("log")
        ax.set_xticks(result.agents)
        ax.set_xticklabels([str(n) for n in result.agents])
        ax.set_ylim(-3, 103)
        ax.set_xlabel(f"{unit} per condition")
        ax.set_title(scenario)
    axes[0][0].set_ylabel(f"seeds where the claim holds clearly (%, n={len(result.seeds)})")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle(f"{result.name}: power of the paper's claims ({reading.label})", fontsize=10)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    out = Path(out)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def write_power(result: PowerResult, out: Path) -> dict[str, Path]:
    """power_by_seed.csv, power.csv, power.md and power.png into `out`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"by_seed": out / "power_by_seed.csv", "table": out / "power.csv"}
    write_csv(paths["by_seed"], result.rows, BY_SEED_COLUMNS)
    write_csv(paths["table"], power_table(result), COLUMNS)
    md = out / "power.md"
    md.write_text(power_markdown(result) + "\n![power](power.png)\n")
    paths["report"] = md
    paths["figure"] = plot_power(result, out / "power.png")
    return paths
