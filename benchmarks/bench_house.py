"""Time per agent-step of `dronecoach run house` against `dronecoach run paper`, measured side
by side in this run (the issue's goal: the house within 2x the paper preset's).

    python benchmarks/bench_house.py [--repeat 3]

Each preset runs whole (`run_experiment`, serial: trainer choice, advised agents, statistics
left out) and its wall time is divided by the agent-steps it took; the best of `--repeat`
runs is kept, as the machine may be shared.
"""

from __future__ import annotations

import argparse
import time

from dronecoach.experiment.config import load_config
from dronecoach.experiment.protocol import run_experiment
from dronecoach.learning import kernel


def per_step(preset: str, scenarios: list[str] | None, repeat: int) -> tuple[float, int]:
    """(best seconds per agent-step, steps) of a preset, optionally on some scenarios only."""
    config = load_config(preset)
    if scenarios:
        config = config.model_copy(update={"scenarios": scenarios})
    best, steps = float("inf"), 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = run_experiment(config)
        wall = time.perf_counter() - t0
        steps = sum(e.steps for a in result.agents for e in a.episodes)
        best = min(best, wall / steps)
    return best, steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    kernel.warm_up()
    paper, paper_steps = per_step("paper", None, args.repeat)
    house, house_steps = per_step("house", ["house"], args.repeat)
    print(f"paper: {1e9 * paper:.0f} ns per agent-step ({paper_steps} steps)")
    print(f"house: {1e9 * house:.0f} ns per agent-step ({house_steps} steps)")
    print(f"house / paper: {house / paper:.2f} (goal <= 2)")


if __name__ == "__main__":
    main()
