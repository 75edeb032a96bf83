"""`dronecoach fit FILE --out DIR`: fit the paper's unstated choices to its Table;
`dronecoach claims EXPERIMENT --seeds 0-9`: how often each claim holds across root seeds."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from dronecoach.errors import UserError
from dronecoach.parallel import EXECUTORS, make_executor


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fit",
        help="sweep the paper's unstated choices and rank them by distance to its Table",
        description="Run a fit file (a sweep file plus `reading` and `time_weight`) into DIR: "
        "settings.csv, residuals.csv, paper-fitted.toml, fit.png, report.md; the sweep's store "
        "lives in DIR/sweep and a second run resumes it.",
    )
    p.add_argument("file", type=Path, help="fit TOML file")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--executor", choices=EXECUTORS, default="process", help="default: process")
    p.add_argument("--workers", type=int, default=None, help="workers (default: all CPUs)")
    p.add_argument("--address", default=None, help="address of an existing Ray cluster")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_fit)

    c = sub.add_parser(
        "claims",
        help="run an experiment under several root seeds; share of seeds each claim holds",
        description="Run EXPERIMENT once per seed and write claims_by_seed.csv and "
        "claims_share.md into DIR: for every reading, claim and scenario, the share of seeds "
        "for which it holds (and holds clearly).",
    )
    c.add_argument("experiment", help="preset name or experiment .toml")
    c.add_argument("--seeds", default="0-9", help="e.g. 0-9 or 1,4,7 (default 0-9)")
    c.add_argument("--out", type=Path, required=True, metavar="DIR")
    c.add_argument("--workers", type=int, default=1)
    c.set_defaults(func=cmd_claims)


def parse_seeds(text: str) -> list[int]:
    try:
        if "-" in text:
            a, b = (int(x) for x in text.split("-", 1))
            seeds = list(range(a, b + 1))
        else:
            seeds = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UserError(
            f"--seeds: give a range like 0-9 or a list like 1,4,7 (got {text!r})"
        ) from None
    if not seeds or min(seeds) < 0:
        raise UserError(f"--seeds: need at least one seed >= 0 (got {text!r})")
    return seeds


def _console():
    from rich.console import Console

    return Console(stderr=True, soft_wrap=True)


def cmd_fit(args: argparse.Namespace) -> int:
    from dronecoach.fit import run_fit
    from dronecoach.fit.runner import load_fit

    console = _console()
    if args.workers is not None and args.workers < 1:
        raise UserError("--workers must be at least 1")
    spec, plan = load_fit(args.file)
    workers = args.workers or (os.cpu_count() or 1 if args.executor == "process" else None)
    console.print(f"fit [bold]{spec.name}[/]: {len(plan.runs)} runs -> {args.out}", highlight=False)
    with make_executor(workers, args.executor, args.address) as executor:
        settings, paths = run_fit(spec, plan, args.out, executor, progress=not args.no_progress)
    best = settings[0]
    console.print(
        f"best: {best.values} score {best.score.score:.2f}, {best.score.inside} of "
        f"{len(best.score.table_residuals)} Table values inside; report: {paths['report']}",
        highlight=False,
    )
    return 0


def cmd_claims(args: argparse.Namespace) -> int:
    from dronecoach.experiment.claims import claims_across_seeds, write_claim_shares
    from dronecoach.experiment.config import load_config

    console = _console()
    config = load_config(args.experiment)
    seeds = parse_seeds(args.seeds)
    with make_executor(args.workers) as executor:
        rows = claims_across_seeds(config, seeds, executor)
    path = write_claim_shares(rows, args.out, config.name, seeds)
    console.print(f"{len(seeds)} seeds; wrote {path}", highlight=False)
    return 0
