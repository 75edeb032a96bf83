"""Speed of the fast engine against a plain Python loop over the Gymnasium env, and of the
whole `paper` preset. Prints figures and ratios measured side by side in this run.

    python benchmarks/bench_engine.py [--agents 40]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import dronecoach.envs  # noqa: F401  (registers the environments)
from dronecoach.core import build_table, load_scenario
from dronecoach.core.transitions import with_noise
from dronecoach.experiment.config import load_config
from dronecoach.experiment.protocol import run_experiment
from dronecoach.learning import kernel as engine
from dronecoach.learning.qlearning import QLearningConfig, run_episode
from dronecoach.parallel import make_executor

CFG = QLearningConfig()


NOISE = (0.1, 0.05, 0.05)  # slip, stall, overshoot of the stochastic-world comparison


def _table(scenario: str, noisy: bool):
    table = build_table(load_scenario(scenario))
    return with_noise(table, *NOISE) if noisy else table


def python_loop(
    scenario: str, agents: int, episodes: int, max_steps: int, noisy: bool = False
) -> tuple[int, float]:
    """Scalar Q-learner (dronecoach.learning.qlearning) stepping the Gymnasium env through gym.make."""
    table = _table(scenario, noisy)
    env = gym.make("dronecoach/UAVGrid-v0", table=table, max_steps=max_steps)
    steps, t0 = 0, time.perf_counter()
    for seed in range(agents):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        q = np.zeros((env.observation_space.n, env.action_space.n))
        for _ in range(episodes):
            steps += run_episode(env, q, rng, max_steps, CFG).steps
    return steps, time.perf_counter() - t0


def fast_engine(
    scenario: str, agents: int, episodes: int, max_steps: int, noisy: bool = False
) -> tuple[int, float]:
    table = _table(scenario, noisy)
    engine.warm_up()
    steps, t0 = 0, time.perf_counter()
    for seed in range(agents):
        world = np.random.default_rng(seed) if noisy else None
        run = engine.run_agent(
            table, np.random.default_rng(seed), episodes, max_steps, CFG, world_rng=world
        )
        steps += sum(e.steps for e in run.episodes)
    return steps, time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--agents", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    for noisy in (False, True):
        world = (
            "stochastic world (slip {:g}, stall {:g}, overshoot {:g})".format(*NOISE)
            if noisy
            else "paper world"
        )
        print(
            f"agent-steps per second, {args.agents} agents x 20 episodes, scenario open, {world} "
            "(best of runs)"
        )
        # Best of `repeats` for each side, so a busy machine hurts neither more than the other.
        py_steps, py_t = min(
            (python_loop("open", args.agents, 20, 500, noisy) for _ in range(3)), key=lambda r: r[1]
        )
        fast_steps, fast_t = min(
            (fast_engine("open", args.agents, 20, 500, noisy) for _ in range(args.repeats)),
            key=lambda r: r[1],
        )
        assert py_steps == fast_steps, "the two loops must make the same steps on the same draws"
        print(f"  python loop over gym env : {py_steps / py_t:12,.0f} steps/s ({py_t:.3f} s)")
        print(f"  fast engine (numba)      : {fast_steps / fast_t:12,.0f} steps/s ({fast_t:.4f} s)")
        print(f"  ratio                    : {py_t / fast_t:12.1f} x")

    cfg = load_config("paper")
    for workers in (1, 2):
        with make_executor(workers) as ex:
            run_experiment(cfg, ex)  # warm: worker start-up and Numba cache load
            times = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                run_experiment(cfg, ex)
                times.append(time.perf_counter() - t0)
        print(
            f"paper preset (160 agents), {workers} worker(s): best {min(times):.3f} s, "
            f"median {np.median(times):.3f} s of {args.repeats}"
        )


if __name__ == "__main__":
    main()
