"""How `dronecoach compare` grows with the agents, its probability of improvement against
comparing every pair, and its (and the report's) IQM resamples sorted by rank against np.sort
(the baselines, timed in the same run).

    python benchmarks/bench_compare.py [--sizes 1600,16000] [--workers 2]

Each size runs the paper protocol twice (seeds 1 and 2, `agents` = size / 8) and then times
`dronecoach compare A B` in a fresh subprocess: wall time and peak memory (max RSS of the
compare process). The second table times the probability of improvement of two score
vectors of n agents each, counted on sorted scores (`reliability._greater_pairs`) against
comparing all n x n pairs, and checks that both count the same. The third times one cell's
2,000 IQM resamples (`reliability._resampled`, what `aggregate` and `difference` draw) with
each resample sorted by its draws' 16-bit ranks against np.sort of its scores, and checks
that both give the same bits.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from importlib.resources import files
from pathlib import Path

import numpy as np

from dronecoach.experiment import reliability
from dronecoach.experiment.reliability import _greater_pairs


def run_folder(tmp: Path, total: int, seed: int, workers: int) -> Path:
    text = (files("dronecoach.presets") / "paper.toml").read_text()
    assert "\nagents = 20\n" in text
    exp = tmp / f"paper{total}.toml"
    exp.write_text(text.replace("\nagents = 20\n", f"\nagents = {total // 8}\n"))
    out = tmp / f"run{total}-{seed}"
    argv = ["run", str(exp), "--out", str(out), "--quiet", "--seed", str(seed)]
    subprocess.run(
        [sys.executable, "-m", "dronecoach", *argv, "--workers", str(workers)],
        check=True,
        capture_output=True,
    )
    return out


def time_compare(a: Path, b: Path, out: Path) -> tuple[float, float]:
    """Wall seconds and peak MB of one `dronecoach compare a b` process."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", PEAK, "compare", str(a), str(b), "--out", str(out)],
        check=True,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    return wall, int(proc.stdout.split("PEAK ")[-1]) / 1024


# The compare process reports its own peak (the runs' processes are children here too).
PEAK = (
    "import resource, sys; from dronecoach.cli import main; code = main(sys.argv[1:]); "
    "print('PEAK', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(code)"
)


def every_pair(a: np.ndarray, b: np.ndarray) -> float:
    return (a[:, None] > b[None, :]).sum() + 0.5 * (a[:, None] == b[None, :]).sum()


def resampled(scores: np.ndarray, by_rank: bool) -> tuple[np.ndarray, np.ndarray]:
    """Each of 2,000 resamples' mean and IQM of (n, 1) scores, as `aggregate` draws them:
    each resample sorted by its draws' ranks (now), or by np.sort (the baseline)."""
    ranked = reliability._ranked
    if not by_rank:
        reliability._ranked = lambda x: None
    try:
        rng = reliability.rng_for("aggregate", "bench")
        (means,), (iqms,), _ = reliability._resampled([scores], rng, reliability.SAMPLES)
    finally:
        reliability._ranked = ranked
    return means, iqms


def best_of(fn, *args, repeat: int = 5) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="1600,16000", help="total agents per run, comma-separated")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print("dronecoach compare of two paper-protocol runs (seeds 1 and 2)")
    print(f"{'agents':>8} {'wall s':>8} {'peak MB':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for total in sizes:
            a, b = (run_folder(tmp, total, seed, args.workers) for seed in (1, 2))
            wall, peak = time_compare(a, b, tmp / f"cmp{total}")
            print(f"{total:>8,} {wall:>8.2f} {peak:>8.0f}", flush=True)
    print("\nprobability of improvement, two score vectors of n agents (best of 5)")
    print(f"{'n':>8} {'every pair ms':>14} {'sorted ms':>10} {'ratio':>7}  same count")
    rng = np.random.default_rng(0)
    for n in (20, 200, 2000, 20000):
        a = np.round(rng.normal(950, 60, n) * 2) / 2  # returns: ties, as the grid gives
        b = np.round(rng.normal(940, 60, n) * 2) / 2
        slow = best_of(every_pair, a, b, repeat=1 if n > 5000 else 5)
        fast = best_of(_greater_pairs, a, b)
        same = every_pair(a, b) == _greater_pairs(a, b)
        print(f"{n:>8,} {1e3 * slow:>14.3f} {1e3 * fast:>10.3f} {slow / fast:>6.0f}x  {same}")
    print("\nIQM and mean of 2,000 stratified resamples of n agents' scores (a cell's interval)")
    print(f"{'n':>8} {'np.sort ms':>11} {'by rank ms':>11} {'ratio':>7}  same bits")
    for n in (200, 2000, 20000):
        x = (np.round(rng.normal(950, 60, (n, 20)) * 2) / 2).mean(axis=1)[:, None]
        slow = best_of(resampled, x, False, repeat=3)
        fast = best_of(resampled, x, True, repeat=3)
        same = all(
            u.tobytes() == v.tobytes()
            for u, v in zip(resampled(x, False), resampled(x, True), strict=True)
        )
        print(f"{n:>8,} {1e3 * slow:>11.1f} {1e3 * fast:>11.1f} {slow / fast:>6.1f}x  {same}")


if __name__ == "__main__":
    main()
