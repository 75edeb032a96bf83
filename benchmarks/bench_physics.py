"""Benchmark of the MuJoCo physics backend (issue 4).

Prints, per scenario:
- CPU ms per discrete action (flying the whole table once from a settled hover, and by kind),
- the physics-only floor: measured mj_step cost x physics steps per action, and the ratio,
- the wall time of a short physics experiment: 2 agents x 3 episodes per condition through
  the reference loop `dronecoach.learning.qlearning.run_episode` on UAVPhysics-v0.
With --sweep also the full agreement sweep at all three altitudes, with and without wind.
With --paper the whole paper preset through the experiment runner on both backends (2 workers),
checking that every agent's per-episode steps, returns and collisions are identical.

Run: .venv/bin/python benchmarks/bench_physics.py [--sweep] [--paper] [--scenario pillars]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from dronecoach.channels import DirectChannel
from dronecoach.core.actions import Action
from dronecoach.core.grid import load_scenario
from dronecoach.core.transitions import build_table
from dronecoach.envs.uav_physics import UAVPhysicsEnv
from dronecoach.learning.kernel import run_agent
from dronecoach.learning.qlearning import QLearningConfig, run_episode
from dronecoach.learning.trainer import Trainer
from dronecoach.physics.agreement import all_pairs, measure
from dronecoach.physics.executor import ActionFlyer

KINDS = {
    "move": (Action.FORWARD, Action.BACK, Action.LEFT, Action.RIGHT),
    "turn": (Action.TURN_LEFT, Action.TURN_RIGHT),
    "climb/descend": (Action.UP, Action.DOWN),
    "stop": (Action.STOP,),
}


def mj_step_cost(ex: ActionFlyer, n: int = 4000, repeats: int = 7) -> float:
    """CPU seconds per mj_step of this model hovering in the open (best of `repeats` runs)."""
    m, d, step = ex.model, ex.data, mujoco.mj_step
    best = float("inf")
    for _ in range(repeats):
        ex.place(3, 0, 0, 1)
        d.ctrl[:] = ex.quad.mass * 9.81 / 4
        t = time.process_time()
        for _ in range(n):
            step(m, d)
        best = min(best, (time.process_time() - t) / n)
    return best


def per_action(table) -> None:
    ex = ActionFlyer(table.grid)
    measure(table, all_pairs(table)[:50], flyer=ex)  # warm-up: Numba compile / cache load
    step_cost = mj_step_cost(ex)
    pairs = all_pairs(table)
    t = time.process_time()
    res = measure(table, pairs, flyer=ex)
    cpu = time.process_time() - t
    flown = pairs  # all, blocked ones included (they cost ~0)
    ms = cpu / len(flown) * 1e3
    steps = res.sim_steps / len(flown)
    floor = steps * step_cost * 1e3
    print(f"  mj_step: {step_cost * 1e6:.2f} us")
    print(
        f"  whole table ({len(flown)} actions): {ms:.2f} ms CPU/action, {steps:.0f} steps/action, "
        f"floor {floor:.2f} ms, ratio {ms / floor:.2f}; agreement {res.rate:.2%} "
        f"({len(res.mismatches)} mismatches)"
    )
    for kind, actions in KINDS.items():
        sub = [(s, a) for s, a in pairs if a in actions]
        if kind == "move":  # only the moves that are flown
            sub = [(s, a) for s, a in sub if table.outcome[s, a] != 0]
        t = time.process_time()
        r = measure(table, sub, flyer=ex)
        c = (time.process_time() - t) / len(sub) * 1e3
        st = r.sim_steps / len(sub)
        print(
            f"    {kind:14s} {c:6.2f} ms CPU, {st:5.0f} steps ({st * 0.002:.2f} s simulated), "
            f"floor {st * step_cost * 1e3:.2f} ms, ratio {c / (st * step_cost * 1e3):.2f}"
        )


def experiment(table, agents: int = 2, episodes: int = 3, max_steps: int = 500) -> float:
    """2 agents x 3 episodes per condition on the physics env through `run_episode`."""
    teacher = run_agent(table, np.random.default_rng(99), 1000, max_steps, QLearningConfig()).q
    trainer = Trainer(teacher, availability=0.47, accuracy=0.95)
    conditions = {
        "autonomous": {},
        "policy shaping (L_a=0.3)": {"policy_shaping": 0.3},
        "reward shaping (L_rho=0.3)": {"reward_shaping": 0.3},
    }
    env = UAVPhysicsEnv(table=table, max_steps=max_steps)
    total_wall = total_cpu = 0.0
    total_steps = 0
    for name, kw in conditions.items():
        t_wall, t_cpu = time.perf_counter(), time.process_time()
        steps = reached = 0
        for agent in range(agents):
            rng = np.random.default_rng(agent)
            q = np.zeros((table.n_states, table.n_actions))
            env.reset(seed=agent)
            for _ in range(episodes):
                st = run_episode(
                    env, q, rng, max_steps, QLearningConfig(),
                    trainer, DirectChannel(), **kw,
                )  # fmt: skip
                steps += st.steps
                reached += st.reached
        wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
        total_wall += wall
        total_cpu += cpu
        total_steps += steps
        print(
            f"    {name:28s} {wall:6.1f} s wall, {cpu:6.1f} s CPU, {steps} steps "
            f"({cpu / steps * 1e3:.2f} ms/step), {reached}/{agents * episodes} reached the exit"
        )
    print(f"  experiment total: {total_wall:.1f} s wall ({agents} agents x {episodes} episodes x "
          f"{len(conditions)} conditions, max {max_steps} steps)")  # fmt: skip
    return total_cpu / total_steps * 1e3


def paper_estimate(table, ms_per_step: float, agents: int = 20, episodes: int = 20) -> None:
    """Steps of the paper's autonomous condition (20 x 20, grid engine) x physics ms per step.

    The physics backend reproduces the table exactly, so the same draws give the same episode
    lengths on either backend; advice conditions end episodes sooner, so 4 x this is an upper
    bound for the preset's four conditions.
    """
    steps = 0
    for agent in range(agents):
        run = run_agent(table, np.random.default_rng(agent), episodes, 500, QLearningConfig())
        steps += sum(e.steps for e in run.episodes)
    cpu = steps * ms_per_step / 1e3
    print(
        f"  paper preset estimate: autonomous {agents}x{episodes} = {steps} steps -> "
        f"{cpu / 60:.1f} min CPU at {ms_per_step:.2f} ms/step; 4 conditions <= {4 * cpu / 60:.1f} min"
    )


def full_sweep(table) -> None:
    ex = ActionFlyer(table.grid)
    for wind in (0.0, 0.05):
        for level in (0, 1, 2):
            t = time.process_time()
            r = measure(table, all_pairs(table), level=level, flyer=ex, wind=wind, seed=level)
            print(
                f"  sweep level {level} wind {wind:.2f} N: {r.checked} pairs, "
                f"agreement {r.rate:.4%}, {len(r.mismatches)} mismatches, {r.unsettled} "
                f"unsettled, {time.process_time() - t:.1f} s CPU"
            )
            for m in r.mismatches:
                print("    ", m)


def paper_both_backends(workers: int = 2) -> None:
    """The paper preset on grid and physics through `run_experiment`; compare every episode."""
    from dronecoach.experiment.config import load_config
    from dronecoach.experiment.protocol import run_experiment
    from dronecoach.parallel import ProcessExecutor

    config = load_config("paper")
    episodes = {}
    for backend in ("grid", "physics"):
        cfg = config.model_copy(update={"backend": backend})
        t_wall = time.perf_counter()
        res = run_experiment(cfg, ProcessExecutor(workers))
        wall = time.perf_counter() - t_wall
        steps = sum(e.steps for a in res.agents for e in a.episodes)
        episodes[backend] = {
            (a.scenario, a.condition, a.agent): [(e.steps, e.env_return, e.collisions)
                                                 for e in a.episodes]
            for a in res.agents
        }  # fmt: skip
        print(f"  paper preset, {backend}: {wall:.1f} s wall ({workers} workers), {steps} actions")
    differ = [k for k in episodes["grid"] if episodes["grid"][k] != episodes["physics"].get(k)]
    print(f"  agents whose episodes differ between backends: {len(differ)} {differ[:5]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", help="default: open and pillars")
    parser.add_argument("--sweep", action="store_true", help="full agreement sweep too")
    parser.add_argument("--no-experiment", action="store_true")
    parser.add_argument("--paper", action="store_true", help="paper preset on both backends")
    args = parser.parse_args()
    print(f"mujoco {mujoco.__version__}")
    for scenario in args.scenario or ["open", "pillars"]:
        table = build_table(load_scenario(scenario))
        print(f"scenario {scenario}:")
        per_action(table)
        if not args.no_experiment:
            paper_estimate(table, experiment(table))
        if args.sweep:
            full_sweep(table)
    if args.paper:
        paper_both_backends()


if __name__ == "__main__":
    main()
