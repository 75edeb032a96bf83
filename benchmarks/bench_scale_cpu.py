"""Where a large `dronecoach run` spends its CPU: seconds per process and per phase.

    python benchmarks/bench_scale_cpu.py [--agents 2000] [--workers 2]

Runs the paper preset with `agents` per condition (2,000: 16,000 agents, the scale goal's
size) as `dronecoach run ... --quiet --workers N` in a fresh subprocess and folder, with the
phases timed in CPU seconds (`time.thread_time` of the thread doing them; a forked worker
inherits the timers and writes its totals after each item). CPU seconds are far less
disturbed by other processes than wall time, and their sum bounds the wall time from below:
on 2 cores a 15 s run has at most 30 CPU-seconds.

Workers: kernel (the compiled episodes, with Numba's dispatch; a batch's one call), set-up (the rest of
`run_tasks`: seeds, a condition's shared arrays, results), formatting (journal lines and
rows, `pack_batch`), chunk other (choosing the batch's best pool agent, dropping
Q-tables), statistics (the bootstrap of the cells), rest (start, pickling, waiting).
The figure process is the children's CPU less the workers'. The run process: imports, the
report (report.md and summary.csv's statistics, less the cells), and the rest.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = r"""
import json, os, resource, sys, time
from pathlib import Path
prof, argv = Path(sys.argv[1]), sys.argv[2:]
c_start = time.process_time()
from dronecoach.cli import main
import dronecoach.experiment.protocol as protocol
import dronecoach.experiment.tasks as tasks
import dronecoach.experiment.run_folder as run_folder
import dronecoach.experiment.report as report
import dronecoach.experiment.results as results
import dronecoach.experiment.readings as readings
import dronecoach.learning.kernel as kernel
from dronecoach.experiment.run_folder import RunFolder

acc = {}
os.register_at_fork(after_in_child=acc.clear)  # a worker counts from its start

def timed(name, fn, save=False):
    def wrapper(*a, **k):
        c0 = time.thread_time()
        try:
            return fn(*a, **k)
        finally:
            acc[name] = acc.get(name, 0.0) + time.thread_time() - c0
            if save:  # a worker's totals so far (it may be killed, not exit)
                ru = resource.getrusage(resource.RUSAGE_SELF)
                acc["process"] = ru.ru_utime + ru.ru_stime
                (prof / f"w{os.getpid()}.json").write_text(json.dumps(acc))
    # picklable by name: the pool pickles what it sends (forked workers have these globals)
    wrapper.__name__ = wrapper.__qualname__ = f"timed_{name}"
    globals()[wrapper.__name__] = wrapper
    return wrapper

kernel.run_episodes = timed("kernel", kernel.run_episodes)
if hasattr(kernel, "run_batch"):  # a condition's agents of a chunk in one compiled call
    kernel.run_batch = timed("kernel", kernel.run_batch)
protocol.run_tasks = timed("run_tasks", protocol.run_tasks)
run_folder.pack_batch = timed("formatting", run_folder.pack_batch)
protocol._run_chunk = timed("chunk", protocol._run_chunk, save=True)
readings.cell_statistics_of = timed("statistics", readings.cell_statistics_of, save=True)
if hasattr(results, "cell_work"):  # a cell's readings and IQM interval, on a worker
    results.cell_work = timed("statistics", results.cell_work, save=True)
report.write_report = timed("report", report.write_report)
results.write_results = timed("write_results", results.write_results)
RunFolder.record_batch = timed("record_batch", RunFolder.record_batch)
RunFolder.finish_episodes = timed("finish_episodes", RunFolder.finish_episodes)
imports = time.process_time() - c_start
acc.clear()
code = main(argv)
me = resource.getrusage(resource.RUSAGE_SELF)
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
workers = [json.loads(p.read_text()) for p in prof.glob("w*.json")]
print("CPU " + json.dumps({
    "code": code, "imports": imports, "main": acc, "workers": workers,
    "run_process": me.ru_utime + me.ru_stime, "children": kids.ru_utime + kids.ru_stime,
}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=2000, help="agents per condition")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from importlib.resources import files

    text = (files("dronecoach.presets") / "paper.toml").read_text()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_scale_cpu_") as tmp:
        Path(f"{tmp}/prof").mkdir()
        exp = Path(tmp) / "scale.toml"
        exp.write_text(text.replace("\nagents = 20\n", f"\nagents = {args.agents}\n"))
        argv = ["run", str(exp), "--out", f"{tmp}/run", "--quiet", "--workers", str(args.workers)]
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-c", CHILD, f"{tmp}/prof", *argv],
            capture_output=True,
            text=True,
            check=False,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        wall = time.perf_counter() - t0
    line = next((x for x in proc.stdout.splitlines() if x.startswith("CPU ")), None)
    if proc.returncode != 0 or line is None:
        raise SystemExit(f"the run failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    m = json.loads(line[4:])
    ws = m["workers"]

    def w(key: str) -> float:
        return sum(x.get(key, 0.0) for x in ws)

    kernel, run_tasks, fmt, chunk, stats = (
        w(k) for k in ("kernel", "run_tasks", "formatting", "chunk", "statistics")
    )
    worker_total = w("process")
    figure = m["children"] - worker_total
    main_ = m["main"]
    report = main_.get("report", 0.0)
    rows = [
        ("workers: kernel (compiled episodes + dispatch)", kernel),
        ("workers: set-up (run_tasks less the kernel)", run_tasks - kernel),
        ("workers: journal lines and rows (pack_batch)", fmt),
        ("workers: chunk other (best pool agent, Q-tables)", chunk - run_tasks - fmt),
        ("workers: statistics (bootstrap of the cells, IQM)", stats),
        ("workers: rest (start, pickling, waiting)", worker_total - chunk - stats),
        ("figure process (matplotlib, the figures)", figure),
        ("run process: imports", m["imports"]),
        ("run process: report (report.md, summary)", report),
        (
            "run process: journal writes, episodes.csv order",
            main_.get("record_batch", 0.0) + main_.get("finish_episodes", 0.0),
        ),
        (
            "run process: rest (folder, trainer choice, waiting, tables)",
            m["run_process"] - m["imports"] - report - main_.get("record_batch", 0.0)
            - main_.get("finish_episodes", 0.0),
        ),
    ]  # fmt: skip
    total = m["run_process"] + m["children"]
    print(
        f"paper protocol, {8 * args.agents:,} agents, --workers {args.workers}, "
        f"{os.cpu_count()} CPUs; load average {load0:.1f} at start, {os.getloadavg()[0]:.1f} "
        f"at the end; wall {wall:.1f} s"
    )
    print(f"{'phase':58} {'CPU s':>7} {'share':>6} {'us/agent':>9}")
    for name, sec in rows:
        print(
            f"{name:58} {sec:7.2f} {100 * sec / total:5.0f}% {1e6 * sec / (8 * args.agents):9.0f}"
        )
    print(
        f"{'all processes':58} {total:7.2f}   100% "
        f"(run process {m['run_process']:.1f}, workers {worker_total:.1f}, figures {figure:.1f})"
    )


if __name__ == "__main__":
    main()
