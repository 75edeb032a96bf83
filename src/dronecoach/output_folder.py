"""An output folder of `run`, `sweep`, `fit` or `claims`: checked before the work, and locked
while it runs.

`check_writable` makes sure the folder can be written (not a file, not read-only, room for
what the command writes) before any expensive work. `FolderLock` keeps a second process
off a folder in use. The lock is a POSIX record lock (`fcntl.lockf`) on `DIR/.dronecoach.lock`, which also holds
the owner's PID and command for the error message. The kernel drops such a lock when its process dies,
however it dies, so a lock file left by a killed process is simply taken over; and unlike
`flock`, a record lock is not inherited by forked worker processes, so workers that outlive
a killed driver never keep its folder locked.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import shutil
import time
from pathlib import Path

from dronecoach.errors import UserError

_ERRNO_WORDS = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
}


def disk_error(exc: OSError) -> str | None:
    """A user-facing reason for an OSError that the machine, not the code, caused."""
    return _ERRNO_WORDS.get(exc.errno or 0)


def _mb(n: float) -> str:
    return f"{n / 1e6:.1f} MB"


def check_writable(out: Path, need: int) -> None:
    """`out` is a folder (made if missing) that this process can write, with `need` bytes free;
    otherwise a UserError before any work."""
    for parent in (out, *out.parents):
        if parent.exists() and not parent.is_dir():
            raise UserError(f"--out {out}: {parent} is a file, not a folder; choose another --out")
        if parent.exists():
            break
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".dronecoach-probe-{os.getpid()}"
        with probe.open("wb") as f:
            f.write(b"\0" * 4096)
            f.flush()
            os.fsync(f.fileno())
        probe.unlink()
    except OSError as exc:
        why = disk_error(exc) or str(exc)
        raise UserError(
            f"cannot write the output folder {out}: {why}; choose another --out"
        ) from None
    free = shutil.disk_usage(out).free
    if free < need:
        raise UserError(
            f"{out}: {_mb(free)} free, and this command writes about {_mb(need)}; free some "
            "space or choose another --out"
        )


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


def _recorded_what(path: Path) -> str | None:
    """The command that holds the lock (`run`, `sweep`, ...), as its holder wrote it."""
    try:
        words = path.read_text().split()
    except OSError:
        return None
    return words[1] if len(words) > 1 else None


class FolderLock:
    """`with FolderLock(folder, "sweep"):` holds the folder or raises `FolderLocked`.

    A POSIX lock drops when its process closes *any* descriptor of the file, so nothing in a
    process that holds the lock may open `.dronecoach.lock` (`--force` never touches it).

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
        os.write(fd, f"{os.getpid()} {self.what}\n".encode())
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
        what = _recorded_what(self.path) or self.what  # the holder's command, not ours
        return FolderLocked(
            f"{self.folder} is in use by {who} (another dronecoach {what}); wait for it "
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


# The files that say which command a folder belongs to: a command refuses another's folder.
FOLDER_KINDS = {
    "run": ("agents.jsonl", "config.toml"),
    "sweep": ("store.sqlite", "sweep.toml"),
    "fit": ("fit.toml",),
    "claims": ("claims.toml",),
}


def prepare_folder(
    out: Path,
    what: str,
    spec_text: str,
    outputs: tuple[str, ...],
    force: bool = False,
    resume: bool = False,
    resume_changed: bool = False,
) -> bool:
    """Check a `claims` or `fit` output folder before any work, as `run` and `sweep` do.

    The folder's spec file (`FOLDER_KINDS[what][0]`) holds what it was made from: a folder of
    another command is refused; a folder that already holds this command's results is
    refused unless `resume` (finish it) or `force` (the command's own `outputs` and spec file
    are removed first, nothing else); a different spec is refused, also with `resume` unless
    `resume_changed` (a fit's store keeps every run, so an edited fit may reuse them).
    Writes nothing; returns True when resuming."""
    for kind, names in FOLDER_KINDS.items():
        if kind != what and any((out / n).exists() for n in names):
            raise UserError(f"{out} holds a dronecoach {kind}, not a {what}; choose another --out")
    spec = out / FOLDER_KINDS[what][0]
    used = spec.exists() or any((out / n).exists() for n in outputs)
    if not used:
        if resume:
            raise UserError(f"{out}: no {what} to resume here (no {spec.name})")
        return False
    if force:
        return False
    old = spec.read_text() if spec.exists() else None
    if old != spec_text and not (resume and resume_changed):
        also = ", --resume to reuse its finished runs" if resume_changed else ""
        raise UserError(
            f"{out} holds a {what} of another spec than this one ({spec.name} differs); "
            f"choose another --out, or pass --force to replace it{also}"
        )
    if not resume:
        raise UserError(
            f"{out} already holds this {what}; pass --resume to finish it or --force to "
            "replace it, or choose another --out"
        )
    return True


def clear_outputs(out: Path, what: str, outputs: tuple[str, ...]) -> None:
    """`--force`: remove exactly the files (and folders) `what` writes, nothing else."""
    for name in (FOLDER_KINDS[what][0], *outputs):
        path = out / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)
