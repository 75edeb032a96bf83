"""`dronecoach fit FILE --out DIR`: fit the paper's unstated choices to its Table;
`dronecoach claims EXPERIMENT --seeds 0-9`: how often each claim holds across root seeds."""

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
    add_figure_options(p)
    p.add_argument("--no-progress", action="store_true")
    _again_options(
        p,
        "finish the fit DIR holds (stored runs are kept); with an edited fit file, reuse its "
        "finished runs",
    )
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
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    _again_options(c, "finish the claims DIR holds (same experiment): finished seeds are kept")
    c.set_defaults(func=cmd_claims)


def _again_options(p: argparse.ArgumentParser, resume_help: str) -> None:
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help=resume_help)
    again.add_argument(
        "--force",
        action="store_true",
        help="replace what DIR holds (this command's own files are removed first)",
    )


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


FIT_OUTPUTS = (
    "sweep",
    "settings.csv",
    "residuals.csv",
    "paper-fitted.toml",
    "fit.png",
    "fit.svg",
    "fit.pdf",
    "report.md",
)


def cmd_fit(args: argparse.Namespace) -> int:
    figure_settings(args)
    from dronecoach.fit import run_fit
    from dronecoach.fit.runner import fit_spec_text, load_fit
    from dronecoach.output_folder import FolderLock, clear_outputs, prepare_folder

    console = _console()
    out = Path(args.out)
    # Everything checkable is checked before the folder is created or written.
    settings = executor_settings(args)
    spec, plan = load_fit(args.file)
    text = fit_spec_text(spec, plan)
    prepare_folder(out, "fit", text, FIT_OUTPUTS, args.force, args.resume, resume_changed=True)
    check_writable(out, 1 << 20)
    with FolderLock(out, "fit"):
        resuming = prepare_folder(
            out, "fit", text, FIT_OUTPUTS, args.force, args.resume, resume_changed=True
        )
        if args.force:
            clear_outputs(out, "fit", FIT_OUTPUTS)
        (out / "fit.toml").write_text(text)
        distinct = len({r.key for r in plan.runs})
        pool_agents = sum(len(p.members) for p in plan.pools.values())
        how = "resuming" if resuming else "fit"
        console.print(
            f"{how} [bold]{spec.name}[/]: {len(plan.runs)} runs and {pool_agents} trainer-pool "
            f"agents: {distinct + pool_agents} trainings (what the bar counts) -> {args.out}",
            highlight=False,
        )
        with make_executor(*settings) as executor:
            settings, paths = run_fit(
                spec, plan, out, executor, progress=not args.no_progress, what="fit"
            )
    best = settings[0]
    console.print(
        f"best: {', '.join(f'{k} = {v}' for k, v in best.values.items()) or 'the base'}; "
        f"score {best.score.score:.2f}, {best.score.inside} of "
        f"{len(best.score.table_residuals)} Table values inside; report: {paths['report']}",
        highlight=False,
    )
    return 0


def _paper_conditions_or_refuse(config) -> None:
    """`claims` judges the paper's claims, which are about its four conditions: an experiment
    without them is refused before any work (it would give an empty table)."""
    from dronecoach.experiment.readings import PAPER_CONDITIONS

    names = [c.name for c in config.conditions]
    missing = [c for c in PAPER_CONDITIONS if c not in names]
    if missing:
        raise UserError(
            f"claims checks the paper's claims, which compare its four conditions "
            f"({', '.join(PAPER_CONDITIONS)}); {config.name!r} has {', '.join(names)} "
            f"(missing {', '.join(missing)}). To compare your own conditions, read the run "
            "report's 'Conditions against ...' table, or run twice and use "
            "`dronecoach compare RUN_A RUN_B --out DIR`; for many seeds, a sweep with seeds."
        )


def cmd_claims(args: argparse.Namespace) -> int:
    from dronecoach.experiment import claims
    from dronecoach.experiment.config import load_config
    from dronecoach.experiment.protocol import check_inputs
    from dronecoach.output_folder import FolderLock, clear_outputs, prepare_folder
    from dronecoach.presets import PRESETS

    console = _console()
    out = Path(args.out)
    # Everything checkable is checked before the folder is created or written.
    config = load_config(args.experiment)
    _paper_conditions_or_refuse(config)
    seeds = parse_seeds(args.seeds)
    settings = executor_settings(args)
    base_dir = None if args.experiment in PRESETS else Path(args.experiment).resolve().parent
    check_inputs(config)
    spec = claims.claims_spec(config)
    if args.agents is not None:
        # The power analysis: its own outputs, the same folder checks and lock; --resume
        # reruns it whole (its runs are nested, not journaled per seed).
        from dronecoach.cli.power import POWER_OUTPUTS, cmd_power, parse_agents

        agents = parse_agents(args.agents)
        spec += f"\n# power analysis over agents = {agents}\n"
        prepare_folder(out, "claims", spec, POWER_OUTPUTS, args.force, args.resume)
        check_writable(out, 1 << 20)
        with FolderLock(out, "claims"):
            prepare_folder(out, "claims", spec, POWER_OUTPUTS, args.force, args.resume)
            clear_outputs(out, "claims", POWER_OUTPUTS)
            (out / claims.SPEC).write_text(spec)
            return cmd_power(args, config, seeds, console)
    prepare_folder(out, "claims", spec, claims.OUTPUTS, args.force, args.resume)
    check_writable(out, 1 << 20)
    with FolderLock(out, "claims"):
        resuming = prepare_folder(out, "claims", spec, claims.OUTPUTS, args.force, args.resume)
        if args.force:
            clear_outputs(out, "claims", claims.OUTPUTS)
        (out / claims.SPEC).write_text(spec)
        journal = out / claims.JOURNAL
        done = claims.read_journal(journal) if resuming else {}
        kept = [s for s in seeds if s in done]
        if resuming:
            console.print(f"resuming {out}: {len(kept)} of {len(seeds)} seeds already done")
        try:
            rows = _claims_with_progress(args, config, seeds, done, settings, base_dir, journal)
        except KeyboardInterrupt:
            finished = len(claims.read_journal(journal))
            console.print(
                f"[yellow]interrupted:[/] {finished} finished seeds are kept in {journal}; run "
                "the same command with --resume to finish",
                highlight=False,
            )
            return 130
        path = claims.write_claim_shares(rows, out, config.name, seeds)
    written = ", ".join(sorted(p.name for p in out.iterdir() if p.name in claims.OUTPUTS))
    console.print(
        f"{len(seeds)} seeds ({len(seeds) - len(kept)} run now); wrote {path.parent}/: "
        f"{written}, {claims.SPEC}",
        highlight=False,
    )
    return 0


def _claims_with_progress(args, config, seeds, done, settings, base_dir, journal) -> list[dict]:
    """Run the seeds not in `done`, each journaled as it finishes, under a progress bar of
    agents."""
    from dronecoach.cli.progress import agents_progress
    from dronecoach.experiment import claims

    per_seed = len(config.scenarios) * len(config.conditions) * config.agents
    todo = [s for s in seeds if s not in done]
    progress = agents_progress(_console(), args.no_progress)
    with progress, make_executor(*settings) as executor:
        bar = progress.add_task(f"{config.name}: {len(todo)} seeds", total=per_seed * len(todo))
        return claims.claims_across_seeds(
            config,
            seeds,
            executor,
            done=done,
            on_seed=lambda seed, rows: claims.append_journal(journal, seed, rows),
            on_agent=lambda _agent: progress.advance(bar),
            base_dir=base_dir,
        )
