"""How `dronecoach run` grows with the agents: wall time by phase and peak memory per size.

    python benchmarks/bench_scale.py [--quick] [--workers 2] [--sizes 160,1600,16000,160000]

Each size runs the paper's protocol (2 scenarios x 4 conditions x 20 episodes, the paper
preset with `agents` = size / 8) as `dronecoach run ... --quiet` in a fresh subprocess and a
fresh folder, so every size pays its own imports and its own peak memory. The subprocess times
its phases: learning (the protocol's training, less the journal's writes), journaling
(agents.jsonl + episodes.csv as agents finish, and putting episodes.csv in order at the end),
statistics (the readings' bootstrap of every cell; with workers, the report's wait for
them, as they run beside it), report (report.md, figures, summary.csv,
trainers, less the statistics inside it), other (start-up, imports, the folder's checks,
the figure process's wait). Memory: the peak resident set of the run's own process (max RSS,
`getrusage`) and of its largest child (a worker or the figure process). CPU: user + sys of the
process and of its children ("CPU s", split "run/kids": the run process / the workers and the
figure process), and the run's own process's CPU seconds per phase (what the per-agent
columns divide), which a loaded machine disturbs less than wall time. On 2 cores a 15 s run
has at most 30 CPU-seconds: the goals table shows that budget beside the wall time.
`--quick` leaves out 160,000 agents. "per agent" columns show how each phase grows: flat
means linear in the agents.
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
import json, resource, sys, time
from contextlib import contextmanager
t_start = time.perf_counter()
from dronecoach.cli import main
import dronecoach.experiment.protocol as protocol
import dronecoach.experiment.report as report
import dronecoach.experiment.results as results
from dronecoach.experiment.run_folder import RunFolder
import dronecoach.cli.run as cli_run

spent = {"learning": 0.0, "journaling": 0.0, "statistics": 0.0, "report": 0.0}
cpu = dict(spent)  # this process's CPU seconds per phase
inside = {"journaling": [0.0, 0.0], "statistics": [0.0, 0.0]}

def timed(phase, fn, nested=None):
    def wrapper(*a, **k):
        t0, c0 = time.perf_counter(), time.process_time()
        before = list(inside[nested]) if nested else [0.0, 0.0]
        try:
            return fn(*a, **k)
        finally:
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            if nested:  # the nested phase counts for itself
                dt -= inside[nested][0] - before[0]
                dc -= inside[nested][1] - before[1]
            spent[phase] += dt
            cpu[phase] += dc
            if phase in inside:
                inside[phase][0] += dt
                inside[phase][1] += dc
    return wrapper

worker_format = [0.0]  # seconds the workers spent formatting journal lines and rows
_record_batch = RunFolder.record_batch
def record_batch(self, agents, phase="main"):
    worker_format[0] += getattr(agents, "seconds", 0.0)
    return _record_batch(self, agents, phase)
RunFolder.record_batch = timed("journaling", record_batch)
RunFolder.finish_episodes = timed("journaling", RunFolder.finish_episodes)
results.statistics_by_cell = timed("statistics", results.statistics_by_cell)
# With workers the cells are bootstrapped there while the report draws and tabulates: what
# counts is the wait for them (`_collect`), the part of the bootstrap the report cannot hide.
if hasattr(results.ExperimentResult, "_collect"):
    results.ExperimentResult._collect = timed("statistics", results.ExperimentResult._collect)
protocol.run_experiment = timed("learning", protocol.run_experiment, "journaling")
report.write_report = timed("report", report.write_report, "statistics")
results.write_results = timed("report", results.write_results, "statistics")
code = main(sys.argv[1:])
wall = time.perf_counter() - t_start
me = resource.getrusage(resource.RUSAGE_SELF)
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
print("BENCH " + json.dumps({
    "code": code, "wall": wall, "phases": spent, "phase_cpu": cpu,
    "worker_format": worker_format[0],
    "rss_mb": me.ru_maxrss / 1024, "child_rss_mb": kids.ru_maxrss / 1024,
    "cpu": me.ru_utime + me.ru_stime, "child_cpu": kids.ru_utime + kids.ru_stime,
}))
"""

