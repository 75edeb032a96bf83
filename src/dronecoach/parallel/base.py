"""The executor interface: run a pure function over a list of picklable work items.

All executors return results in input order, call `on_done` as each item finishes (for
progress), and never change results: the work items carry their own seeds. A distributed
executor only has to implement `Executor.run`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

OnDone = Callable[[int, Any], None]


class Executor(ABC):
    """Maps `fn` over `items`; results come back in the order of `items`."""

    workers: int = 1
    # Whether the workers are forked from this process when they start (they then inherit
    # what it has loaded, e.g. the compiled kernel, instead of loading it each).
    forks: bool = False

    @abstractmethod
    def run(
        self, fn: Callable[[Any], Any], items: Sequence[Any], on_done: OnDone | None = None
    ) -> list[Any]:
        """Apply fn to every item; on_done(index, result) is called as each one finishes."""

    def start(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Callable[[], list[Any]]:
        """Begin fn over items; returns a function that waits for the results (in the order
        of items). An executor whose workers run beside this process returns at once, so the
        caller can work meanwhile; this default runs them now."""
        results = self.run(fn, items)
        return lambda: results

    def close(self) -> None:  # noqa: B027  (most executors hold nothing to release)
        """Release workers; the executor may not be used afterwards."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def chunked(items: Sequence[Any], n_chunks: int) -> list[list[Any]]:
    """Split items into at most n_chunks contiguous chunks of near-equal size."""
    if not items:
        return []
    size = math.ceil(len(items) / max(1, n_chunks))
    return [list(items[i : i + size]) for i in range(0, len(items), size)]
