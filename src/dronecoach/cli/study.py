"""`dronecoach study SESSION_DIR... --out DIR`: gather taught sessions into one study report
(`teach.study`)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study",
        help="gather teach sessions (one per participant) into one study report",
        description="Read teach session folders (or folders holding them) and write into DIR: "
        "participants.csv (one row per participant), study_episodes.csv (tidy: participant x "
        "episode), learning curves beside the simulated conditions, the power of the paper's "
        "claims against the number of participants, and study.md.",
    )
    p.add_argument("sessions", nargs="+", type=Path, metavar="SESSION_DIR")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument(
        "--no-simulation",
        action="store_true",
        help="skip the simulated conditions and the power figure (tables and curves only)",
    )
    p.set_defaults(func=cmd_study)


def cmd_study(args: argparse.Namespace) -> int:
    from rich.console import Console

    from dronecoach.output_folder import check_writable
    from dronecoach.teach.study import gather, write_study

    console = Console(stderr=True, soft_wrap=True)
    sessions = gather(args.sessions)  # a bad folder fails here, before DIR is touched
    check_writable(Path(args.out), 1 << 20)
    console.print(
        f"{len(sessions)} session(s) of {len({s.participant for s in sessions})} participant(s)"
        + ("" if args.no_simulation else "; simulating the paper's conditions for comparison"),
        highlight=False,
    )
    paths = write_study(sessions, args.out, simulate=not args.no_simulation)
    console.print(
        f"Wrote {args.out}/: " + ", ".join(p.name for p in paths.values()), highlight=False
    )
    return 0