PHASES = ("learning", "journaling", "statistics", "report")


def fsync_probe(journal: Path, target: Path, most: int = 2000, batch: int = 500) -> dict:
    """What keeping agents costs on this disk: a run's real journal lines appended again one
    fsync per agent (what a naive "fsync each agent" costs) against one write and one fsync
    per batch of `batch` agents (what the run folder does), and with no fsync at all."""
    lines = journal.read_text().splitlines(keepends=True)[:most]
    out = {}
    for name, size, sync in (
        ("no fsync", 1, False),
        ("per agent", 1, True),
        ("per batch", batch, True),
    ):
        target.unlink(missing_ok=True)
        with target.open("a") as f:
            t0 = time.perf_counter()
            for i in range(0, len(lines), size):
                f.write("".join(lines[i : i + size]))
                f.flush()
                if sync:
                    os.fsync(f.fileno())
            out[name] = 1e6 * (time.perf_counter() - t0) / len(lines)
    out["lines"] = len(lines)
    out["bytes_per_line"] = sum(map(len, lines)) / max(1, len(lines))
    return out


def experiment(path: Path, agents: int) -> Path:
    from importlib.resources import files

    text = (files("dronecoach.presets") / "paper.toml").read_text()
    assert "\nagents = 20\n" in text
    path.write_text(text.replace("\nagents = 20\n", f"\nagents = {agents}\n"))
    return path


