"""The `dronecoach` command line. Each feature adds its sub-commands through an `add_commands`
function; user mistakes (`UserError`) print one message and exit 2, never a traceback."""

from __future__ import annotations

import argparse
import sys

from dronecoach.errors import UserError


def build_parser() -> argparse.ArgumentParser:
    from dronecoach.cli import compare, fit, physics, run, speech, study, sweep, teach

    parser = argparse.ArgumentParser(
        prog="dronecoach",
        description="Interactive reinforcement learning of drone control, advised by voice.",
    )
    from dronecoach import __version__

    parser.add_argument("--version", action="version", version=f"dronecoach {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (run, compare, speech, sweep, fit, physics, teach, study):
        module.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        from rich.markup import escape

        _stderr().print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
        return 2
    except KeyboardInterrupt:
        _stderr().print("[yellow]interrupted[/]")
        return 130


def command() -> None:
    """The `dronecoach` console script and `python -m dronecoach`: `main`, then exit.

    Before exiting, a last collection of garbage and `gc.freeze()`: the interpreter's exit
    otherwise walks every object Numba's compiler left behind, 0.3-0.5 s after each tabular
    run (a sixth of the paper preset's wall); frozen, they are simply freed. Every file the
    commands write is closed before they return. Not in `main`, which tests call many times
    in one process."""
    code = main()
    import gc

    gc.collect()
    gc.freeze()
    sys.exit(code)


def _stderr():
    from rich.console import Console

    return Console(stderr=True)


if __name__ == "__main__":
    sys.exit(main())
