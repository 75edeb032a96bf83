"""`dronecoach run`: run an experiment (a preset or a TOML file) and write its run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from dronecoach.backends import BACKEND_NAMES
from dronecoach.cli.options import (
    add_executor_options,
    add_figure_options,
    executor_settings,
    figure_settings,
)
from dronecoach.errors import UserError
from dronecoach.presets import PRESETS


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run an experiment and write results, figures and report.md",
        description="Run an experiment: a preset (" + ", ".join(PRESETS) + ") or a TOML file.",
    )
    p.add_argument("experiment", help="preset name or path to an experiment .toml")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<name>)")
    add_executor_options(p)
    add_figure_options(p)
    p.add_argument("--seed", type=int, default=None, help="override the config's root seed")
    p.add_argument(
        "--backend", choices=BACKEND_NAMES, default=None, help="override the config's backend"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    again = p.add_mutually_exclusive_group()
    again.add_argument(
        "--resume",
        action="store_true",
        help="finish the run that --out holds (same experiment and options): only missing agents run",
    )
    again.add_argument(
        "--force",
        action="store_true",
        help="replace the run that --out holds (its outputs are removed first)",
    )
    p.add_argument(
        "--no-baseline",
        action="store_true",
        help="with a lossy channel (voice), skip the comparison run through the direct channel",
    )
    p.set_defaults(func=cmd_run)


def _console():
    from rich.console import Console

    console = Console()
    return console if console.is_terminal else Console(width=120)


def cmd_run(args: argparse.Namespace) -> int:
    from dronecoach.deep.config import is_deep

    if is_deep(args.experiment):  # a deep preset, or a file with a [deep] table
        return _run_deep(args)
    from dronecoach.reporting import Painter

    figure_settings(args)  # before the figure process forks: it inherits the settings
    # First, while this process is light: the figure process imports matplotlib and waits for
    # the figures, in parallel with the imports and the training below.
    with Painter.start(warm=("dronecoach.experiment.figures:warm_up",)) as painter:
        return _checked_run(args, painter)


def _with_seed(config, seed: int | None):
    """The config with `--seed` as its root seed (tabular or deep: both are pydantic)."""
    if seed is None:
        return config
    if seed < 0:
        raise UserError(f"--seed must be >= 0, got {seed}")
    return config.model_copy(update={"seed": seed})


def _checked_run(args: argparse.Namespace, painter) -> int:
    from dronecoach.experiment.config import load_config
    from dronecoach.experiment.run_folder import RunFolder

    console = _console()
    config = load_config(args.experiment)
    config = _with_seed(config, args.seed)
    if args.backend is not None:
        config = config.model_copy(update={"backend": args.backend})
    executor_settings(args)
    from dronecoach.experiment.protocol import check_inputs

    check_inputs(config)  # maps, transition and trainer files: before any folder is touched
    out = args.out or Path("runs") / config.name
    # The folder is checked, locked and started before any work, and keeps each agent as it
    # finishes: an interrupted or failed run loses only the agents in flight.
    with RunFolder.open(out, config, force=args.force, resume=args.resume) as folder:
        if folder.stale_lock_pid is not None:
            console.print(
                f"note: took over the lock of process {folder.stale_lock_pid}, which is gone"
            )
        if args.resume:
            torn = f" ({folder.torn} damaged journal lines dropped)" if folder.torn else ""
            console.print(f"resuming {out}: {folder.resumed} agents already done{torn}")
        try:
            return _run(args, config, out, folder, console, painter)
        except KeyboardInterrupt:
            console.print(f"[yellow]interrupted:[/] {folder.kept()}")
            return 130
        except UserError:
            raise
        except Exception:
            console.print(f"[bold red]the run failed:[/] {folder.kept()}")
            raise


def _run(args: argparse.Namespace, config, out: Path, folder, console, painter) -> int:
    from dronecoach.cli.progress import agents_progress
    from dronecoach.experiment.config import DirectChannelConfig
    from dronecoach.experiment.protocol import run_experiment
    from dronecoach.experiment.report import write_report
    from dronecoach.experiment.results import write_results
    from dronecoach.experiment.run_folder import BASELINE, JOURNAL, MAIN
    from dronecoach.parallel import make_executor

    base_dir = None if args.experiment in PRESETS else Path(args.experiment).resolve().parent
    total = len(config.scenarios) * len(config.conditions) * config.agents
    progress = agents_progress(console, args.quiet)
    channel = _channel(config, base_dir, args.quiet, console)
    # A lossy channel's cost in learning: the same seeds through the lossless channel (cheap on
    # the grid; on the physics backend it would double the run, so it is skipped there).
    baseline_config = None
    if channel is not None and not args.no_baseline and config.backend == "grid":
        baseline_config = config.model_copy(update={"channel": DirectChannelConfig()})

    def recorder(phase: str, bar):
        def on_batch(agents) -> None:
            # A worker chunk: journal (one write, one fsync) + episodes.csv before it counts done
            folder.record_batch(agents, phase)
            progress.advance(bar, len(agents))

        return on_batch

    with make_executor(*executor_settings(args)) as executor:
        with progress:
            done = folder.done[MAIN]
            bar = progress.add_task(f"{config.name}", total=total, completed=len(done))
            result = run_experiment(
                config,
                executor,
                on_batch=recorder(MAIN, bar),
                base_dir=base_dir,
                channel=channel,
                done=done,
                on_trainer=folder.save_trainer,
                keep_q=False,  # the journal keeps the tables a resume needs
                pack=folder.packer(MAIN),  # journal lines and rows formatted on the workers
            )
            baseline = None
            if baseline_config is not None:
                done = folder.done[BASELINE]
                bar = progress.add_task("direct-channel baseline", total=total, completed=len(done))
                baseline = run_experiment(
                    baseline_config,
                    executor,
                    on_batch=recorder(BASELINE, bar),
                    done=done,
                    keep_q=False,
                    pack=folder.packer(BASELINE),
                )
        # The bootstrap starts on the workers; meanwhile episodes.csv is put in order and the
        # report sends its figures to the figure process and writes what needs no
        # statistics, then waits for them.
        result.compute_cells(executor)
        try:
            episodes = folder.finish_episodes(result.agents)
            report = write_report(result, out, baseline, painter)
            paths = write_results(result, out, episodes=False)
            paths["episodes"] = episodes
            painter.close()
        except OSError as exc:
            raise folder.failure(exc) from None
    _print_summary(console, result)
    warning = result.step_limit_warning
    if warning:
        console.print(f"[bold yellow]warning:[/] {warning}", highlight=False)
    written = [p.name for p in paths.values()] + [report.name, JOURNAL]
    written += sorted(p.name for p in out.glob("*.png"))
    ran = f"{folder.recorded} agents"
    if folder.resumed:
        ran += f" ({folder.resumed} from before)"
    console.print(
        f"{ran} in {result.wall_seconds:.2f} s"
        + (f" (channel built in {result.channel_seconds:.1f} s)" if channel is not None else "")
        + f". Wrote {out}/: {', '.join(written)}",
        highlight=False,
    )
    return 0


def _run_deep(args: argparse.Namespace) -> int:
    """The deep protocol (dronecoach.deep.experiment) into a folder checked and locked as a
    tabular run's, one agent per task of --executor (serial, process, ray) as a tabular run's;
    everything that can be checked is checked before the folder is touched."""
    from dronecoach.deep.config import load_deep_config
    from dronecoach.deep.experiment import (
        build_channel,
        check_folder,
        check_framework,
        run_experiment,
    )

    config = load_deep_config(args.experiment)
    config = _with_seed(config, args.seed)
    if args.backend is not None:
        raise UserError("--backend does not apply to a deep experiment: it flies UAVFlight-v0")
    workers, kind, address = executor_settings(args)
    check_framework()
    out = args.out or Path("runs") / config.name
    check_folder(out, config, args.force, args.resume)
    console = _console()
    echo = (
        (lambda line: None) if args.quiet else (lambda line: console.print(line, highlight=False))
    )
    base_dir = None if args.experiment in PRESETS else Path(args.experiment).resolve().parent
    channel = None
    if config.channel.kind != "direct" and set(config.conditions) - {"autonomous"}:
        if args.quiet:
            channel = build_channel(config, base_dir)
        else:
            from dronecoach.cli.progress import rich_progress

            console.print(
                f"building the {config.channel.kind} channel (cached after the first run)"
            )
            with rich_progress() as channel_progress:
                channel = build_channel(config, base_dir, channel_progress)
    try:
        done = run_experiment(
            config,
            out,
            force=args.force,
            resume=args.resume,
            echo=echo,
            workers=workers,
            executor=kind,
            address=address,
            channel=channel,
            base_dir=base_dir,
        )
    except KeyboardInterrupt:  # each finished run's file is already in place
        console.print(f"[yellow]interrupted:[/] finished runs kept in {out}/runs/; --resume")
        return 130
    before = f" ({done['before']} from before)" if done["before"] else ""
    console.print(
        f"{done['ran']} runs{before} in {done['wall_s']:.1f} s. "
        f"Wrote {out}/: {', '.join(done['written'])}",
        highlight=False,
    )
    return 0


def _channel(config, base_dir: Path | None, quiet: bool, console):
    """The advice channel built (and timed) once, with progress bars for a cold voice channel;
    None for the direct channel, which run_experiment builds itself."""
    if config.channel.kind == "direct":
        return None
    from dronecoach.cli.progress import rich_progress
    from dronecoach.experiment.protocol import build_channel

    if quiet:
        return build_channel(config, base_dir)
    console.print(f"building the {config.channel.kind} channel (cached after the first run)")
    with rich_progress() as channel_progress:
        return build_channel(config, base_dir, channel_progress)


def _print_summary(console, result) -> None:
    from rich.table import Table

    config = result.config
    table = Table(title=f"{config.name} ({config.backend}, {result.channel_name} channel)")
    for col in ("scenario", "condition", "env return", "std", "95 % CI", "received", "steps/ep"):
        table.add_column(col, justify="left" if col in ("scenario", "condition") else "right")
    for r in result.summary:
        table.add_row(
            r["scenario"],
            r["condition"],
            f"{r['mean_return']:.1f}",
            f"{r['std_return']:.1f}",
            f"{r['ci95_low']:.1f}–{r['ci95_high']:.1f}",
            f"{r['mean_received']:.1f}",
            f"{r['mean_steps']:.1f}",
        )
    console.print(table)
