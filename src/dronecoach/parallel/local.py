"""Executors on this machine: serial, and a pool of worker processes."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from dronecoach.parallel.base import Executor


class SerialExecutor(Executor):
    """Everything in this process, one item after another."""

    def run(self, fn, items, on_done=None):
        results = []
        for i, item in enumerate(items):
            result = fn(item)
            results.append(result)
            if on_done:
                on_done(i, result)
        return results


class ProcessExecutor(Executor):
    """A local pool of worker processes (concurrent.futures)."""

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        self._pool: ProcessPoolExecutor | None = None
        # The pool's default context: fork where it is the platform's first start method.
        method = multiprocessing.get_start_method(allow_none=True)
        self.forks = (method or multiprocessing.get_all_start_methods()[0]) == "fork"

    def _started(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers)
        return self._pool

    def run(self, fn, items, on_done=None):
        pool = self._started()
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        results: list[Any] = [None] * len(items)
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                i = futures[future]
                results[i] = future.result()
                if on_done:
                    on_done(i, results[i])
        return results

    def start(self, fn, items):
        pool = self._started()
        futures = [pool.submit(fn, item) for item in items]
        return lambda: [f.result() for f in futures]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