def measure(total: int, workers: int, tmp: Path) -> dict:
    exp = experiment(tmp / f"scale{total}.toml", total // 8)
    out = tmp / f"run{total}"
    argv = ["run", str(exp), "--out", str(out), "--quiet", "--workers", str(workers)]
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, *argv], capture_output=True, text=True, check=False
    )
    outer = time.perf_counter() - t0
    line = next((x for x in proc.stdout.splitlines() if x.startswith("BENCH ")), None)
    if proc.returncode != 0 or line is None:
        raise SystemExit(f"{total} agents failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    m = json.loads(line[6:])
    m["outer_wall"] = outer
    m["total"] = total
    m["journal_mb"] = (out / "agents.jsonl").stat().st_size / 2**20
    m["episodes_mb"] = (out / "episodes.csv").stat().st_size / 2**20
    return m


def print_goals(rows: list[dict], workers: int) -> None:
    """Issue 20's goals beside what this run measured (peak: the run's own process)."""
    by = {m["total"]: m for m in rows}
    print("\nissue 20 goals | goal | measured | met")
    if 16_000 in by:
        m = by[16_000]
        span = 100 * m["phases"]["learning"] / m["wall"]
        # The goal's reading: the workers' journal text is bookkeeping, not learning (its
        # worker seconds spread over the workers, which format it between chunks).
        bare = m["phases"]["learning"] - m.get("worker_format", 0.0) / max(1, workers)
        share = 100 * bare / m["wall"]
        for what, goal, got, ok in (
            ("16,000 agents, wall", "<= 15 s", f"{m['wall']:.1f} s", m["wall"] <= 15),
            (
                "16,000 agents, learning share (the training span less the workers' journal text)",
                ">= 60 %",
                f"{share:.0f} %",
                share >= 60,
            ),
            (
                "16,000 agents, CPU-seconds (all processes; 2 cores give 30 in 15 s)",
                "<= 30 s",
                f"{m['cpu'] + m['child_cpu']:.1f} s (run process {m['cpu']:.1f}, workers and "
                f"figure process {m['child_cpu']:.1f})",
                m["cpu"] + m["child_cpu"] <= 30,
            ),
            (
                "16,000 agents, peak memory",
                "<= 600 MB",
                f"{m['rss_mb']:.0f} MB",
                m["rss_mb"] <= 600,
            ),
        ):
            print(f"{what} | {goal} | {got} | {'yes' if ok else 'no'}")
        print(
            f"16,000 agents, the whole training span (journal text included) | - | {span:.0f} % | -"
        )
        if (
            160 in by
        ):  # what a run costs whatever its size: the paper preset's wall less its learning
            small = by[160]
            fixed = small["wall"] - small["phases"]["learning"]
            print(
                f"16,000 agents, the most learning share a run could have here if journal, "
                f"statistics and report cost nothing (learning {bare:.1f} s beside the 160-agent "
                f"run's {fixed:.1f} s of fixed cost) | - | {100 * bare / (bare + fixed):.0f} % | -"
            )
    if 160_000 in by:
        m = by[160_000]
        ok = m["code"] == 0 and m["rss_mb"] <= 2048
        print(
            f"160,000 agents | completes, peak <= 2 GB | exit {m['code']}, {m['rss_mb']:.0f} MB "
            f"({m['wall']:.0f} s) | {'yes' if ok else 'no'}"
        )
    else:
        print("160,000 agents | completes, peak <= 2 GB | not run (--quick) | -")
    print("paper preset summary.csv, episodes.csv | byte-identical | scripts/identity_check.py | -")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="leave out 160,000 agents")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--sizes", default=None, help="total agents, comma-separated")
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = ap.parse_args()
    sizes = [160, 1_600, 16_000] + ([] if args.quick else [160_000])
    if args.sizes:
        sizes = [int(s) for s in args.sizes.split(",")]
    print(
        f"paper protocol, 20 episodes, --workers {args.workers}, {os.cpu_count()} CPUs, "
        f"load average {os.getloadavg()[0]:.1f} at start"
    )
    head = (
        f"{'agents':>8} {'wall s':>7} {'learn':>6} {'journal':>7} {'stats':>6} {'report':>6} "
        f"{'other':>6} {'learn %':>7} {'peak MB':>8} {'child MB':>8} {'CPU s':>7} "
        f"{'run/kids':>11} | "
        f"{'main CPU s: journal':>19} {'stats':>6} {'report':>6} | "
        f"{'us/agent: journal':>17} {'stats':>6} {'report':>6}"
    )
    print(head)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_scale_") as tmp:
        for total in sizes:
            m = measure(total, args.workers, Path(tmp))
            rows.append(m)
            p, c = m["phases"], m["phase_cpu"]
            other = m["wall"] - sum(p[k] for k in PHASES)
            per = {k: 1e6 * c[k] / total for k in PHASES}
            print(
                f"{total:>8,} {m['wall']:>7.2f} {p['learning']:>6.2f} {p['journaling']:>7.2f} "
                f"{p['statistics']:>6.2f} {p['report']:>6.2f} {other:>6.2f} "
                f"{100 * p['learning'] / m['wall']:>6.0f}% {m['rss_mb']:>8.0f} "
                f"{m['child_rss_mb']:>8.0f} {m['cpu'] + m['child_cpu']:>7.1f} "
                f"{m['cpu']:>5.1f}/{m['child_cpu']:<5.1f} | "
                f"{c['journaling']:>19.2f} {c['statistics']:>6.2f} {c['report']:>6.2f} | "
                f"{per['journaling']:>17.0f} {per['statistics']:>6.0f} {per['report']:>6.0f}",
                flush=True,
            )
        probed = sizes[min(1, len(sizes) - 1)]  # 1,600 agents by default: 1,600 real lines
        probe = fsync_probe(Path(tmp) / f"run{probed}" / "agents.jsonl", Path(tmp) / "probe")
    print(
        f"journal append of {probe['lines']} real lines ({probe['bytes_per_line']:.0f} B each), "
        f"us per agent: no fsync {probe['no fsync']:.0f}, fsync per agent "
        f"{probe['per agent']:.0f}, one fsync per batch of 500 {probe['per batch']:.0f}"
    )
    print(f"load average {os.getloadavg()[0]:.1f} at the end (wall times are under that load)")
    print(
        "learn = the protocol's training span on the workers, which includes their formatting "
        "of journal lines and rows (per size, worker seconds: "
        + ", ".join(f"{m['total']:,}: {m.get('worker_format', 0.0):.1f}" for m in rows)
        + "; the goals' share leaves it out); journaling = the run process's writes and fsyncs"
    )
    print_goals(rows, args.workers)
    if args.json:
        args.json.write_text(json.dumps({"sizes": rows, "fsync": probe}, indent=1))


if __name__ == "__main__":
    main()
