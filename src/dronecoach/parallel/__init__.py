"""Parallel maps for agent tasks and sweep chunks: serial, local processes, or Ray."""

from __future__ import annotations

from dronecoach.parallel.base import Executor, chunked

EXECUTORS = ("serial", "process", "ray")


def check_executor(kind: str | None, workers: int | None) -> None:
    """The executor settings, checked before any folder is touched or anything is started: a
    known kind, workers >= 1, and Ray installed for "ray" (found without importing it)."""
    from dronecoach.errors import UserError

    if kind is not None and kind not in EXECUTORS:
        raise UserError(f"unknown executor {kind!r}; known: {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if kind == "ray":
        import importlib.util

        from dronecoach.parallel.ray import MISSING

        if importlib.util.find_spec("ray") is None:
            raise UserError(MISSING)


def make_executor(
    workers: int | None = 1, kind: str | None = None, address: str | None = None
) -> Executor:
    """An executor by kind; without a kind, serial for one worker and a process pool otherwise.

    kind "ray" runs on the Ray cluster at `address`, or on a private local one (127.0.0.1)
    when there is none; it needs the optional extra `dronecoach[ray]`.
    """
    if kind is None:
        kind = "serial" if (workers or 1) <= 1 else "process"
    if kind in ("serial", "process"):
        from dronecoach.parallel.local import ProcessExecutor, SerialExecutor

        return SerialExecutor() if kind == "serial" else ProcessExecutor(workers)
    if kind == "ray":
        from dronecoach.parallel.ray import RayExecutor

        return RayExecutor(address=address, workers=workers)
    raise ValueError(f"unknown executor {kind!r}; known: {', '.join(EXECUTORS)}")


__all__ = ["EXECUTORS", "Executor", "check_executor", "chunked", "make_executor"]
