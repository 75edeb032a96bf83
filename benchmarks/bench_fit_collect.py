"""How `fit`'s scoring (`fit.runner.collect`) and a sweep's run table (`sweep.report.run_rows`)
grow with the runs: time and peak memory.

    python benchmarks/bench_fit_collect.py [--settings 6,12,24,48]

`examples/fit_paper.toml` expands to 192 settings x 160 runs (30,720 runs). Training all of
them takes long; scoring them is what this measures: a store is filled with the first N
settings' runs, each run's episodes being a real agent's (the paper preset trained once here,
agent r of the same scenario and condition for replicate r), and `collect` scores them. It
prints seconds (a run without tracemalloc) and peak traced memory (a second run under
tracemalloc: Python and NumPy allocations) per size
and per run; flat per-run columns mean linear growth, and the peak should not grow with the
runs at all beyond the settings' kept statistics. Then the sweep's bookkeeping on the same
store: `run_rows` (runs.csv's rows and every episode row, what `dronecoach sweep` writes). Point PYTHONPATH at another checkout's src/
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


def measured(fn):
    """(seconds, result, peak traced bytes): timed once without tracemalloc (it slows the
    allocations), then run again under it for the peak."""
    t0 = time.perf_counter()
    result = fn()
    seconds = time.perf_counter() - t0
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return seconds, result, peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default="6,12,24,48", help="settings per size, comma-separated")
    args = ap.parse_args()
    from dronecoach.experiment.config import load_config
    from dronecoach.experiment.protocol import run_experiment
    from dronecoach.fit.runner import collect, load_fit
    from dronecoach.sweep.report import run_rows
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
    cols = f"{'seconds':>8} {'ms/run':>7} {'peak MB':>8} {'KB/run':>7}"
    print(f"{'settings':>8} {'runs':>7} | collect: {cols} | run_rows: {cols}")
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
            dt, settings, peak = measured(lambda sub=sub, store=store: collect(sub, store, spec))
            dt_rows, rows, peak_rows = measured(
                lambda sub=sub, store=store: run_rows(sub, store, [])
            )
            assert len(rows) == len(runs) and all(r["status"] == "ok" for r in rows)
            del rows
        assert len(settings) == n, (len(settings), n)
        k = len(runs)
        print(
            f"{n:>8} {k:>7,} | {'':>8} {dt:>8.2f} {1e3 * dt / k:>7.2f} {peak / 2**20:>8.1f} "
            f"{peak / 1024 / k:>7.1f} | {'':>9} {dt_rows:>8.2f} {1e3 * dt_rows / k:>7.2f} "
            f"{peak_rows / 2**20:>8.1f} {peak_rows / 1024 / k:>7.1f}",
            flush=True,
        )
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
