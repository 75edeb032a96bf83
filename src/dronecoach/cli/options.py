"""Options several command groups share: where the work runs, how figures are written."""

from __future__ import annotations

import argparse
import os

from dronecoach.errors import UserError
from dronecoach.parallel import EXECUTORS


def add_executor_options(p: argparse.ArgumentParser, many: bool = False) -> None:
    """--executor, --workers, --address. many: the default is a process pool on every CPU
    (sweeps, fits); otherwise one serial worker unless --workers asks for more."""
    if many:
        p.add_argument("--executor", choices=EXECUTORS, default="process", help="default: process")
        p.add_argument("--workers", type=int, default=None, help="workers (default: all CPUs)")
    else:
        p.add_argument(
            "--executor",
            choices=EXECUTORS,
            default=None,
            help="serial, process (local pool) or ray (default: serial for 1 worker, else process)",
        )
        p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")


def executor_settings(args: argparse.Namespace) -> tuple[int | None, str | None, str | None]:
    """(workers, executor kind, address) from the options above, checked before any work."""
    from dronecoach.parallel import check_executor

    check_executor(args.executor, args.workers)
    if args.address and args.executor != "ray":
        raise UserError("--address is for --executor ray; add --executor ray or drop --address")
    workers = args.workers
    if workers is None and args.executor == "process":
        workers = os.cpu_count() or 1
    return workers, args.executor, args.address


def add_figure_options(p: argparse.ArgumentParser) -> None:
    """--figure-format and --dpi of every figure the command writes."""
    p.add_argument(
        "--figure-format",
        default="png",
        metavar="FORMATS",
        help="comma-separated png, svg, pdf (default png; reports embed the PNG, the others "
        "are written beside it)",
    )
    p.add_argument("--dpi", type=int, default=110, help="resolution of PNG figures (default 110)")


def figure_settings(args: argparse.Namespace) -> None:
    """Apply --figure-format / --dpi (checked before any work; call before a Painter starts)."""
    from dronecoach.reporting import configure

    formats = [f.strip().lower() for f in str(args.figure_format).split(",") if f.strip()]
    configure(formats, args.dpi)
