"""The paper's conditions on the flying drone with a deep agent: runs, curves, table, figure.

`dronecoach run deep-quick --out DIR` (or `deep-paper`, or any experiment file with a `[deep]`
table, see `deep.config`) trains Double DQN agents on UAVFlight-v0 under the paper's conditions
(autonomous, policy shaping, reward shaping, both), with the lifted tabular trainer: the best of
`trainer_agents` tabular agents of the paper's protocol on the same map's grid. The folder is
checked and locked as `run`'s is (a used folder is refused unless `--resume` or `--force`).
One JSON file per (scenario, condition, agent) in DIR/runs/ holds the per-episode and
per-evaluation curves, written atomically as each run finishes; `--resume` runs only the
missing ones. At the end DIR/summary.csv (the table), DIR/curves.csv (per episode and env
step), DIR/learning_curves.png and DIR/report.md.

`python -m dronecoach.deep.experiment --preset deep-quick --out DIR` does the same, with
`--steps`, `--agents`, `--scenario`, `--conditions`, `--eval-every`, `--minutes` overriding a
preset's values (the commands of docs/deep.md's measurements).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronecoach.channels import AdviceChannel, DirectChannel
from dronecoach.core.actions import Action
from dronecoach.core.transitions import build_table
from dronecoach.deep.config import DeepExperimentConfig, grid_of, load_deep_config
from dronecoach.errors import UserError
from dronecoach.output_folder import FOLDER_KINDS, FolderLock, check_writable
from dronecoach.parallel import check_executor

CONDITIONS = {
    "autonomous": (0.0, 0.0),
    "policy_shaping": (0.15, 0.0),
    "reward_shaping": (0.0, 0.15),
    "policy_and_reward_shaping": (0.15, 0.15),
}  # (policy shaping, reward shaping) probabilities: the paper's four conditions
DEEP_PRESETS = ("deep-quick", "deep-paper")
# What a deep run writes; --force removes exactly these (never other files a user keeps there).
OUTPUTS = ("config.toml", "runs", "summary.csv", "curves.csv", "learning_curves.png", "report.md")


def make_env(scenario: str, config: DeepExperimentConfig):
    """The scenario's UAVFlight-v0, with continuous commands for SAC."""
    from dronecoach.envs.uav_flight import UAVFlightEnv

    mode = "continuous" if config.deep.agent == "sac" else "discrete"
    return UAVFlightEnv(
        table=build_table(grid_of(scenario)), time_limit=config.deep.time_limit, action_mode=mode
    )


def tabular_trainer(scenario: str, config: DeepExperimentConfig):
    """The best of `trainer_agents` tabular Q-learners on the map's grid (highest last-5
    episodes' return), as the paper's trainer is the best autonomous agent."""
    from dronecoach.learning import kernel
    from dronecoach.learning.qlearning import QLearningConfig
    from dronecoach.learning.trainer import Trainer

    table = build_table(grid_of(scenario))
    best, best_score = None, -math.inf
    deep = config.deep
    seeds = np.random.SeedSequence(config.seed).spawn(deep.trainer_agents)
    for ss in seeds:
        res = kernel.run_agent(
            table, np.random.default_rng(ss), deep.trainer_episodes, 500, QLearningConfig()
        )
        score = float(np.mean([e.env_return for e in res.episodes[-5:]]))
        if score > best_score:
            best, best_score = res.q, score
    return Trainer(best, deep.judge, deep.availability, deep.accuracy)


AGENT_NAMES = {"dqn": "Double DQN", "sac": "SAC"}
BEST_OF_LAST = 20  # training episodes the best autonomous deep agent is judged on


def best_deep_agent(results: list[dict]) -> dict:
    """The paper's choice of trainer among autonomous agents: the highest mean return over
    the last BEST_OF_LAST training episodes, then the lowest spread (std) of those returns."""

    def key(r: dict):
        returns = [e["return"] for e in r["episodes"][-BEST_OF_LAST:]] or [-math.inf]
        return (-float(np.mean(returns)), float(np.std(returns)), r["agent"])

    return min(results, key=key)


