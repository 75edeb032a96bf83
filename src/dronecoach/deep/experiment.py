"""The paper's conditions on the flying drone with a deep agent: runs, curves, table, figure.

`python -m dronecoach.deep.experiment --preset deep-quick --out DIR` trains Double DQN agents
on UAVFlight-v0 under the conditions of a preset (autonomous, policy shaping, reward shaping,
both), with the lifted tabular trainer (the best of `trainer_agents` tabular agents of the
paper's protocol on the same map's grid) or the best autonomous DQN as trainer. One JSON file
per (scenario, condition, agent) in DIR/runs/ holds the per-episode and per-evaluation curves;
a run whose file exists is not run again (resumable: run the same command again). At the end
DIR/summary.csv (the table), DIR/curves.csv (per episode and env step) and
DIR/learning_curves.png.

Presets (see docs/deep.md): `deep-quick` (minutes: a 3 x 3 map, 2 agents, 3,000 steps) and
`deep-paper` (open and pillars, 4 conditions x 10 agents; hours on 2 cores). `--steps`,
`--agents`, `--scenario`, `--conditions`, `--minutes` override a preset's values.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from dronecoach.channels import DirectChannel
from dronecoach.core.grid import GridMap, load_scenario
from dronecoach.core.transitions import build_table
from dronecoach.errors import UserError

TINY_MAP = "..T\n...\nS..\n"
CONDITIONS = {
    "autonomous": (0.0, 0.0),
    "policy_shaping": (0.15, 0.0),
    "reward_shaping": (0.0, 0.15),
    "policy_and_reward_shaping": (0.15, 0.15),
}  # (policy shaping, reward shaping) probabilities: the paper's four conditions


@dataclass(frozen=True)
class Preset:
    name: str
    scenarios: tuple[str, ...]
    conditions: tuple[str, ...]
    agents: int
    steps: int  # env steps of training per agent
    eval_every: int
    eval_episodes: int
    time_limit: float  # s of flight per episode
    trainer_agents: int = 20  # tabular agents trained for the lifted trainer; the best advises
    trainer_episodes: int = 50
    seed: int = 2022
    minutes: float | None = None  # wall-clock cap per agent


PRESETS = {
    "deep-quick": Preset("deep-quick", ("tiny",), tuple(CONDITIONS), 2, 3_000, 500, 5, 10.0, 5, 20),
    "deep-paper": Preset(
        "deep-paper", ("open", "pillars"), tuple(CONDITIONS), 10, 100_000, 5_000, 10, 60.0
    ),
}


def grid_of(scenario: str) -> GridMap:
    if scenario == "tiny":
        return GridMap.from_text(TINY_MAP, name="tiny")
    return load_scenario(scenario)


def make_env(scenario: str, preset: Preset):
    from dronecoach.envs.uav_flight import UAVFlightEnv

    return UAVFlightEnv(table=build_table(grid_of(scenario)), time_limit=preset.time_limit)


def tabular_trainer(scenario: str, preset: Preset):
    """The best of `trainer_agents` tabular Q-learners on the map's grid (highest last-5
    episodes' return), as the paper's trainer is the best autonomous agent."""
    from dronecoach.learning import kernel
    from dronecoach.learning.qlearning import QLearningConfig
    from dronecoach.learning.trainer import Trainer

    table = build_table(grid_of(scenario))
    best, best_score = None, -math.inf
    seeds = np.random.SeedSequence(preset.seed).spawn(preset.trainer_agents)
    for ss in seeds:
        res = kernel.run_agent(
            table, np.random.default_rng(ss), preset.trainer_episodes, 500, QLearningConfig()
        )
        score = float(np.mean([e.env_return for e in res.episodes[-5:]]))
        if score > best_score:
            best, best_score = res.q, score
    return Trainer(best)


def run_one(scenario: str, condition: str, agent: int, preset: Preset, trainer) -> dict:
    from dronecoach.deep import dqn
    from dronecoach.deep.advice import Shaping

    ps, rs = CONDITIONS[condition]
    seed = preset.seed * 1000 + agent
    env = make_env(scenario, preset)
    if ps or rs:
        env = Shaping(env, trainer, DirectChannel(), ps, rs, seed=seed)
    cfg = dqn.Config(
        total_steps=preset.steps,
        learning_starts=min(1_000, preset.steps // 5),
        seed=seed,
    )
    deadline = None if preset.minutes is None else preset.minutes * 60.0
    res = dqn.train(
        env,
        cfg,
        eval_env=make_env(scenario, preset),
        eval_every=preset.eval_every,
        eval_episodes=preset.eval_episodes,
        deadline_s=deadline,
    )
    final = res.evaluations[-1]["success"] if res.evaluations else float("nan")
    return {
        "scenario": scenario,
        "condition": condition,
        "agent": agent,
        "seed": seed,
        "env_steps": res.env_steps,
        "wall_s": res.wall_s,
        "final_success": final,
        "episodes": res.episodes,
        "evaluations": res.evaluations,
    }


def steps_to(evaluations: list[dict], level: float) -> float:
    """Env steps at the first evaluation with success >= level (inf: never)."""
    for ev in evaluations:
        if ev["success"] >= level:
            return ev["env_steps"]
    return math.inf


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m dronecoach.deep.experiment", description=__doc__.splitlines()[0]
    )
    p.add_argument("--preset", default="deep-quick", choices=sorted(PRESETS))
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--scenario", nargs="+")
    p.add_argument("--conditions", nargs="+", choices=list(CONDITIONS))
    p.add_argument("--agents", type=int)
    p.add_argument("--steps", type=int)
    p.add_argument("--eval-every", type=int)
    p.add_argument("--minutes", type=float, help="wall-clock cap per agent")
    a = p.parse_args(argv)
    preset = PRESETS[a.preset]
    over = {
        "scenarios": tuple(a.scenario) if a.scenario else None,
        "conditions": tuple(a.conditions) if a.conditions else None,
        "agents": a.agents,
        "steps": a.steps,
        "eval_every": a.eval_every,
        "minutes": a.minutes,
    }
    preset = replace(preset, **{k: v for k, v in over.items() if v is not None})
    for s in preset.scenarios:
        if s != "tiny":
            try:
                load_scenario(s)
            except UserError as exc:
                p.error(str(exc))
    spec = json.dumps(preset.__dict__, indent=1, default=list)
    stamp = a.out / "preset.json"
    if stamp.exists() and _same_runs(stamp.read_text(), spec) is False:
        p.error(
            f"{a.out} holds runs of another preset or other settings ({stamp}); "
            "give a new --out, or the settings it was made with"
        )
    runs = a.out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    stamp.write_text(spec)
    results = []
    for scenario in preset.scenarios:
        trainer = None
        for condition in preset.conditions:
            for agent in range(preset.agents):
                path = runs / f"{scenario}_{condition}_{agent}.json"
                if path.exists():
                    results.append(json.loads(path.read_text()))
                    print(f"{path.name}: done before, kept", flush=True)
                    continue
                if trainer is None and condition != "autonomous":
                    trainer = tabular_trainer(scenario, preset)
                t = time.perf_counter()
                r = run_one(scenario, condition, agent, preset, trainer)
                tmp = path.with_suffix(".tmp")
                tmp.write_text(json.dumps(r))
                tmp.replace(path)
                results.append(r)
                print(
                    f"{scenario} {condition} agent {agent}: {r['env_steps']} steps, final greedy "
                    f"success {r['final_success']:.2f}, {time.perf_counter() - t:.0f} s",
                    flush=True,
                )
    write_outputs(a.out, results)
    return 0


def _same_runs(old: str, new: str) -> bool:
    """Whether two presets train the same runs (scenarios, conditions and agents may differ:
    a later command may add or collect runs)."""
    a, b = json.loads(old), json.loads(new)
    for key in ("scenarios", "conditions", "agents"):
        a.pop(key, None)
        b.pop(key, None)
    return a == b


def write_outputs(out: Path, results: list[dict]) -> None:
    """summary.csv (one row per scenario and condition), curves.csv, learning_curves.png."""
    from scipy import stats

    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scenario", "condition", "agent", "kind", "episode", "env_steps", "value"])
        for r in results:
            for e in r["episodes"]:
                w.writerow([r["scenario"], r["condition"], r["agent"], "return", e["episode"],
                            e["env_steps"], e["return"]])  # fmt: skip
            for ev in r["evaluations"]:
                w.writerow([r["scenario"], r["condition"], r["agent"], "greedy_success", "",
                            ev["env_steps"], ev["success"]])  # fmt: skip
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in results:
        groups.setdefault((r["scenario"], r["condition"]), []).append(r)
    rows = []
    for (scenario, condition), rs in groups.items():
        final = np.array([r["final_success"] for r in rs], float)
        reach = [steps_to(r["evaluations"], 0.9) for r in rs]
        finite = np.array([x for x in reach if math.isfinite(x)])
        n = len(final)
        half = (
            float(stats.t.ppf(0.975, n - 1) * final.std(ddof=1) / math.sqrt(n))
            if n > 1
            else math.nan
        )
        rows.append({
            "scenario": scenario,
            "condition": condition,
            "agents": n,
            "final_success_mean": round(float(final.mean()), 3),
            "final_success_ci95": round(half, 3),
            "reached_90pct": f"{len(finite)}/{n}",
            "steps_to_90pct_median": float(np.median(reach)) if reach else math.nan,
            "env_steps_mean": round(float(np.mean([r["env_steps"] for r in rs])), 1),
            "wall_s_mean": round(float(np.mean([r["wall_s"] for r in rs])), 1),
        })  # fmt: skip
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    figure(out / "learning_curves.png", groups)
    print(f"Wrote {out / 'summary.csv'}, {out / 'curves.csv'}, {out / 'learning_curves.png'}")


def figure(path: Path, groups: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = sorted({s for s, _ in groups})
    fig, axes = plt.subplots(1, len(scenarios), figsize=(5.5 * len(scenarios), 3.8), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        for (s, condition), rs in groups.items():
            if s != scenario:
                continue
            xs = sorted({ev["env_steps"] for r in rs for ev in r["evaluations"]})
            ys = np.array([[_at(r["evaluations"], x) for x in xs] for r in rs], float)
            mean = np.nanmean(ys, axis=0)
            n = np.sum(~np.isnan(ys), axis=0)
            se = np.nanstd(ys, axis=0, ddof=1) / np.sqrt(np.maximum(n, 1)) if len(rs) > 1 else 0
            ax.plot(xs, mean, label=f"{condition.replace('_', ' ')} (n={len(rs)})")
            lo, hi = np.clip(mean - 1.96 * se, 0, 1), np.clip(mean + 1.96 * se, 0, 1)
            ax.fill_between(xs, lo, hi, alpha=0.2)
        ax.set_title(f"Double DQN on UAVFlight-v0, {scenario}")
        ax.set_xlabel("environment steps (0.2 s each)")
        ax.set_ylabel("greedy success rate")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _at(evaluations: list[dict], x: int) -> float:
    for ev in evaluations:
        if ev["env_steps"] == x:
            return ev["success"]
    return math.nan


if __name__ == "__main__":
    raise SystemExit(main())
