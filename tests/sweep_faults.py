"""Fault injection for the sweep tests: failing runs, dying workers, a driver killed mid-sweep.

`Faults(...)` is a picklable `train` for `run_jobs`: pass `job_runner=faults.runner()` to
`run_sweep`. Process-pool workers are forked from the test process, so they import this module
as it is; a spawned worker (or Ray) would need `tests/` on its PYTHONPATH.

Run as a script it is the `dronecoach sweep` command whose driver SIGKILLs itself after
committing N chunks: `python tests/sweep_faults.py N SWEEP-ARGS...`.
"""

from __future__ import annotations

import os
import signal
import sys
from dataclasses import dataclass
from functools import partial

from dronecoach.sweep.runner import Job, run_jobs, train
from dronecoach.sweep.spec import Plan


@dataclass(frozen=True)
class Faults:
    """Jobs (by store key) that raise, and jobs whose worker process exits on the spot."""

    fail: frozenset[str] = frozenset()
    die: frozenset[str] = frozenset()

    def __call__(self, job: Job):
        if job.key in self.die:
            os._exit(17)
        if job.key in self.fail:
            raise RuntimeError("injected failure")
        return train(job)

    def runner(self):
        return partial(run_jobs, train=self)


def run_keys(plan: Plan, *indices: int) -> frozenset[str]:
    """The store keys of runs by index."""
    return frozenset(plan.runs[i].key for i in indices)


def pool_keys(plan: Plan, agent: int) -> frozenset[str]:
    """The store keys of agent `agent` of every trainer pool."""
    return frozenset(pool.members[agent] for pool in plan.pools.values())


def kill_after(chunks: int) -> None:
    """Make every run_sweep of this process SIGKILL its own driver after `chunks` commits."""
    import dronecoach.sweep.runner as runner

    real = runner.run_sweep

    def run_sweep(*args, **kwargs):
        committed = 0

        def on_chunk(_outcomes) -> None:
            nonlocal committed
            committed += 1
            if committed >= chunks:
                os.kill(os.getpid(), signal.SIGKILL)

        return real(*args, on_chunk=on_chunk, **kwargs)

    runner.run_sweep = run_sweep


if __name__ == "__main__":
    from dronecoach.cli.sweep import main

    kill_after(int(sys.argv[1]))
    sys.exit(main(sys.argv[2:]))
