"""Throughput of each executor on a sweep of >= 1,000 grid runs, and overhead per run vs serial.

    python benchmarks/bench_sweep.py [--workers 2] [--seeds 20] [--executors serial,process,ray]

Each executor runs the same sweep into a fresh folder (so nothing is skipped); the clock covers
planning, shipping, running and storing every run, not executor start-up (Ray's start is
reported separately) nor the report. All executors' runs.csv must be identical. Overhead per
run = (wall x workers - serial wall) / runs: the worker time each run costs beyond the serial
cost, assuming perfect parallel speed-up (on a loaded machine it also counts CPU contention).
"Not running" = (wall x workers - time workers spent inside runs) / runs: the time per run the
workers were not training (shipping, storing, scheduling, imbalance), whatever the load.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from dronecoach.parallel import make_executor
from dronecoach.sweep.runner import run_sweep
from dronecoach.sweep.spec import parse_sweep


def bench_plan(seeds: int):
    """2 scenarios x 5 L_a x 5 L_rho x seeds (default 20: 1,000 runs) + 2 trainer pools of 20."""
    return parse_sweep(
        {
            "name": "bench",
            "seeds": seeds,
            "trainer_pool": 20,
            "base": "paper",
            "axes": {
                "scenario": ["open", "pillars"],
                "policy_shaping": {"start": 0.0, "stop": 0.4, "step": 0.1},
                "reward_shaping": {"start": 0.0, "stop": 0.4, "step": 0.1},
            },
        },
        source="bench",
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--executors", default="serial,process,ray")
    ap.add_argument("--chunk-size", type=int, default=None, help="default: the runner's choice")
    args = ap.parse_args()
    plan = bench_plan(args.seeds)
    n = len({r.key for r in plan.runs}) + sum(len(p.members) for p in plan.pools.values())
    print(
        f"sweep: {len(plan.runs)} runs ({n} distinct incl. trainer pools), workers={args.workers}"
    )

    with tempfile.TemporaryDirectory() as tmp:
        # Warm-up: Numba compilation / cache load in this process, outside the clock.
        run_sweep(bench_plan(1), Path(tmp) / "warm", make_executor(1), progress=False, plots=False)
        results: dict[str, tuple[float, float, int]] = {}
        runs_csv: dict[str, str] = {}
        for kind in args.executors.split(","):
            t0 = time.perf_counter()
            try:
                executor = make_executor(1 if kind == "serial" else args.workers, kind)
            except Exception as exc:  # Ray missing: say so, bench the rest
                print(f"{kind}: skipped ({exc})")
                continue
            start = time.perf_counter() - t0
            with executor:
                if kind != "serial":  # start the workers (and their Numba load) off the clock
                    run_sweep(
                        bench_plan(1),
                        Path(tmp) / f"warm-{kind}",
                        executor,
                        progress=False,
                        plots=False,
                    )
                out = Path(tmp) / kind
                busy: list[float] = []
                summary = run_sweep(
                    plan,
                    out,
                    executor,
                    progress=False,
                    chunk=args.chunk_size,
                    plots=False,
                    on_chunk=lambda outcomes, busy=busy: busy.extend(
                        o.wall_seconds for o in outcomes
                    ),
                )
            results[kind] = (summary.run_seconds, start, executor.workers, sum(busy))
            runs_csv[kind] = (out / "runs.csv").read_text()

    if len(set(runs_csv.values())) > 1:
        raise SystemExit("executors disagree on runs.csv: this is a bug")
    base = results.get("serial")
    print(
        f"{'executor':<9} {'workers':>7} {'start s':>8} {'wall s':>7} {'runs/s':>8} "
        f"{'x serial':>9} {'overhead ms/run':>16} {'cost/run vs serial':>19} {'not running ms/run':>19}"
    )
    for kind, (wall, start, workers, busy) in results.items():
        line = f"{kind:<9} {workers:>7} {start:>8.2f} {wall:>7.2f} {n / wall:>8.0f}"
        if base:
            speedup = base[0] / wall
            overhead = (wall * workers - base[0]) / n * 1000
            cost = wall * workers / base[0]
            line += f" {speedup:>9.2f} {overhead:>16.3f} {cost:>19.2f}"
        line += f" {(wall * workers - busy) / n * 1000:>19.3f}"
        print(line)
    print("identical runs.csv across executors: yes")


if __name__ == "__main__":
    main()
