"""Running a sweep: pools first, then runs, in chunks on any executor, into the store.

The driver skips every run the store already holds, ships the rest in chunks
(`run_jobs` is the worker side: it catches each run's exception, so one bad run is recorded
with its error and never stops its chunk or the sweep), and commits each finished chunk
before counting it done. Outputs are rebuilt from the store at the end, so a resumed sweep
writes exactly what an uninterrupted one would. The driver holds the folder's lock for the
whole pass, so a second sweep on the same folder is refused instead of redoing the work.
"""

from __future__ import annotations

import json
import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from dronecoach.errors import UserError
from dronecoach.experiment.protocol import build_channel, make_trainer, trainer_q
from dronecoach.experiment.tasks import AgentResult, AgentTask, agent_task, run_task
from dronecoach.output_folder import FolderLock, disk_error
from dronecoach.parallel import Executor
from dronecoach.parallel.local import SerialExecutor
from dronecoach.sweep.pools import pool_trainers
from dronecoach.sweep.spec import Plan, Run
from dronecoach.sweep.store import RunOutcome, Store, encode_episodes

MAX_CHUNK = 64


@dataclass(frozen=True)
class Job:
    """One run to do: its store key, its task, whether to keep its Q-table."""

    key: str
    task: AgentTask
    keep_q: bool = False


def train(job: Job) -> AgentResult:
    """The work of one job (a module-level function, so any worker can import it)."""
    return run_task(job.task)


def run_jobs(jobs: list[Job], train: Callable[[Job], AgentResult] = train) -> list[RunOutcome]:
    """Worker side: run each job, turning its exception into a failed outcome."""
    out = []
    for job in jobs:
        t0 = time.perf_counter()
        try:
            result = train(job)
            out.append(
                RunOutcome(
                    job.key,
                    encode_episodes(result.episodes),
                    None,
                    result.q if job.keep_q else None,
                    time.perf_counter() - t0,
                )
            )
        except Exception as exc:
            last = traceback.extract_tb(exc.__traceback__)[-1]
            where = f" ({Path(last.filename).name}:{last.lineno})" if last else ""
            out.append(
                RunOutcome(
                    job.key,
                    None,
                    f"{type(exc).__name__}: {exc}{where}",
                    None,
                    time.perf_counter() - t0,
                )
            )
    return out


@dataclass
class SweepSummary:
    """What a pass over a sweep did."""

    total: int
    skipped: int
    ran: int
    failed: int
    wall_seconds: float
    run_seconds: float  # planning + runs, without writing outputs
    outputs: dict[str, Path] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # a repaired store, a changed sweep


def chunk_size(n: int, workers: int, requested: int | None = None) -> int:
    """Runs per chunk: about 8 chunks per worker, at most MAX_CHUNK (progress, loss on crash)."""
    if requested:
        return requested
    return max(1, min(MAX_CHUNK, math.ceil(n / max(1, workers * 8))))