@dataclass(frozen=True)
class NetworkTrainer:
    """The chosen autonomous agent as a trainer, in a form a task can carry to any worker (a
    Ray node need not see the run folder): its saved network's bytes. `build` gives the
    `PolicyTrainer` (a DQN's greedy command; a SAC actor's mean action as the nearest command)."""

    network: bytes
    agent: str
    availability: float
    accuracy: float

    def build(self):
        import io

        import torch

        from dronecoach.deep.trainers import PolicyTrainer

        state = torch.load(io.BytesIO(self.network))
        if self.agent == "sac":
            from dronecoach.deep import sac
            from dronecoach.envs.uav_flight import OBS_SIZE, nearest_command

            actor = sac.Actor(OBS_SIZE, 4, sac.Config().hidden)
            actor.load_state_dict(state)
            mean = sac.mean_action(actor)
            greedy = lambda obs: nearest_command(mean(obs))  # noqa: E731
        else:
            from dronecoach.deep import dqn
            from dronecoach.envs.uav_flight import OBS_SIZE

            q = dqn.QNetwork(OBS_SIZE, len(Action), dqn.Config().hidden)
            q.load_state_dict(state)
            greedy = dqn.greedy_policy(q)
        return PolicyTrainer(greedy, self.availability, self.accuracy)


def deep_trainer(runs: Path, label: str, chosen: dict, config: DeepExperimentConfig):
    """The chosen autonomous agent's saved network as a trainer (`NetworkTrainer`)."""
    deep = config.deep
    network = (runs / f"{label}_autonomous_{chosen['agent']}.pt").read_bytes()
    return NetworkTrainer(network, deep.agent, deep.availability, deep.accuracy)


@dataclass(frozen=True)
class AgentTask:
    """One agent of the protocol (scenario x condition x seed) as a picklable work item: its
    trainer (a tabular `Trainer` or a `NetworkTrainer`, built before the task) and channel go
    with it, so a task runs the same in this process, a local worker or a Ray node."""

    scenario: str
    condition: str
    agent: int
    config: DeepExperimentConfig
    trainer: object = None
    channel: AdviceChannel | None = None
    keep_network: bool = False  # return the trained network's bytes (a trainer-to-be)


