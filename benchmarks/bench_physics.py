"""Benchmark of the MuJoCo physics backend (issue 4).

Prints, per scenario:
- CPU ms per discrete action (flying the whole table once from a settled hover, and by kind),
- the physics-only floor: measured mj_step cost x physics steps per action, and the ratio,
- the wall time of a short physics experiment: 2 agents x 3 episodes per condition through
  the reference loop `dronecoach.learning.qlearning.run_episode` on UAVPhysics-v0.
With --sweep also the full agreement sweep at all three altitudes, with and without wind.
With --paper the whole paper preset through the experiment runner on both backends (2 workers),
checking that every agent's per-episode steps, returns and collisions are identical.
With --levels, what each wind level does to single actions from an open cell (fresh rollouts).
With --calibrated, the physics backend under a wind level against its calibrated grid: a short
autonomous experiment on both (the same learner, `run_episode`), their summaries side by side
with Welch t and Kolmogorov-Smirnov tests, and the speed of the calibrated grid engine against
stepping the physics env, measured in the same run.

Run: .venv/bin/python benchmarks/bench_physics.py [--sweep] [--paper] [--scenario pillars]
     .venv/bin/python benchmarks/bench_physics.py --levels --no-table
     .venv/bin/python benchmarks/bench_physics.py --calibrated --wind gusty [--transitions F.npz]
"""

from __future__ import annotations

import argparse
import math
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
    from dronecoach.parallel.local import ProcessExecutor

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


SMALL_MAP = "S....\n..#..\n.....\n..#..\n....T\n"  # 5 x 5, two pillars: short episodes


def level_effects(rollouts: int = 400, seed: int = 7) -> None:
    """Per level, the share of each result of single actions from the open arena's (4, 4)."""
    from collections import Counter

    from dronecoach.physics.disturbance import LEVEL_NAMES, LEVELS

    table = build_table(load_scenario("open"))
    actions = (Action.FORWARD, Action.RIGHT, Action.TURN_RIGHT, Action.STOP, Action.UP)
    print(f"single actions from cell (4, 4) heading N, random altitude, {rollouts} rollouts each")
    for name in LEVEL_NAMES:
        level = LEVELS[name]
        ex = ActionFlyer(table.grid, disturbance=level)
        rng = np.random.default_rng(seed)
        for a in actions:
            want = table.pose(int(table.next_state[table.state_index(4, 4, 0), a]))
            kinds: Counter = Counter()
            t, steps = time.process_time(), 0
            for _ in range(rollouts):
                ex.place(4, 4, 0, int(rng.integers(3)), offset=level.start_offset(rng))
                if level.stochastic:
                    f = ex.execute(a, rng=rng)
                else:
                    f = ex.execute(a, tuple(float(v) for v in rng.normal(0, level.steady_force, 2)))
                steps += f.sim_steps
                dx, dy = f.cell[0] - want[0], f.cell[1] - want[1]
                if f.collided:
                    kind = "collision"
                elif (dx, dy) == (0, 0):
                    kind = "as intended" if f.heading == want[2] else "wrong heading"
                elif a in (Action.FORWARD, Action.RIGHT):
                    along = (0, 1) if a == Action.FORWARD else (1, 0)
                    ahead = dx * along[0] + dy * along[1]
                    side = abs(dx * along[1] - dy * along[0])
                    kind = {(-1, 0): "stall", (1, 0): "overshoot", (0, 1): "slip"}.get(
                        (ahead, side), "other"
                    )
                else:
                    kind = "drift 1 cell" if abs(dx) + abs(dy) == 1 else "other"
                kinds[kind] += 1
            ms = (time.process_time() - t) / rollouts * 1e3
            shares = ", ".join(f"{k} {v / rollouts:.1%}" for k, v in kinds.most_common())
            print(f"  {name:6s} {a.name.lower():10s} {ms:5.2f} ms, {steps / rollouts:4.0f} steps: "
                  f"{shares}")  # fmt: skip


class Recorder:
    """An env wrapper that keeps every (state, action, next state, outcome) it steps."""

    def __init__(self, env):
        from dronecoach.core.actions import OUTCOME_NAMES

        self.env, self.seen = env, []
        self.codes = {n: i for i, n in enumerate(OUTCOME_NAMES)}

    def __getattr__(self, name):  # spaces, table, ...: the wrapped env's
        return getattr(self.env, name)

    def reset(self, **kw):
        self.s, info = self.env.reset(**kw)
        return self.s, info

    def step(self, a):
        out = self.env.step(a)
        self.seen.append((self.s, int(a), out[0], self.codes[out[4]["outcome"]]))
        self.s = out[0]
        return out


