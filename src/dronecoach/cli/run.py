"""`dronecoach run`: run an experiment (a preset or a TOML file) and write its run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from dronecoach.backends import BACKEND_NAMES
from dronecoach.errors import UserError
from dronecoach.parallel import EXECUTORS
from dronecoach.presets import PRESETS


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run an experiment and write results, figures and report.md",
        description="Run an experiment: a preset (" + ", ".join(PRESETS) + ") or a TOML file.",
    )
    p.add_argument("experiment", help="preset name or path to an experiment .toml")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<name>)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument(
        "--executor", choices=EXECUTORS, default=None,
        help="serial, process (local pool) or ray (default: serial for 1 worker, else process)",
    )  # fmt: skip
    p.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    p.add_argument("--seed", type=int, default=None, help="override the config's root seed")
    p.add_argument(
        "--backend", choices=BACKEND_NAMES, default=None, help="override the config's backend"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-baseline", action="store_true",
        help="with a lossy channel (voice), skip the comparison run through the direct channel",
    )  # fmt: skip
    p.set_defaults(func=cmd_run)


def _console():
    from rich.console import Console

    console = Console()
    return console if console.is_terminal else Console(width=120)


def cmd_run(args: argparse.Namespace) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from dronecoach.experiment.config import DirectChannelConfig, load_config
    from dronecoach.experiment.protocol import run_experiment
    from dronecoach.experiment.report import write_report
    from dronecoach.experiment.results import summary_rows, write_results
    from dronecoach.parallel import make_executor

    console = _console()
    config = load_config(args.experiment)
    if args.seed is not None:
        if args.seed < 0:
            raise UserError(f"--seed must be >= 0, got {args.seed}")
        config = config.model_copy(update={"seed": args.seed})
    if args.backend is not None:
        config = config.model_copy(update={"backend": args.backend})
    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    out = args.out or Path("runs") / config.name
    base_dir = None if args.experiment in PRESETS else Path(args.experiment).resolve().parent
    total = len(config.scenarios) * len(config.conditions) * config.agents
    progress = Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("agents"), TimeElapsedColumn(), console=console, disable=args.quiet,
    )  # fmt: skip
    channel = None
    if config.channel.kind != "direct":
        from dronecoach.cli.progress import rich_progress
        from dronecoach.experiment.protocol import build_channel

        if args.quiet:
            channel = build_channel(config, base_dir)
        else:
            console.print(
                f"building the {config.channel.kind} channel (cached after the first run)"
            )
            with rich_progress() as channel_progress:
                channel = build_channel(config, base_dir, channel_progress)
    # A lossy channel's cost in learning: the same seeds through the lossless channel (cheap on
    # the grid; on the physics backend it would double the run, so it is skipped there).
    baseline_config = None
    if channel is not None and not args.no_baseline and config.backend == "grid":
        baseline_config = config.model_copy(update={"channel": DirectChannelConfig()})
    with progress, make_executor(args.workers, args.executor, args.address) as executor:
        bar = progress.add_task(f"{config.name}", total=total)
        result = run_experiment(
            config, executor, on_agent=lambda r: progress.advance(bar), base_dir=base_dir,
            channel=channel,
        )  # fmt: skip
        baseline = None
        if baseline_config is not None:
            bar = progress.add_task("direct-channel baseline", total=total)
            baseline = run_experiment(
                baseline_config, executor, on_agent=lambda r: progress.advance(bar)
            )
    paths = write_results(result, out)
    report = write_report(result, out, baseline)
    table = Table(title=f"{config.name} ({config.backend}, {result.channel_name} channel)")
    for col in ("scenario", "condition", "mean return", "std", "95 % CI", "steps/ep", "wall s"):
        table.add_column(col, justify="left" if col in ("scenario", "condition") else "right")
    for r in summary_rows(result.agents):
        table.add_row(
            r["scenario"], r["condition"], f"{r['mean_return']:.1f}", f"{r['std_return']:.1f}",
            f"{r['ci95_low']:.1f}–{r['ci95_high']:.1f}", f"{r['mean_steps']:.1f}",
            f"{r['wall_seconds']:.3f}",
        )  # fmt: skip
    console.print(table)
    console.print(
        f"{total} agents in {result.wall_seconds:.2f} s"
        + (f" (channel built in {result.channel_seconds:.1f} s)" if channel is not None else "")
        + f". Wrote {out}/: "
        f"{', '.join(p.name for p in paths.values())}, {report.name}"
    )
    return 0
