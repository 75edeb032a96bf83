"""How `fit`'s scoring (`fit.runner.collect`) grows with the runs: time and peak memory.

    python benchmarks/bench_fit_collect.py [--settings 6,12,24,48]

`examples/fit_paper.toml` expands to 192 settings x 160 runs (30,720 runs). Training all of
them takes long; scoring them is what this measures: a store is filled with the first N
settings' runs, each run's episodes being a real agent's (the paper preset trained once here,
agent r of the same scenario and condition for replicate r), and `collect` scores them. It
prints seconds and peak traced memory (tracemalloc: Python and NumPy allocations) per size
and per run; flat per-run columns mean linear growth, and the peak should not grow with the
runs at all beyond the settings' kept statistics. Point PYTHONPATH at another checkout's src/
to measure that code the same way.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default="6,12,24,48", help="settings per size, comma-separated")
    args = ap.parse_args()
    from dronecoach.experiment.config import load_config
    from dronecoach.experiment.protocol import run_experiment
    from dronecoach.fit.runner import collect, load_fit
    from dronecoach.sweep.spec import axis_value_label
    from dronecoach.sweep.store import RunOutcome, Store, encode_episodes

    spec, plan = load_fit(ROOT / "examples" / "fit_paper.toml")
    paper = run_experiment(load_config("paper"))
    real = {(a.scenario, a.condition, a.agent): encode_episodes(a.episodes) for a in paper.agents}
    per_setting = len(plan.runs) // len({r.cell for r in plan.runs}) * 8  # 8 cells a setting
    print(
        f"fit_paper: {len(plan.runs):,} runs, {per_setting} runs per setting; "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    print(f"{'settings':>8} {'runs':>7} {'seconds':>8} {'ms/run':>7} {'peak MB':>8} {'KB/run':>7}")
    for n in (int(x) for x in args.settings.split(",")):
        runs = plan.runs[: n * per_setting]
        sub = dataclasses.replace(plan, runs=runs)
        with (
            tempfile.TemporaryDirectory(prefix="bench_fit_") as tmp,
            Store(Path(tmp) / "store.sqlite") as store,
        ):
            outcomes = []
            for r in runs:
                cell = dict(r.cell)
                label = axis_value_label("scenario", cell["scenario"])
                key = (label, cell["condition"], r.replicate % 20)
                outcomes.append(RunOutcome(r.key, real[key]))
            store.put(outcomes)
            del outcomes
            tracemalloc.start()
            t0 = time.perf_counter()
            settings = collect(sub, store, spec)
            dt = time.perf_counter() - t0
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
        assert len(settings) == n, (len(settings), n)
        print(
            f"{n:>8} {len(runs):>7,} {dt:>8.2f} {1e3 * dt / len(runs):>7.2f} "
            f"{peak / 2**20:>8.1f} {peak / 1024 / len(runs):>7.1f}",
            flush=True,
        )
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