def train_task(task: AgentTask) -> dict:
    """Train one agent (the body of every executor's task): its result row, with the trained
    network's bytes under "network" when the task keeps it. One torch thread always, so that
    serial, local-parallel and Ray runs of a seed are the same numbers."""
    from dronecoach.deep.advice import Shaping

    scenario, condition, config = task.scenario, task.condition, task.config
    ps, rs = CONDITIONS[condition]
    seed = config.seed * 1000 + task.agent
    deep = config.deep
    env = make_env(scenario, config)
    if ps or rs:
        trainer = task.trainer.build() if isinstance(task.trainer, NetworkTrainer) else task.trainer
        env = Shaping(env, trainer, task.channel or DirectChannel(), ps, rs, seed=seed)
    deadline = None if deep.minutes is None else deep.minutes * 60.0
    common = dict(
        eval_env=make_env(scenario, config),
        eval_every=deep.eval_every,
        eval_episodes=deep.eval_episodes,
        deadline_s=deadline,
        keep_best=deep.keep_best,
        test_episodes=deep.test_episodes,
    )
    learning_starts = min(1_000, deep.steps // 5)
    if deep.agent == "sac":
        from dronecoach.deep import sac

        cfg = sac.Config(
            total_steps=deep.steps, learning_starts=learning_starts, seed=seed, threads=1
        )
        res = sac.train(env, cfg, **common)
    else:
        from dronecoach.deep import dqn

        cfg = dqn.Config(
            total_steps=deep.steps, learning_starts=learning_starts, seed=seed, threads=1
        )
        res = dqn.train(env, cfg, **common)
    final = res.evaluations[-1]["success"] if res.evaluations else float("nan")
    row = {
        "scenario": grid_of(scenario).name,
        "condition": condition,
        "agent": task.agent,
        "seed": seed,
        "env_steps": res.env_steps,
        "wall_s": res.wall_s,
        "final_success": final,
        "kept_at": res.best_at,
        "test_success": res.test["success"] if res.test else None,
        "episodes": res.episodes,
        "evaluations": res.evaluations,
    }
    if task.keep_network:
        import io

        import torch

        buf = io.BytesIO()
        torch.save(res.q.state_dict(), buf)
        row["network"] = buf.getvalue()
    return row


def steps_to(evaluations: list[dict], level: float) -> float:
    """Env steps at the first evaluation with success >= level (inf: never)."""
    for ev in evaluations:
        if ev["success"] >= level:
            return ev["env_steps"]
    return math.inf


def t_half(values: np.ndarray) -> float:
    """Student-t 95 % half-width of the mean (nan for fewer than 2 values or any nan)."""
    from scipy import stats

    n = len(values)
    if n < 2 or np.isnan(values).any():
        return math.nan
    return float(stats.t.ppf(0.975, n - 1) * values.std(ddof=1) / math.sqrt(n))


BOOTSTRAP = 10_000  # resamples of the agents for the median's interval (seeded: repeatable)


def bootstrap_median(values: list[float], seed: int = 0) -> tuple[float, float]:
    """Percentile-bootstrap 95 % interval of the median over agents; an agent that never
    reached the level counts as infinitely many steps (an end at inf: not bounded)."""
    if len(values) < 2:
        return math.nan, math.nan
    x = np.asarray(values, float)
    rng = np.random.default_rng(seed)
    medians = np.median(x[rng.integers(0, len(x), (BOOTSTRAP, len(x)))], axis=1)
    lo = np.percentile(medians, 2.5, method="lower")  # no interpolation: inf stays inf
    return float(lo), float(np.percentile(medians, 97.5, method="higher"))


def check_framework() -> None:
    """The deep protocol needs PyTorch (the `deep` extra): a clear error before any folder is
    touched, found without importing it (`import dronecoach` stays light)."""
    import importlib.util

    if importlib.util.find_spec("torch") is None:
        from dronecoach.deep.config import DEEP_EXTRA

        raise UserError(f"the deep protocol needs PyTorch, which is not installed: {DEEP_EXTRA}")


def expected_bytes(config: DeepExperimentConfig) -> int:
    """A generous estimate of what a deep run writes: run files, curves.csv, figure, report."""
    runs = len(config.scenarios) * len(config.conditions) * config.agents
    return runs * config.deep.steps * 30 + 2_000_000  # <= 30 bytes per step of JSON and CSV


def check_folder(out: Path, config: DeepExperimentConfig, force: bool, resume: bool) -> None:
    """Whether `out` may take this run, without writing anything: a UserError if not. A folder
    holding a run is refused unless `resume` (same config: finish it) or `force`; a folder of
    another kind of dronecoach output is refused always."""
    if force and resume:
        raise UserError("--force starts over and --resume continues: give one of them")
    if not out.is_dir():
        return
    for kind, names in FOLDER_KINDS.items():
        hit = [n for n in names if n != "config.toml" and (out / n).exists()]  # ours too
        if hit:
            raise UserError(
                f"{out} holds a dronecoach {kind} ({hit[0]}), not a deep run; choose another --out"
            )
    existing = [n for n in OUTPUTS if (out / n).exists()]
    saved = out / "config.toml"
    if existing and not (force or resume):
        raise UserError(
            f"{out} already holds a run ({', '.join(existing)}); pass --resume to finish "
            "it, --force to replace it, or choose another --out"
        )
    if resume and saved.exists():
        if saved.read_text() != config.to_toml():
            raise UserError(
                f"{out} holds a run of a different config (config.toml differs); resume "
                "with the same experiment and options, or pass --force to replace it"
            )
    elif resume and existing:
        raise UserError(
            f"{out} has outputs but no config.toml, so there is nothing to resume safely; "
            "pass --force to replace them"
        )


@contextlib.contextmanager
def open_folder(out: Path, config: DeepExperimentConfig, force: bool, resume: bool):
    """Check, lock and prepare `out` as `dronecoach run` does, before any training: the checks
    of `check_folder` again under the lock; with `force` the run's outputs are removed first
    (nothing else). Yields while the lock is held."""
    check_folder(out, config, force, resume)
    check_writable(out, expected_bytes(config))
    with FolderLock(out, "run"):
        check_folder(out, config, force, resume)  # another process may have come first
        if force:
            for name in OUTPUTS:
                path = out / name
                if path.exists():
                    shutil.rmtree(path) if path.is_dir() else path.unlink()
        (out / "runs").mkdir(exist_ok=True)
        for torn in (out / "runs").glob("*.tmp"):  # half-written by a killed run (glob: dot too)
            torn.unlink()
        _write(out / "config.toml", config.to_toml())
        yield


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def run_experiment(
    config: DeepExperimentConfig,
    out: Path,
    *,
    force: bool = False,
    resume: bool = False,
    echo: Callable[[str], None] = print,
    workers: int | None = 1,
    executor: str | None = None,
    address: str | None = None,
    channel: AdviceChannel | None = None,
    base_dir: Path | None = None,
) -> dict:
    """Every run of `config` into `out` (checked and locked first), then the table, curves,
    figure and report. Returns what happened: runs done now / before, wall time, files.

    Each agent (scenario x condition x seed) is one task of the executor (`parallel`:
    "serial", "process" with `workers`, or "ray" at `address` or on a private local
    instance), the same kinds and defaults as the tabular protocol's. Trainers are built
    before the tasks that need them: the lifted tabular trainer here, first; the deep trainer
    once its scenario's autonomous agents are done (a second round). Each agent's file is
    written as it arrives, so an interrupted run keeps every finished agent and `--resume`
    runs only the others. A seed's result does not depend on the executor.

    `channel`: the advice channel built already (the CLI builds a voice channel with
    progress); otherwise built here from `config.channel` (paths against `base_dir`)."""
    check_framework()
    check_executor(executor, workers)
    check_folder(out, config, force, resume)  # before any channel, trainer or Ray is started
    start = time.perf_counter()
    with open_folder(out, config, force, resume):
        runs = out / "runs"
        keys = [
            (scenario, condition, agent)
            for scenario in config.scenarios
            # The autonomous agents first: the deep trainer is chosen among them.
            for condition in sorted(config.conditions, key=lambda c: c != "autonomous")
            for agent in range(config.agents)
        ]
        found: dict[tuple, dict] = {}
        for key in keys:
            path = _run_path(runs, key)
            if path.exists():
                found[key] = json.loads(path.read_text())
        before = len(found)
        missing = [k for k in keys if k not in found]
        advised = [k for k in missing if k[1] != "autonomous"]
        if advised and channel is None:
            channel = build_channel(config, base_dir)
        from dronecoach.parallel import make_executor

        deep_wanted = config.deep.trainer == "deep"

        def record(tasks: list[AgentTask]):
            def on_done(i: int, r: dict) -> None:
                task = tasks[i]
                key = (task.scenario, task.condition, task.agent)
                network = r.pop("network", None)
                if network is not None:  # first: a run file means its network is there too
                    _write_bytes(_run_path(runs, key).with_suffix(".pt"), network)
                _write(_run_path(runs, key), json.dumps(r))
                found[key] = r
                echo(
                    f"{r['scenario']} {r['condition']} agent {r['agent']}: {r['env_steps']} "
                    f"steps, final greedy success {r['final_success']:.2f}{_tested(r)}, "
                    f"{r['wall_s']:.0f} s"
                )

            return on_done

        if missing:
            echo(
                f"{config.name}: {len(missing)} of {len(keys)} agents to train "
                f"({config.deep.steps:,} env steps each) on --executor {executor or 'serial'}"
                f" with {workers or 'all'} worker(s); a line as each agent finishes"
            )
            with make_executor(workers, executor, address) as ex:
                trainers: dict[str, object] = {}
                if not deep_wanted:  # the lifted trainer: built here, before any task
                    for scenario in dict.fromkeys(k[0] for k in advised):
                        trainers[scenario] = tabular_trainer(scenario, config)
                first = [k for k in missing if not deep_wanted or k[1] == "autonomous"]
                rounds = [first, [k for k in missing if k not in first]]
                for n, round_keys in enumerate(rounds):
                    if not round_keys:
                        continue
                    if n == 1:  # the deep trainers, from the autonomous agents now all done
                        for scenario in dict.fromkeys(k[0] for k in round_keys):
                            label = grid_of(scenario).name
                            mine = [
                                found[k] for k in keys if k[0] == scenario and k[1] == "autonomous"
                            ]
                            chosen = best_deep_agent(mine)
                            trainers[scenario] = deep_trainer(runs, label, chosen, config)
                            echo(f"{label}: trainer = autonomous agent {chosen['agent']}")
                    tasks = []
                    for s, c, a in round_keys:
                        advised_here = c != "autonomous"
                        tasks.append(AgentTask(
                            s, c, a, config,
                            trainer=trainers[s] if advised_here else None,
                            channel=channel if advised_here else None,
                            keep_network=deep_wanted and not advised_here,
                        ))  # fmt: skip
                    ex.run(train_task, tasks, on_done=record(tasks))
        results = [found[k] for k in keys]
        written = write_outputs(out, results, config, getattr(channel, "name", None))
    return {
        "ran": len(results) - before,
        "before": before,
        "wall_s": time.perf_counter() - start,
        "written": ["config.toml", *written, f"runs/ ({len(results)} files)"],
    }


def _run_path(runs: Path, key: tuple) -> Path:
    scenario, condition, agent = key
    return runs / f"{grid_of(scenario).name}_{condition}_{agent}.json"


def build_channel(config: DeepExperimentConfig, base_dir: Path | None = None, progress=None):
    """The advice channel of `config.channel`: direct, or the voice channel's table (its clips
    decoded once, cached on disk; paths against the experiment file's folder)."""
    if config.channel.kind == "direct":
        return DirectChannel()
    from dronecoach.channels.voice import build_voice_channel

    return build_voice_channel(config.channel, base_dir or Path.cwd(), progress)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m dronecoach.deep.experiment", description=__doc__.splitlines()[0]
    )
    p.add_argument("--preset", default="deep-quick", choices=DEEP_PRESETS)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--scenario", nargs="+")
    p.add_argument("--conditions", nargs="+", choices=list(CONDITIONS))
    p.add_argument("--agents", type=int)
    p.add_argument("--steps", type=int)
    p.add_argument("--eval-every", type=int)
    p.add_argument("--minutes", type=float, help="wall-clock cap per agent")
    from dronecoach.cli.options import add_executor_options, executor_settings

    add_executor_options(p)  # --executor serial|process|ray, --workers, --address: as `run`'s
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="finish the run --out holds")
    again.add_argument("--force", action="store_true", help="replace the run --out holds")
    a = p.parse_args(argv)
    from dronecoach.deep.config import parse_deep_config

    data = load_deep_config(a.preset).model_dump(mode="json", exclude_none=True)
    top = {"scenarios": a.scenario, "conditions": a.conditions, "agents": a.agents}
    deep = {"steps": a.steps, "eval_every": a.eval_every, "minutes": a.minutes}
    data.update({k: v for k, v in top.items() if v is not None})
    data["deep"].update({k: v for k, v in deep.items() if v is not None})
    try:
        workers, kind, address = executor_settings(a)
        config = parse_deep_config(data, f"preset {a.preset} with options")
        done = run_experiment(
            config,
            a.out,
            force=a.force,
            resume=a.resume,
            workers=workers,
            executor=kind,
            address=address,
        )
    except UserError as exc:
        p.error(str(exc))
    print(f"Wrote {a.out}/: {', '.join(done['written'])}")
    return 0


