"""Benchmark of UAVFlight-v0 (issue 19): control steps per second against the MuJoCo floor.

Prints, per scenario, in one process on one core:
- the floor: bare `mj_step` of the env's own model, the physics steps of one control step
  (ctrl held at hover thrust, from a hover), in control steps per second;
- UAVFlight-v0: `env.step` of uniformly random discrete commands (resets included, not timed
  apart), in control steps per second, and its ratio to the floor measured in the same run;
- with --agents, the training throughput (env steps per second) of each deep agent on this
  machine's cores (torch's threads as set by `--threads`).

Run: .venv/bin/python benchmarks/bench_flight.py [--steps 3000] [--scenario open pillars]
     .venv/bin/python benchmarks/bench_flight.py --agents --threads 2
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from dronecoach.envs.uav_flight import UAVFlightEnv


def floor(env: UAVFlightEnv, control_steps: int) -> float:
    """Control steps per second of bare mj_step (the physics of one control step)."""
    m, d = env.model, env.data
    env.reset(seed=0)
    saved = (d.qpos.copy(), d.qvel.copy(), d.act.copy())
    d.ctrl[:] = env.hover
    elapsed = 0.0
    done = 0
    while done < control_steps:
        batch = min(25, control_steps - done)  # 5 s of hover, then back to the start
        d.qpos[:], d.qvel[:], d.act[:] = saved
        d.time = 0.0
        mujoco.mj_forward(m, d)
        t = time.perf_counter()
        for _ in range(batch * env.substeps):
            mujoco.mj_step(m, d)
        elapsed += time.perf_counter() - t
        done += batch
    return control_steps / elapsed


def env_rate(env: UAVFlightEnv, control_steps: int, seed: int = 0) -> float:
    """Control steps per second of env.step under random discrete commands."""
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 9, size=control_steps)
    env.reset(seed=seed)
    t = time.perf_counter()
    for a in actions:
        _obs, _r, term, trunc, _info = env.step(int(a))
        if term or trunc:
            env.reset()
    return control_steps / (time.perf_counter() - t)


def agents(threads: int, seconds: float) -> None:
    from dronecoach.deep import dqn, sac

    for name, module, mode in (("dqn", dqn, "discrete"), ("sac", sac, "continuous")):
        cfg = module.Config(threads=threads, learning_starts=200)
        env = UAVFlightEnv("open", action_mode=mode)
        n, wall = module.throughput(env, cfg, seconds)
        print(
            f"{name}: {n / wall:8.0f} env steps/s training ({n} steps in {wall:.1f} s, "
            f"{threads} torch threads, one update every {cfg.train_frequency} steps)"
        )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=3000, help="control steps per measurement")
    p.add_argument("--scenario", nargs="+", default=["open", "pillars"])
    p.add_argument("--repeats", type=int, default=5, help="floor/env pairs measured")
    p.add_argument("--agents", action="store_true", help="also the agents' training speed")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seconds", type=float, default=20.0, help="per agent, with --agents")
    a = p.parse_args()
    for scenario in a.scenario:
        env = UAVFlightEnv(scenario)
        env_rate(env, 50)  # compile
        # Floor and env back to back in each repeat (a shared machine's load changes between
        # repeats): the best of each, and the median of the paired ratios.
        pairs = [(floor(env, a.steps), env_rate(env, a.steps)) for _ in range(a.repeats)]
        fl, rate = max(p[0] for p in pairs), max(p[1] for p in pairs)
        paired = float(np.median([r / f for f, r in pairs]))
        print(
            f"{scenario:8s} physics {env.physics_step * 1e3:g} ms x {env.substeps} per control "
            f"step: floor {fl:7.0f} control steps/s, UAVFlight-v0 {rate:7.0f} control "
            f"steps/s, ratio {rate / fl:.2f} of the bests, {paired:.2f} median of "
            f"{a.repeats} back-to-back pairs of {a.steps} steps"
        )
    if a.agents:
        agents(a.threads, a.seconds)


if __name__ == "__main__":
    main()
