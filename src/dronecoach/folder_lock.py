"""An exclusive lock on an output folder, so two processes never write one run or sweep.

The lock is a POSIX record lock (`fcntl.lockf`) on `DIR/.dronecoach.lock`, which also holds
the owner's PID for the error message. The kernel drops such a lock when its process dies,
however it dies, so a lock file left by a killed process is simply taken over; and unlike
`flock`, a record lock is not inherited by forked worker processes, so workers that outlive
a killed driver never keep its folder locked.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import time
from pathlib import Path

from dronecoach.errors import UserError

LOCK_NAME = ".dronecoach.lock"
_held: dict[Path, tuple[int, int]] = {}  # folder -> (fd, depth): re-entrant within a process


class FolderLocked(UserError):
    """Another live process holds the folder."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _recorded_pid(path: Path) -> int | None:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


class FolderLock:
    """`with FolderLock(folder, "sweep"):` holds the folder or raises `FolderLocked`.

    Re-entrant within one process (a command that locks, then calls a library function that
    locks the same folder). `stale_pid` is set when the lock file named a process that is gone.
    """

    def __init__(self, folder: Path, what: str = "run"):
        self.folder = Path(folder).resolve()
        self.what = what
        self.path = self.folder / LOCK_NAME
        self.stale_pid: int | None = None

    def __enter__(self) -> FolderLock:
        if self.folder in _held:
            fd, depth = _held[self.folder]
            _held[self.folder] = (fd, depth + 1)
            return self
        previous = _recorded_pid(self.path)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in (errno.EACCES, errno.EAGAIN):
                    raise
                raise self._locked() from None
            try:  # the holder we waited on may have removed the file: lock the current one
                if os.stat(self.path).st_ino == os.fstat(fd).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        if previous is not None and previous != os.getpid() and not _pid_alive(previous):
            self.stale_pid = previous
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        _held[self.folder] = (fd, 1)
        return self

    def _locked(self) -> FolderLocked:
        holder = None
        for _ in range(20):  # the holder may not have written its PID yet
            holder = _recorded_pid(self.path)
            if holder is not None:
                break
            time.sleep(0.05)
        who = f"process {holder}" if holder is not None else "another process"
        return FolderLocked(
            f"{self.folder} is in use by {who} (another dronecoach {self.what}); wait for it "
            "to finish or stop it, or choose another --out"
        )

    def __exit__(self, *exc: object) -> None:
        fd, depth = _held[self.folder]
        if depth > 1:
            _held[self.folder] = (fd, depth - 1)
            return
        del _held[self.folder]
        with contextlib.suppress(OSError):  # the lock is released on close all the same
            self.path.unlink(missing_ok=True)
        os.close(fd)