def markov_check(f, seen) -> None:
    """The calibrated table's predictions against the transitions the physics really made."""
    from dronecoach.core.actions import OUTCOME_NAMES

    s, a, s2, oc = np.array(seen).T
    top = (f.next_state[s, a, 0] == s2) & (f.outcome[s, a, 0] == oc)
    p_top = f.prob[s, a, 0]
    z = (top.sum() - p_top.sum()) / math.sqrt((p_top * (1 - p_top)).sum())
    print(f"  Markov check on {len(s)} physics transitions: the calibrated most likely outcome "
          f"happened {top.mean():.3f} of the time, predicted {p_top.mean():.3f} (z = {z:+.1f})")  # fmt: skip
    match = (f.next_state[s, a] == s2[:, None]) & (f.outcome[s, a] == oc[:, None])
    p_seen = (f.prob[s, a] * match).sum(axis=1)
    print(f"    transitions the calibration never saw: {np.mean(p_seen == 0):.4f}")
    for k, name in enumerate(OUTCOME_NAMES):
        pk = (f.prob[s, a] * (f.outcome[s, a] == k)).sum(axis=1)
        n, e = int((oc == k).sum()), pk.sum()
        sd = math.sqrt(max((pk * (1 - pk)).sum(), 1e-9))
        print(f"    {name:9s} observed {n:6d}, predicted {e:8.1f} (z = {(n - e) / sd:+.1f})")


def _summary(name: str, returns: np.ndarray, steps: np.ndarray, max_steps: int) -> None:
    curve = returns.mean(axis=0)
    print(f"  {name:16s} mean return {returns.mean():7.1f}, std over agents "
          f"{returns.mean(axis=1).std(ddof=1):5.1f}, std of the mean curve {curve.std(ddof=1):5.1f}, "
          f"steps/episode {steps.mean():5.1f}, exit reached {np.mean(steps < max_steps):.1%}")  # fmt: skip


