"""`dronecoach claims EXPERIMENT --agents 10,20,50 --seeds 0-9 --out DIR`: the power analysis
(`experiment.power`), called from the claims command."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from dronecoach.errors import UserError

POWER_OUTPUTS = ("power.md", "power.csv", "power_by_seed.csv", "power.png")


def parse_agents(text: str) -> list[int]:
    """`10,20,50` -> [10, 20, 50]; every number >= 2 (a spread needs two agents)."""
    try:
        agents = sorted({int(x) for x in text.split(",") if x.strip()})
    except ValueError:
        raise UserError(f"--agents: give numbers like 10,20,50,100,200 (got {text!r})") from None
    if not agents or agents[0] < 2:
        raise UserError(f"--agents: every number of agents must be >= 2 (got {text!r})")
    return agents


def cmd_power(args: argparse.Namespace, config, seeds: list[int], console) -> int:
    from dronecoach.cli.options import executor_settings
    from dronecoach.cli.progress import rich_progress
    from dronecoach.experiment.power import HEADLINE, needed, power_rows, power_table, write_power
    from dronecoach.parallel import make_executor

    agents = parse_agents(args.agents)  # before any folder is touched
    settings = executor_settings(args)
    t0 = time.perf_counter()
    with make_executor(*settings) as executor, rich_progress(args.no_progress) as progress:
        result = power_rows(config, agents, seeds, executor, progress)
    paths = write_power(result, Path(args.out))
    for (claim, scenario), n in needed(power_table(result), HEADLINE.short).items():
        says = f"{n} agents" if n is not None else f"not reached at {agents[-1]}"
        console.print(f"{scenario}: {claim}: {says}", highlight=False)
    console.print(
        f"{len(agents)} sizes x {len(seeds)} seeds in {time.perf_counter() - t0:.1f} s; "
        f"wrote {paths['report']}, {paths['figure'].name}, {paths['table'].name}, "
        f"{paths['by_seed'].name}",
        highlight=False,
    )
    return 0
