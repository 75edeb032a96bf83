"""Start-up and end-to-end time of the CLI against a plain-Python script of the same protocol.

Measures, best of --repeat runs each, in the same session (so machine load hits both alike):
- `dronecoach --help`;
- `dronecoach run paper --quiet` (160 agents, report and figures included);
- `plain_protocol()` below run as its own process: the paper's protocol (2 scenarios x 4
  conditions x 20 agents x 20 episodes, trainer = best autonomous agent, advice 0.15) written
  as the naive script the tool replaces: Python lists and `random`, no compiled engine, no
  report. It does the same work, not the same draws.

    python benchmarks/bench_startup.py [--repeat 5]

Prints each time and the ratio plain script / CLI (> 1: the tool is faster than the script).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DRONECOACH = Path(sys.executable).with_name("dronecoach")


def plain_protocol() -> float:
    """The protocol as a plain script; returns its wall time (imports included)."""
    t0 = time.perf_counter()
    import random

    from dronecoach.core.grid import load_scenario
    from dronecoach.core.transitions import build_table

    rng = random.Random(0)
    conditions = [(0.0, 0.0), (0.15, 0.0), (0.0, 0.15), (0.15, 0.15)]
    shaping = [-10.0, -0.5, 1.0, 800.0]
    for scenario in ("open", "pillars"):
        table = build_table(load_scenario(scenario))
        nxt, rew = table.next_state.tolist(), table.reward.tolist()
        out, term = table.outcome.tolist(), table.terminal.tolist()
        n_s, n_a = len(nxt), len(nxt[0])
        trainer = None
        for l_a, l_rho in conditions:
            pool = []
            for _agent in range(20):
                q = [[0.0] * n_a for _ in range(n_s)]
                returns = []
                for _episode in range(20):
                    s, total = table.start_state, 0.0
                    for _t in range(500):
                        row = q[s]
                        if rng.random() < 0.1:
                            a = rng.randrange(n_a)
                        else:
                            best = max(row)
                            a = rng.choice([i for i, v in enumerate(row) if v == best])
                        if trainer is not None and rng.random() < l_a:
                            tr = trainer[s]
                            a = tr.index(max(tr))
                        s2, r = nxt[s][a], rew[s][a]
                        total += r
                        if trainer is not None and rng.random() < l_rho:
                            r = shaping[out[s][a]]
                        target = r if term[s2] else r + 0.95 * max(q[s2])
                        row[a] += 0.1 * (target - row[a])
                        s = s2
                        if term[s]:
                            break
                    returns.append(total)
                pool.append((sum(returns) / len(returns), q))
            if trainer is None:
                trainer = max(pool, key=lambda p: p[0])[1]
    return time.perf_counter() - t0


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix="bench-startup-"))
    try:
        timed([str(DRONECOACH), "run", "paper", "--out", str(out / "warm"), "--quiet"])  # caches
        helps, runs, plains = [], [], []
        for i in range(args.repeat):
            helps.append(timed([str(DRONECOACH), "--help"]))
            run = [str(DRONECOACH), "run", "paper", "--out", str(out / f"r{i}"), "--quiet"]
            runs.append(timed(run))
            plain = [sys.executable, __file__, "--plain"]
            plains.append(timed(plain))
    finally:
        shutil.rmtree(out, ignore_errors=True)
    best_run, best_plain = min(runs), min(plains)
    print(f"best of {args.repeat} (seconds, wall, processes started fresh)")
    print(f"  dronecoach --help                 : {min(helps):6.2f}")
    print(f"  dronecoach run paper (with report) : {best_run:6.2f}")
    print(f"  plain-Python protocol script       : {best_plain:6.2f}")
    print(f"  ratio plain / dronecoach run       : {best_plain / best_run:6.2f} x")


if __name__ == "__main__":
    if "--plain" in sys.argv:
        plain_protocol()
    else:
        main()