class _Progress:
    """A rich progress bar: runs done / total, rate, ETA, failures."""

    def __init__(self, total: int, enabled: bool, console: Console | None):
        self.failed = 0
        self.started = time.perf_counter()
        self._done = 0
        self._bar = Progress(
            TextColumn("[bold]sweep"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[rate]} runs/s"),
            TextColumn("[red]{task.fields[failed]} failed"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=console or Console(stderr=True),
            disable=not enabled,
        )
        self._task = self._bar.add_task("sweep", total=total, rate="-", failed=0)

    def __enter__(self) -> _Progress:
        self._bar.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._bar.__exit__(*exc)

    def advance(self, outcomes: list[RunOutcome]) -> None:
        self._done += len(outcomes)
        self.failed += sum(not o.ok for o in outcomes)
        elapsed = time.perf_counter() - self.started
        rate = f"{self._done / elapsed:.0f}" if elapsed > 0 else "-"
        self._bar.update(self._task, advance=len(outcomes), rate=rate, failed=self.failed)


def run_sweep(
    plan: Plan,
    out: Path,
    executor: Executor | None = None,
    *,
    progress: bool = True,
    console: Console | None = None,
    chunk: int | None = None,
    on_chunk: Callable[[list[RunOutcome]], None] | None = None,
    plots: bool = True,
    repair: bool = False,
    job_runner: Callable[[list[Job]], list[RunOutcome]] = run_jobs,
    what: str = "sweep",
) -> SweepSummary:
    """Do every run of the plan that the store in `out` lacks, then write the outputs.

    plots=False writes the tables and report.md without figures (benchmarks, quick checks).
    A damaged store raises `StoreDamaged` (which says what survives) unless `repair`, which
    keeps its verified rows and runs the rest again. `job_runner` is what executors run on
    each chunk of jobs (tests pass one that injects faults). `what` names the command's file
    in notes ("fit" when `dronecoach fit` runs the sweep).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out, "sweep"):
        return _run_sweep(
            plan,
            out,
            executor or SerialExecutor(),
            progress,
            console,
            chunk,
            on_chunk,
            plots,
            repair,
            job_runner,
            what,
        )


def expected_runs(plan: Plan) -> dict[str, str]:
    """Every store key the plan needs, named for a damage report (run index or pool agent)."""
    names: dict[str, str] = {}
    for n, pool in enumerate(plan.pools.values()):
        for i, member in enumerate(pool.members):
            names.setdefault(member, f"pool {n} agent {i}")
    for run in plan.runs:
        names.setdefault(run.key, f"run {run.index}")
    return names


def _plan_change(plan: Plan, store: Store, what: str = "sweep") -> str | None:
    """What changed since the plan this folder last ran, or None; records this plan."""
    keys = list(dict.fromkeys(r.key for r in plan.runs))
    before = store.meta("plan")
    store.set_meta("plan", json.dumps({"runs": len(plan.runs), "keys": keys}))
    if before is None:
        return None
    old = json.loads(before)
    added, removed = set(keys) - set(old["keys"]), set(old["keys"]) - set(keys)
    if not added and not removed:
        return None
    text = (
        f"the sweep differs from the one this folder last ran: {len(added)} distinct runs "
        f"added, {len(removed)} removed; runs.csv goes from {old['runs']} to {len(plan.runs)} runs"
    )
    if removed:
        text += f" (the removed runs keep their results in store.sqlite; run the old {what} "
        text += "file with --resume to list them again)"
    return text


def _run_sweep(
    plan, out, executor, progress, console, chunk, on_chunk, plots, repair, job_runner, what
) -> SweepSummary:
    from dronecoach.sweep.report import write_outputs

    t0 = time.perf_counter()
    with Store(out / "store.sqlite", expected_runs(plan), repair) as store:
        notes = [f"repaired {out / 'store.sqlite'}: {store.repaired}"] if store.repaired else []
        change = _plan_change(plan, store, what)
        if change:
            notes.append(change)
        for note in notes:
            (console or Console(stderr=True)).print(f"[yellow]note:[/] {note}", highlight=False)
        done = store.done()
        pool_jobs = [
            Job(member, agent_task(pool.config, pool.scenario, pool.condition, i), True)
            for pool in plan.pools.values()
            for i, member in enumerate(pool.members)
            if member not in done
        ]
        todo = list({r.key: r for r in plan.runs if r.key not in done}.values())
        total = len({r.key for r in plan.runs}) + sum(len(p.members) for p in plan.pools.values())
        skipped = total - len(pool_jobs) - len(todo)

        with _Progress(len(pool_jobs) + len(todo), progress, console) as bar:

            def record(outcomes: list[RunOutcome]) -> None:
                store.put(outcomes)
                bar.advance(outcomes)
                if on_chunk:
                    on_chunk(outcomes)

            def execute(jobs: list[Job]) -> None:
                if not jobs:
                    return
                size = chunk_size(len(jobs), executor.workers, chunk or plan.spec.chunk_size)
                chunks = [jobs[i : i + size] for i in range(0, len(jobs), size)]
                try:
                    executor.run(job_runner, chunks, lambda _i, outcomes: record(outcomes))
                except UserError:
                    raise
                except Exception as exc:
                    if type(exc).__name__ in ("BrokenProcessPool", "WorkerCrashedError"):
                        raise UserError(
                            f"a worker died ({type(exc).__name__}); every finished run is in "
                            f"{out / 'store.sqlite'}: run the sweep again with --resume to do the rest"
                        ) from None
                    raise

            execute(pool_jobs)

            trainers, pool_errors = pool_trainers(plan, store)
            channels: dict[str, object] = {}
            jobs: list[Job] = []
            blocked: list[RunOutcome] = []
            for run in todo:
                try:
                    job = _job(run, trainers, pool_errors, channels)
                except Exception as exc:  # a run that cannot even be set up is a failed run
                    why = str(exc) if isinstance(exc, _Blocked) else f"{type(exc).__name__}: {exc}"
                    blocked.append(RunOutcome(run.key, None, why))
                    continue
                jobs.append(job)
            if blocked:
                record(blocked)
            execute(jobs)
        failed = bar.failed
        run_seconds = time.perf_counter() - t0
        try:
            outputs = write_outputs(plan, store, out, plots=plots)
        except OSError as exc:
            raise UserError(
                f"cannot write the sweep's outputs in {out}: {disk_error(exc) or exc}; every run "
                "is in store.sqlite: free some space and run again with --resume to write them"
            ) from None
    return SweepSummary(
        total,
        skipped,
        len(pool_jobs) + len(todo),
        failed,
        time.perf_counter() - t0,
        run_seconds,
        outputs,
        notes,
    )


class _Blocked(Exception):
    """A run that cannot start (its trainer pool failed)."""


def _job(
    run: Run,
    trainers: dict[str, np.ndarray],
    pool_errors: dict[str, str],
    channels: dict[str, object],
) -> Job:
    """The job of one run: its trainer (from its pool or a file) and channel table."""
    trainer = channel = None
    if run.condition.advised:
        if run.pool is not None and run.pool in pool_errors:
            raise _Blocked(pool_errors[run.pool])
        q = (
            trainers[run.pool]
            if run.pool is not None
            else trainer_q(run.config, run.scenario, None)
        )
        trainer = make_trainer(run.config, q)
        ckey = json.dumps(run.config.channel.model_dump(mode="json"), sort_keys=True)
        if ckey not in channels:
            channels[ckey] = build_channel(run.config).channel.table()
        channel = channels[ckey]
    task = agent_task(run.config, run.scenario, run.condition, run.replicate, trainer, channel)
    return Job(run.key, task)