def write_outputs(
    out: Path, results: list[dict], config: DeepExperimentConfig, channel_name: str | None = None
) -> list[str]:
    """summary.csv (one row per scenario and condition), curves.csv, learning_curves.png,
    report.md; returns their names."""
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
    level = config.deep.level
    rows = []
    for (scenario, condition), rs in groups.items():
        final = np.array([r["final_success"] for r in rs], float)
        tested = np.array([r.get("test_success") for r in rs], float)  # None -> nan
        reach = [steps_to(r["evaluations"], level) for r in rs]
        n = len(final)
        lo, hi = bootstrap_median(reach)
        rows.append({
            "scenario": scenario,
            "condition": condition,
            "agents": n,
            "final_success_mean": round(float(final.mean()), 3),
            "final_success_ci95": round(t_half(final), 3),
            "test_success_mean": round(float(tested.mean()), 3),
            "test_success_ci95": round(t_half(tested), 3),
            "level": level,
            "reached_level": f"{sum(math.isfinite(x) for x in reach)}/{n}",
            "steps_to_level_median": float(np.median(reach)) if reach else math.nan,
            "steps_to_level_ci95_lo": lo,
            "steps_to_level_ci95_hi": hi,
            # Advice over all its agents' training episodes: pieces intended, delivered as
            # another (misheard), not delivered (rejected): the channel's effect.
            **{k: sum(e.get(k, 0) for r in rs for e in r["episodes"])
               for k in ("advice", "misheard", "rejected")},
            "env_steps_mean": round(float(np.mean([r["env_steps"] for r in rs])), 1),
            "wall_s_mean": round(float(np.mean([r["wall_s"] for r in rs])), 1),
        })  # fmt: skip
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    figure(out / "learning_curves.png", groups, AGENT_NAMES[config.deep.agent])
    _write(out / "report.md", report(config, rows, results, channel_name))
    return ["summary.csv", "curves.csv", "learning_curves.png", "report.md"]


