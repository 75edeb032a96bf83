"""`dronecoach fit FILE --out DIR`: fit the paper's unstated choices to its Table;
`dronecoach claims EXPERIMENT --seeds 0-9`: how often each claim holds across root seeds."""

from __future__ import annotations

import argparse
from pathlib import Path

from dronecoach.cli.options import add_executor_options, executor_settings
from dronecoach.errors import UserError
from dronecoach.output_folder import check_writable
from dronecoach.parallel import make_executor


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
    add_executor_options(p, many=True)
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
    c.add_argument(
        "--agents",
        metavar="N,N,...",
        help="power analysis instead: for each number of agents (e.g. 10,20,50,100,200), the "
        "share of seeds each claim holds clearly; writes power.md, power.csv, power.png",
    )
    add_executor_options(c)
    c.set_defaults(func=cmd_claims)


def parse_seeds(text: str) -> list[int]:
    try:
        if "-" in text:
            a, b = (int(x) for x in text.split("-", 1))
            if b < a:
                raise UserError(f"--seeds: the range {text!r} runs backwards; write {b}-{a}")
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
    settings = executor_settings(args)
    check_writable(Path(args.out), 1 << 20)
    spec, plan = load_fit(args.file)
    console.print(f"fit [bold]{spec.name}[/]: {len(plan.runs)} runs -> {args.out}", highlight=False)
    with make_executor(*settings) as executor:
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
    if args.agents is not None:
        from dronecoach.cli.power import cmd_power

        return cmd_power(args, config, seeds, console)
    check_writable(Path(args.out), 1 << 20)
    with make_executor(*executor_settings(args)) as executor:
        rows = claims_across_seeds(config, seeds, executor)
    path = write_claim_shares(rows, args.out, config.name, seeds)
    console.print(f"{len(seeds)} seeds; wrote {path}", highlight=False)
    return 0
