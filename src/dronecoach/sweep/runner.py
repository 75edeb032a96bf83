"""Running a sweep: pools first, then runs, in chunks on any executor, into the store.

The driver skips every run the store already holds, ships the rest in chunks
(`run_jobs` is the worker side: it catches each run's exception, so one bad run is recorded
with its error and never stops its chunk or the sweep), and commits each finished chunk
before counting it done. Outputs are rebuilt from the store at the end, so a resumed sweep
writes exactly what an uninterrupted one would.

Fault injection for tests (`DRONECOACH_SWEEP_FAULTS`, comma separated): `fail:I` makes run I
raise, `pool_fail:I` makes agent I of every trainer pool raise, `die:I` makes the process
running run I exit at once (a dying worker), `kill_after:N` makes the driver SIGKILL itself
after committing N chunks (a crashed driver).
"""

from __future__ import annotations

import json
import math
import os
import signal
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
from dronecoach.experiment.tasks import AgentTask, agent_task, run_task
from dronecoach.parallel import Executor
from dronecoach.parallel.local import SerialExecutor
from dronecoach.sweep.pools import pool_trainers
from dronecoach.sweep.spec import Plan, Run
from dronecoach.sweep.store import RunOutcome, Store, encode_episodes

FAULTS_ENV = "DRONECOACH_SWEEP_FAULTS"
MAX_CHUNK = 64


@dataclass(frozen=True)
class Job:
    """One run to do: its store key, its task, whether to keep its Q-table, a test fault."""

    key: str
    task: AgentTask
    keep_q: bool = False
    fault: str | None = None


def run_jobs(jobs: list[Job]) -> list[RunOutcome]:
    """Worker side: run each job, turning its exception into a failed outcome."""
    out = []
    for job in jobs:
        t0 = time.perf_counter()
        try:
            if job.fault == "die":
                os._exit(17)
            if job.fault == "fail":
                raise RuntimeError("injected failure")
            result = run_task(job.task)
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


def _faults() -> tuple[dict[int, str], int | None]:
    spec = os.environ.get(FAULTS_ENV, "")
    per_run: dict[int, str] = {}
    kill_after = None
    for item in filter(None, (s.strip() for s in spec.split(","))):
        kind, _, value = item.partition(":")
        if kind == "kill_after":
            kill_after = int(value)
        elif kind in ("fail", "die"):
            per_run[int(value)] = kind
        elif kind == "pool_fail":
            per_run[-1 - int(value)] = "fail"  # pool agent i of every pool: key -1 - i
        else:
            raise ValueError(f"{FAULTS_ENV}: unknown fault {item!r}")
    return per_run, kill_after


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
) -> SweepSummary:
    """Do every run of the plan that the store in `out` lacks, then write the outputs.

    plots=False writes the tables and report.md without figures (benchmarks, quick checks).
    """
    from dronecoach.sweep.report import write_outputs

    executor = executor or SerialExecutor()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    faults, kill_after = _faults()
    committed = 0

    with Store(out / "store.sqlite") as store:
        done = store.done()
        pool_jobs = [
            Job(
                member,
                agent_task(pool.config, pool.scenario, pool.condition, i),
                True,
                faults.get(-1 - i),
            )
            for pool in plan.pools.values()
            for i, member in enumerate(pool.members)
            if member not in done
        ]
        todo = list({r.key: r for r in plan.runs if r.key not in done}.values())
        total = len({r.key for r in plan.runs}) + sum(len(p.members) for p in plan.pools.values())
        skipped = total - len(pool_jobs) - len(todo)

        with _Progress(len(pool_jobs) + len(todo), progress, console) as bar:

            def record(outcomes: list[RunOutcome]) -> None:
                nonlocal committed
                store.put(outcomes)
                bar.advance(outcomes)
                committed += 1
                if on_chunk:
                    on_chunk(outcomes)
                if kill_after is not None and committed >= kill_after:
                    os.kill(os.getpid(), signal.SIGKILL)

            def execute(jobs: list[Job]) -> None:
                if not jobs:
                    return
                size = chunk_size(len(jobs), executor.workers, chunk or plan.spec.chunk_size)
                chunks = [jobs[i : i + size] for i in range(0, len(jobs), size)]
                try:
                    executor.run(run_jobs, chunks, lambda _i, outcomes: record(outcomes))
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
                    job = _job(run, trainers, pool_errors, channels, faults)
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
        outputs = write_outputs(plan, store, out, plots=plots)
    return SweepSummary(
        total,
        skipped,
        len(pool_jobs) + len(todo),
        failed,
        time.perf_counter() - t0,
        run_seconds,
        outputs,
    )


class _Blocked(Exception):
    """A run that cannot start (its trainer pool failed)."""


def _job(
    run: Run,
    trainers: dict[str, np.ndarray],
    pool_errors: dict[str, str],
    channels: dict[str, object],
    faults: dict[int, str],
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
    return Job(run.key, task, fault=faults.get(run.index))
