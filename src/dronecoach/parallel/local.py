"""Executors: run a pure function over a list of picklable work items, serially or in parallel.

All executors return results in input order, call `on_done` as each item finishes (for
progress), and never change results: the work items carry their own seeds. A distributed
executor only has to implement `Executor.run`.
"""

from __future__ import annotations

import math
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

OnDone = Callable[[int, Any], None]


class Executor(ABC):
    """Maps `fn` over `items`; results come back in the order of `items`."""

    workers: int = 1

    @abstractmethod
    def run(
        self, fn: Callable[[Any], Any], items: Sequence[Any], on_done: OnDone | None = None
    ) -> list[Any]:
        """Apply fn to every item; on_done(index, result) is called as each one finishes."""

    def close(self) -> None:  # noqa: B027  (most executors hold nothing to release)
        """Release workers; the executor may not be used afterwards."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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

    def run(self, fn, items, on_done=None):
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers)
        futures = {self._pool.submit(fn, item): i for i, item in enumerate(items)}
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

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None


EXECUTORS = ("serial", "process", "ray")


def make_executor(
    workers: int | None = 1, kind: str | None = None, address: str | None = None
) -> Executor:
    """An executor by kind; without a kind, serial for one worker and a process pool otherwise.

    kind "ray" runs on the Ray cluster at `address`, or on a private local one (127.0.0.1)
    when there is none; it needs the optional extra `dronecoach[ray]`.
    """
    if kind is None:
        kind = "serial" if (workers or 1) <= 1 else "process"
    if kind == "serial":
        return SerialExecutor()
    if kind == "process":
        return ProcessExecutor(workers)
    if kind == "ray":
        from dronecoach.parallel.ray import RayExecutor

        return RayExecutor(address=address, workers=workers)
    raise ValueError(f"unknown executor {kind!r}; known: {', '.join(EXECUTORS)}")


def chunked(items: Sequence[Any], n_chunks: int) -> list[list[Any]]:
    """Split items into at most n_chunks contiguous chunks of near-equal size."""
    if not items:
        return []
    size = math.ceil(len(items) / max(1, n_chunks))
    return [list(items[i : i + size]) for i in range(0, len(items), size)]