def report(
    config: DeepExperimentConfig,
    rows: list[dict],
    results: list[dict],
    channel_name: str | None = None,
) -> str:
    """The run's report: what was run, the table per scenario x condition with intervals,
    the learning-curve figure, and the times."""
    deep = config.deep
    cap = f", at most {deep.minutes:g} min each" if deep.minutes else ""
    who = (
        "the best autonomous deep agent of the scenario (highest mean return over its last "
        f"{BEST_OF_LAST} training episodes, then the lowest spread)"
        if deep.trainer == "deep"
        else f"the lifted tabular trainer (the best of {deep.trainer_agents} tabular agents x "
        f"{deep.trainer_episodes} episodes on the map's grid, judge {deep.judge})"
    )
    pct = f"{deep.level:.0%}"
    kept = (
        "the one of its best evaluation (the latest among equals)" if deep.keep_best else "the last"
    )
    test = (
        f"{deep.test_episodes} greedy episodes from seeds 50000, 50001, ... (neither trained "
        "on nor used to choose the network)"
        if deep.test_episodes
        else "none"
    )
    lines = [
        f"# {config.name}: {AGENT_NAMES[deep.agent]} on UAVFlight-v0 with the paper's advice",
        "",
        f"Scenarios {', '.join(r for r in dict.fromkeys(r['scenario'] for r in rows))}; "
        f"conditions {', '.join(config.conditions)}; {config.agents} agent"
        f"{'s' if config.agents != 1 else ''} each, "
        f"{deep.steps:,} environment steps of 0.2 s per agent{cap}; root seed {config.seed} "
        f"(agent i: seed {config.seed}000 + i, the same in every condition). Advice 15 % from "
        f"{who}, availability {deep.availability:g}, accuracy {deep.accuracy:g}, "
        f"{channel_name or config.channel.kind} channel. Greedy "
        f"evaluation: {deep.eval_episodes} episodes every {deep.eval_every:,} steps "
        "(seeds 10000, 10001, ...).",
        "",
        f"The network an agent ends with: {kept}; test: {test}. Steps to {pct}: env steps at "
        f"the first evaluation at or above {pct} greedy success (median over agents, "
        f"percentile-bootstrap 95 % interval, {BOOTSTRAP:,} resamples; never = not within "
        "the budget).",
        "",
        "## Greedy success",
        "",
        "| scenario | condition | agents | last evaluation (mean ± t 95 %) | test of the kept "
        f"network (mean ± t 95 %) | reached {pct} | median env steps to {pct} [95 % CI] "
        "| env steps (mean) | wall s per agent (mean) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lo, hi = r["steps_to_level_ci95_lo"], r["steps_to_level_ci95_hi"]
        interval = "" if math.isnan(lo) else f" [{_steps(lo)}, {_steps(hi)}]"
        lines.append(
            f"| {r['scenario']} | {r['condition'].replace('_', ' ')} | {r['agents']} "
            f"| {_mean_ci(r['final_success_mean'], r['final_success_ci95'])} "
            f"| {_mean_ci(r['test_success_mean'], r['test_success_ci95'])} "
            f"| {r['reached_level']} | {_steps(r['steps_to_level_median'])}{interval} "
            f"| {r['env_steps_mean']:,.0f} | {r['wall_s_mean']:.1f} |"
        )
    advised = [r for r in rows if r["advice"]]
    if advised:
        lines += ["", f"Advice in training, through the {channel_name or config.channel.kind} "
                  "channel (all agents of a row): pieces intended, misheard (delivered as "
                  "another), rejected (nothing delivered):", ""]  # fmt: skip
        lines += [
            f"- {r['scenario']}, {r['condition'].replace('_', ' ')}: {r['advice']:,} intended, "
            f"{r['misheard']:,} misheard, {r['rejected']:,} rejected"
            for r in advised
        ]
    total = sum(r["wall_s"] for r in results)
    steps = sum(r["env_steps"] for r in results)
    lines += [
        "",
        "## Learning curves",
        "",
        "![Greedy success rate against environment steps, mean ± 1.96 SE](learning_curves.png)",
        "",
        "Per episode and per evaluation: curves.csv; one file per run: runs/.",
        "",
        "## Times",
        "",
        f"Training and evaluation of {len(results)} runs: {total:.1f} s of wall time in all "
        f"({steps:,} environment steps, {steps / total if total else 0:.0f} steps/s).",
        "",
    ]
    return "\n".join(lines)


def _tested(r: dict) -> str:
    test = r.get("test_success")
    return "" if test is None else f" (kept network at {r['kept_at']:,} steps: test {test:.2f})"


def _steps(x: float) -> str:
    return f"{x:,.0f}" if math.isfinite(x) else "never"


def _mean_ci(mean: float, half: float) -> str:
    if math.isnan(mean):
        return "-"
    return f"{mean:.2f}" if math.isnan(half) else f"{mean:.2f} ± {half:.2f}"


def figure(path: Path, groups: dict, agent: str = "Double DQN") -> None:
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
        ax.set_title(f"{agent} on UAVFlight-v0, {scenario}")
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
