"""The issue's DQN goal, measured: Double DQN alone on UAVFlight-v0, N seeds, a budget in env
steps; greedy success of the kept network on held-out test seeds.

Each seed trains `--steps` env steps (dqn.train), with greedy evaluations of `--eval-episodes`
episodes every `--eval-every` steps on seeds 10000+ (the learning curve, and with --keep-best
the choice of the network kept); the kept network then flies `--test-episodes` episodes from
seeds 50000+ (dqn.TEST_SEED: never trained on, never used to choose). One JSON line per seed
on stdout (and appended to --out): the config overrides, the curve, the test, steps and wall s.

    .venv/bin/python benchmarks/bench_dqn_goal.py --scenario open --seeds 0 1 2 \
        --steps 30000 --keep-best --set tau=0.005 target_network_frequency=1

`--set KEY=VALUE` overrides a field of dqn.Config (ints, floats, None). The goal: >= 90 %
(open) and >= 80 % (pillars) within 15 min of training on 2 cores; the budget is given in env
steps (docs/deep.md: training throughput) so that a loaded machine does not change it.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import sys
import time


def parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        out[key] = ast.literal_eval(value)
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="open")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--eval-every", type=int, default=2_500)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--test-episodes", type=int, default=20)
    p.add_argument("--keep-best", action="store_true")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument(
        "--train-env", nargs="*", default=[], metavar="KEY=VALUE",
        help="UAVFlightEnv options of the training env only (terminate_on_collision=False)",
    )  # fmt: skip
    p.add_argument("--out", help="append the JSON lines to this file")
    a = p.parse_args()

    from dronecoach.core.transitions import build_table
    from dronecoach.deep import dqn
    from dronecoach.deep.config import grid_of
    from dronecoach.envs.uav_flight import UAVFlightEnv

    overrides, train_env = parse_set(a.set), parse_set(a.train_env)
    for seed in a.seeds:

        def env(**options):
            return UAVFlightEnv(table=build_table(grid_of(a.scenario)), **options)

        cfg = dqn.Config(total_steps=a.steps, seed=seed, **overrides)
        t = time.perf_counter()
        res = dqn.train(
            env(**train_env),
            cfg,
            eval_env=env(),
            eval_every=a.eval_every,
            eval_episodes=a.eval_episodes,
            keep_best=a.keep_best,
            test_episodes=a.test_episodes,
        )
        line = {
            "scenario": a.scenario,
            "seed": seed,
            "set": overrides,
            "train_env": train_env,
            "keep_best": a.keep_best,
            "steps": res.env_steps,
            "wall_s": round(time.perf_counter() - t, 1),
            "load": round(os.getloadavg()[0], 2),
            "curve": [ev["success"] for ev in res.evaluations],
            "best_at": res.best_at,
            "test": res.test,
            "reached_last_50": sum(e["reached"] for e in res.episodes[-50:]),
        }
        text = json.dumps(line)
        print(text, flush=True)
        if a.out:
            with open(a.out, "a") as f:
                f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
