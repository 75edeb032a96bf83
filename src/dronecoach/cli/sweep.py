"""`dronecoach sweep FILE.toml --out DIR`: run a sweep into a resumable folder.

The folder keeps a self-contained copy of the sweep (`sweep.toml`, base inlined, axes
expanded), so `dronecoach sweep --resume --out DIR` can finish it without the original file.
A folder that holds a different sweep is refused unless --resume says to add to it. One
process at a time works on a folder (a lock); a damaged store is refused with what survives,
and --repair keeps its verified rows.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dronecoach.cli.options import (
    add_executor_options,
    add_figure_options,
    executor_settings,
    figure_settings,
)
from dronecoach.errors import UserError


def _console():
    from rich.console import Console

    return Console(stderr=True, soft_wrap=True)


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a sweep of experiments (axes x seeds) into a resumable folder",
        description="Run every run of a sweep file that DIR does not hold yet, then write "
        "runs.csv, cells.csv, trainers.csv and report.md (+ PNGs) into DIR.",
    )
    p.add_argument("file", nargs="?", type=Path, help="sweep TOML file (optional with --resume)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="sweep folder")
    add_executor_options(p, many=True)
    add_figure_options(p)
    p.add_argument("--resume", action="store_true", help="continue the sweep held in DIR")
    p.add_argument(
        "--repair",
        action="store_true",
        help="a damaged store.sqlite: keep its verified rows and re-run the rest",
    )
    p.add_argument("--chunk-size", type=int, default=None, help="runs per shipped chunk")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    figure_settings(args)
    from dronecoach.output_folder import FolderLock, check_writable
    from dronecoach.sweep.folder import check_resumable

    console = _console()

    executor_settings(args)  # checked before the folder is touched
    check_resumable(args.file, args.out, args.resume)
    if args.file is not None:  # an invalid sweep file fails before --out is created
        from dronecoach.sweep.spec import load_sweep

        load_sweep(args.file)
    check_writable(args.out, 1_000_000)
    with FolderLock(args.out, "sweep") as lock:
        if lock.stale_pid is not None:
            console.print(f"note: took over the lock of process {lock.stale_pid}, which is gone")
        try:
            return _sweep(args, console)
        except KeyboardInterrupt:
            console.print(
                f"[yellow]interrupted:[/] every finished chunk of runs is kept in "
                f"{args.out / 'store.sqlite'}; run `dronecoach sweep --resume --out {args.out}` "
                "to finish",
                highlight=False,
            )
            return 130


def _sweep(args: argparse.Namespace, console) -> int:
    from dronecoach.parallel import make_executor
    from dronecoach.sweep.folder import prepare
    from dronecoach.sweep.runner import run_sweep

    notes: list[str] = []
    plan = prepare(args.file, args.out, args.resume, notes)
    for note in notes:
        console.print(f"[yellow]note:[/] {note}", highlight=False)
    distinct = len({r.key for r in plan.runs})
    pool_agents = sum(len(p.members) for p in plan.pools.values())
    shared = (
        f", {len(plan.runs) - distinct} of them shared by cells"
        if distinct < len(plan.runs)
        else ""
    )
    console.print(
        f"sweep [bold]{plan.spec.name}[/]: {len(plan.runs)} runs ({plan.cells} cells x "
        f"{plan.spec.seeds} seeds{shared}) and {len(plan.pools)} trainer pools of "
        f"{pool_agents} agents in all: {distinct + pool_agents} trainings -> {args.out}",
        highlight=False,
    )
    if len(plan.base.conditions) > 1 and not {
        "condition",
        "policy_shaping",
        "reward_shaping",
    } & set(plan.axes):
        console.print(
            f"[yellow]note:[/] the base has {len(plan.base.conditions)} conditions but no "
            f"condition axis, so every run uses the first, {plan.base.conditions[0].name!r}; "
            "add e.g. condition = \\[...] under \\[axes]",
            highlight=False,
        )
    with make_executor(*executor_settings(args)) as executor:
        summary = run_sweep(
            plan,
            args.out,
            executor,
            progress=not args.no_progress,
            console=console,
            chunk=args.chunk_size,
            repair=args.repair,
        )
    rate = summary.ran / summary.run_seconds if summary.run_seconds else 0.0
    console.print(
        f"done: {summary.ran} trainings in {summary.run_seconds:.1f} s ({rate:.0f}/s), "
        f"{summary.skipped} already in the store, {summary.failed} failed; "
        f"report: {summary.outputs['report']}",
        highlight=False,
    )
    return 1 if summary.failed else 0


def main(argv: list[str] | None = None) -> int:
    """`python -m dronecoach.cli.sweep ...`: the sweep command alone."""
    import sys

    from rich.markup import escape

    parser = argparse.ArgumentParser(prog="dronecoach")
    add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sweep", *(sys.argv[1:] if argv is None else argv)])
    try:
        return args.func(args)
    except UserError as exc:
        _console().print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
