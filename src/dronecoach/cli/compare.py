"""`dronecoach compare A B [C ...] --out DIR`: later runs (or sweeps) against the first, cell
by cell."""

from __future__ import annotations

import argparse
from pathlib import Path

from dronecoach.errors import UserError


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="compare runs or sweeps: differences with paired intervals, IQM, P(improvement)",
        description="Compare run folders written by `dronecoach run` (or sweep folders, cell "
        "by cell): every later one against the first, per scenario and condition (or cell), "
        "for the environment return, the received return and the steps per episode. Paired "
        "intervals where the root seeds match. "
        "Writes comparison.md, comparison.csv, comparison.json and differences.png into DIR.",
    )
    p.add_argument("runs", nargs="+", type=Path, help="run folders; the first is the reference")
    p.add_argument("--out", type=Path, required=True, help="folder for the comparison")
    p.set_defaults(func=cmd_compare)


def cmd_compare(args: argparse.Namespace) -> int:
    from rich.console import Console

    from dronecoach.experiment.compare import compare_runs, load_run, write_comparison
    from dronecoach.output_folder import check_writable

    if len(args.runs) < 2:
        raise UserError("compare needs at least two run folders (the first is the reference)")
    labels = [p.resolve().name for p in args.runs]
    if len(set(labels)) != len(labels):  # two folders of one name: tell them apart by place
        labels = [str(p) for p in args.runs]
    runs = [load_run(p, label) for p, label in zip(args.runs, labels, strict=True)]
    rows = compare_runs(runs)
    if not rows:
        raise UserError(
            "the runs share no scenario x condition; compare runs of the same conditions"
        )
    check_writable(args.out, 1 << 20)
    paths = write_comparison(runs, rows, args.out)
    console = Console()
    for r in rows:
        if r.reading == "return":
            console.print(
                f"{r.scenario}/{r.condition}: {r.b} − {r.a} = {r.diff.mean.show()} "
                f"({'paired' if r.diff.paired else 'unpaired'}), P(better) "
                f"{r.diff.improvement.show(2)}: {r.verdict}",
                highlight=False,
            )
    console.print(f"Wrote {args.out}/: {', '.join(p.name for p in paths)}", highlight=False)
    return 0