def calibrated_comparison(
    wind: str, transitions: str | None, rollouts: int, workers: int, agents: int,
    episodes: int, max_steps: int, markov_agents: int = 20,
) -> None:  # fmt: skip
    """Physics under `wind` against its calibrated grid on a 5 x 5 map.

    1. The same autonomous experiment through `run_experiment` on `backend = "physics"` with
       `[physics] wind` and on `backend = "grid"` with `[world] transitions`: summaries and
       two-sample tests of the per-agent means and of all episode returns.
    2. A Markov check: the calibrated table's predictions against the transitions the physics
       made in `markov_agents` agents' runs (reference loop, recorded).
    3. CPU per step of the grid engine on the calibrated table and of stepping the physics env.
    """
    import tempfile
    from pathlib import Path

    from scipy import stats

    from dronecoach.core.grid import GridMap
    from dronecoach.core.transition_file import read_distribution
    from dronecoach.core.transitions import with_distribution
    from dronecoach.experiment.config import parse_config
    from dronecoach.experiment.protocol import run_experiment
    from dronecoach.parallel import make_executor
    from dronecoach.physics.calibrate import calibrate

    tmp = Path(tempfile.mkdtemp())
    map_file = tmp / "small5.txt"
    map_file.write_text(SMALL_MAP)
    grid = GridMap.load(map_file)
    table = build_table(grid)
    if transitions is None:
        t = time.perf_counter()
        with make_executor(workers) as ex:
            cal = calibrate(grid, wind, rollouts, seed=0, executor=ex)
        transitions = str(tmp / f"small5_{wind}.npz")
        cal.save(transitions)
        print(f"  calibrated small5 {wind}: {rollouts} rollouts x {len(all_pairs(table))} pairs in "
              f"{time.perf_counter() - t:.0f} s wall ({workers} workers) -> {transitions}")  # fmt: skip
    f = read_distribution(transitions, table)
    print(f"  transition file: {f.source}, K = {f.prob.shape[2]}, mean top probability "
          f"{f.prob[:, :, 0][f.samples > 0].mean():.3f}")  # fmt: skip
    base = {"name": "calibrated-check", "scenarios": [str(map_file)], "agents": agents,
            "episodes": episodes, "max_steps": max_steps, "seed": 1,
            "conditions": [{"name": "autonomous"}]}  # fmt: skip
    configs = {
        "physics": parse_config({**base, "backend": "physics", "physics": {"wind": wind}}),
        "calibrated grid": parse_config(
            {**base, "backend": "grid", "world": {"transitions": transitions}}
        ),
    }
    summaries = {}
    for name, config in configs.items():
        t = time.perf_counter()
        with make_executor(workers) as ex:
            res = run_experiment(config, ex)
        returns = np.array([[e.env_return for e in a.episodes] for a in res.agents])
        steps = np.array([[e.steps for e in a.episodes] for a in res.agents])
        summaries[name] = (returns, steps)
        _summary(name, returns, steps, max_steps)
        print(f"  {'':16s} ({time.perf_counter() - t:.1f} s wall, {workers} workers)")
    (rp, sp), (rg, sg) = summaries["physics"], summaries["calibrated grid"]
    for what, x, y in (("return per agent", rp.mean(1), rg.mean(1)),
                       ("steps per agent", sp.mean(1), sg.mean(1)),
                       ("return per episode (all)", rp.ravel(), rg.ravel())):  # fmt: skip
        w, ks = stats.ttest_ind(x, y, equal_var=False), stats.ks_2samp(x, y)
        print(f"  {what:26s} Welch t p = {w.pvalue:.3f}, KS p = {ks.pvalue:.3f} "
              f"(physics {x.mean():.1f} vs grid {y.mean():.1f})")  # fmt: skip

    cfg = QLearningConfig()
    seen, physics_steps, t_cpu = [], 0, time.process_time()
    for agent in range(markov_agents):
        env = Recorder(UAVPhysicsEnv(table=table, wind=wind, max_steps=max_steps))
        env.reset(seed=20_000 + agent)
        rng, q = np.random.default_rng(agent), np.zeros((table.n_states, table.n_actions))
        physics_steps += sum(
            run_episode(env, q, rng, max_steps, cfg).steps for _ in range(episodes)
        )
        seen.extend(env.seen)
    physics_cpu = (time.process_time() - t_cpu) / physics_steps
    markov_check(f, seen)
    ctable = with_distribution(table, f.next_state, f.outcome, f.prob, f.source)
    run_agent(
        ctable, np.random.default_rng(0), 2, max_steps, cfg, world_rng=np.random.default_rng(1)
    )
    best = float("inf")
    for _ in range(5):  # best of 5: the machine is shared
        t_cpu, n = time.process_time(), 0
        for agent in range(agents):
            run = run_agent(ctable, np.random.default_rng(agent), episodes, max_steps, cfg,
                            world_rng=np.random.default_rng(50_000 + agent))  # fmt: skip
            n += sum(e.steps for e in run.episodes)
        best = min(best, (time.process_time() - t_cpu) / n)
    print(f"  speed: physics env {physics_cpu * 1e3:.2f} ms CPU/step, grid engine on the calibrated "
          f"table {best * 1e6:.2f} us/step: {physics_cpu / best:,.0f}x")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", help="default: open and pillars")
    parser.add_argument("--sweep", action="store_true", help="full agreement sweep too")
    parser.add_argument("--no-experiment", action="store_true")
    parser.add_argument("--paper", action="store_true", help="paper preset on both backends")
    parser.add_argument("--no-table", action="store_true", help="skip the per-scenario figures")
    parser.add_argument("--levels", action="store_true", help="what each wind level does")
    parser.add_argument("--calibrated", action="store_true", help="physics vs calibrated grid")
    parser.add_argument("--wind", default="gusty", help="level for --calibrated")
    parser.add_argument("--transitions", help="calibrated file of the 5x5 map (else made now)")
    parser.add_argument("--rollouts", type=int, default=150, help="calibration rollouts")
    parser.add_argument("--workers", type=int, default=2, help="calibration workers")
    parser.add_argument("--agents", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=200)
    args = parser.parse_args()
    print(f"mujoco {mujoco.__version__}")
    if args.levels:
        level_effects()
    if args.calibrated:
        print(f"physics ({args.wind}) against its calibrated grid, 5x5 map, autonomous agents:")
        calibrated_comparison(
            args.wind, args.transitions, args.rollouts, args.workers, args.agents,
            args.episodes, args.max_steps,
        )  # fmt: skip
    for scenario in [] if args.no_table else args.scenario or ["open", "pillars"]:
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
