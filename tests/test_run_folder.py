"""`dronecoach run` checks its folder before the work, keeps what it did, and resumes exactly."""

from __future__ import annotations

import csv
import io
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dronecoach.cli import main
from dronecoach.errors import UserError
from dronecoach.experiment import protocol
from dronecoach.experiment.config import parse_config
from dronecoach.experiment.run_folder import JOURNAL, RunFolder, read_journal
from dronecoach.output_folder import LOCK_NAME, FolderLock

TINY = """
name = "tiny"
seed = 7
agents = 3
episodes = 4
scenarios = ["open", "pillars"]
"""
WALL_COLUMNS = {"wall_seconds"}


def flat(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture
def tiny(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if any training starts."""

    def refuse(*a, **k):
        raise AssertionError("training started before the output folder was checked")

    monkeypatch.setattr(protocol, "run_experiment", refuse)


def table(path: Path) -> list[dict]:
    """A CSV without its wall-time columns (the only ones allowed to differ between runs)."""
    rows = list(csv.DictReader(io.StringIO(path.read_text())))
    return [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows]


def run(*argv: str) -> int:
    return main(["run", *argv, "--quiet"])


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("ref")
    (tmp / "tiny.toml").write_text(TINY)
    assert main(["run", str(tmp / "tiny.toml"), "--out", str(tmp / "out"), "--quiet"]) == 0
    return tmp / "out"


def test_out_that_is_a_file_is_refused_before_the_work(tiny, tmp_path, no_work, capsys):
    target = tmp_path / "passwd"
    target.write_text("root:x:0:0\n")
    assert run(str(tiny), "--out", str(target)) == 2
    assert "is a file, not a folder" in flat(capsys.readouterr().err)
    assert target.read_text() == "root:x:0:0\n"
    assert run(str(tiny), "--out", str(target / "sub")) == 2  # a file on the way there


@pytest.fixture
def tmpfs(tmp_path):
    """Mount a small tmpfs: `mount(size, ro=False)` -> its path; unmounted afterwards."""
    mounted = []

    def mount(size: str, ro: bool = False) -> Path:
        where = tmp_path / f"fs{len(mounted)}"
        where.mkdir()
        opts = f"size={size}" + (",ro" if ro else "")
        proc = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)], capture_output=True
        )
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here (needs root): {proc.stderr.decode().strip()}")
        mounted.append(where)
        return where

    yield mount
    for where in reversed(mounted):
        subprocess.run(["umount", "-l", str(where)], check=False)


def fill(folder: Path) -> Path:
    """Fill the file system of `folder` to the last byte."""
    filler = folder / "filler"
    with filler.open("wb", buffering=0) as f:
        for block in (65536, 1):
            try:
                while True:
                    f.write(b"\0" * block)
            except OSError:
                pass
    return filler


def test_read_only_file_system_is_refused_before_the_work(tiny, tmpfs, no_work, capsys):
    ro = tmpfs("1m", ro=True)
    assert run(str(tiny), "--out", str(ro / "run")) == 2
    assert "read-only file system" in flat(capsys.readouterr().err)


def test_full_file_system_is_refused_before_the_work(tiny, tmpfs, no_work, capsys):
    full = tmpfs("256k")
    fill(full)
    assert run(str(tiny), "--out", str(full / "run")) == 2
    assert "no space left on the device" in flat(capsys.readouterr().err)
    small = tmpfs("1m")  # writable, but smaller than what the run writes
    assert run(str(tiny), "--out", str(small / "run")) == 2
    err = flat(capsys.readouterr().err)
    assert "free, and this command writes about" in err and "free some space" in err


def test_disk_full_midway_keeps_finished_agents_and_resumes(tmp_path, tmpfs, uninterrupted):
    fs = tmpfs("16m")
    out = fs / "run"
    config = parse_config({"name": "tiny", "seed": 7, "agents": 3, "episodes": 4})
    filler = None
    with RunFolder.open(out, config) as folder:

        def on_agent(agent):
            nonlocal filler
            folder.record(agent)
            if folder.recorded == 5 and filler is None:
                filler = fill(fs)

        with pytest.raises(UserError, match=r"no space left on the device\. \d+ finished agents"):
            protocol.run_experiment(config, on_agent=on_agent, on_trainer=folder.save_trainer)
    kept, _ = read_journal(out / JOURNAL)
    assert len(kept["main"]) >= 5  # every agent recorded before the disk filled is there
    filler.unlink()
    (tmp_path / "tiny.toml").write_text(TINY)
    assert run(str(tmp_path / "tiny.toml"), "--out", str(out), "--resume") == 0
    for name in ("episodes.csv", "summary.csv"):
        assert table(out / name) == table(uninterrupted / name), name


def test_existing_run_is_refused_then_forced(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "channel_action.png").write_bytes(b"an earlier voice run's figure")
    (out / "notes.txt").write_text("mine")
    assert run(str(tiny), "--out", str(out)) == 2
    assert "already holds a run (channel_action.png)" in flat(capsys.readouterr().err)
    assert (out / "channel_action.png").exists()  # refused: nothing touched
    assert run(str(tiny), "--out", str(out), "--force") == 0
    assert not (out / "channel_action.png").exists()  # stale figure cleared
    assert (out / "notes.txt").read_text() == "mine"  # not ours: kept
    assert "channel_action" not in (out / "report.md").read_text()
    wrote = flat(capsys.readouterr().out)
    assert "learning_curves.png" in wrote and "execution_time.png" in wrote  # "Wrote ..." line


def test_interrupted_run_resumes_to_identical_tables(
    tiny, tmp_path, uninterrupted, monkeypatch, capsys
):
    out = tmp_path / "out"
    real = RunFolder.record_batch
    calls = {"n": 0}

    def record_then_interrupt(self, agents, phase="main"):
        # Serial batches (worker chunks) of 2, 2, 2 unadvised agents, then 5, 5, 5, 3 advised.
        if calls["n"] == 4:  # after the whole unadvised pool and 5 advised agents
            raise KeyboardInterrupt
        calls["n"] += 1
        real(self, agents, phase)

    monkeypatch.setattr(RunFolder, "record_batch", record_then_interrupt)
    assert run(str(tiny), "--out", str(out)) == 130
    said = flat(capsys.readouterr().out)
    assert "11 finished agents are kept" in said and "--resume" in said
    assert len(table(out / "episodes.csv")) == 11 * 4  # rows appended as the agents finished
    assert sorted(p.name for p in out.glob("trainer_*.npz")) == [
        "trainer_open.npz",
        "trainer_pillars.npz",
    ]  # saved as soon as chosen
    monkeypatch.setattr(RunFolder, "record_batch", real)
    with (out / JOURNAL).open("a") as f:
        f.write('0123abcd {"phase": "main", "scenario": "op')  # a line torn by a kill
    assert run(str(tiny), "--out", str(out)) == 2  # results there: refused without --resume
    capsys.readouterr()
    assert run(str(tiny), "--out", str(out), "--resume") == 0
    said = flat(capsys.readouterr().out)
    assert "11 agents already done (1 damaged journal lines dropped)" in said
    assert "13 agents (11 from before)" in said
    for name in ("episodes.csv", "summary.csv"):
        assert table(out / name) == table(uninterrupted / name), name
    for name in ("trainer_open.npz", "trainer_pillars.npz"):
        assert (out / name).read_bytes() == (uninterrupted / name).read_bytes()


def test_resume_with_another_config_is_refused(tiny, tmp_path, uninterrupted, capsys):
    out = tmp_path / "out"
    assert run(str(tiny), "--out", str(out)) == 0
    assert run(str(tiny), "--out", str(out), "--resume", "--seed", "8") == 2
    assert "different config (differs in: seed)" in flat(capsys.readouterr().err)
    assert table(out / "summary.csv") == table(uninterrupted / "summary.csv")


HOLD = textwrap.dedent(
    """
    import sys, time
    from dronecoach.output_folder import FolderLock
    with FolderLock(sys.argv[1], "run"):
        print("locked", flush=True)
        time.sleep(60)
    """
)


def test_second_process_on_a_locked_folder_is_refused(tiny, tmp_path, no_work, capsys):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert run(str(tiny), "--out", str(out)) == 2
        err = flat(capsys.readouterr().err)
        assert f"in use by process {holder.pid}" in err
        with pytest.raises(UserError, match=f"process {holder.pid}"):
            FolderLock(out, "sweep").__enter__()
    finally:
        holder.kill()
        holder.wait()
    with FolderLock(out) as lock:  # the kernel dropped the dead holder's lock: taken over
        assert lock.stale_pid == holder.pid
    assert not (out / LOCK_NAME).exists()  # released and removed


def test_stale_lock_file_of_a_dead_process_is_taken_over(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / LOCK_NAME).write_text(f"{dead.pid}\n")
    assert run(str(tiny), "--out", str(out)) == 0
    assert f"took over the lock of process {dead.pid}" in flat(capsys.readouterr().out)
    assert (out / "summary.csv").exists()


TRY = "import sys; from dronecoach.output_folder import FolderLock; FolderLock(sys.argv[1]).__enter__()"


def test_lock_is_reentrant_in_one_process(tmp_path):
    """A command that locks, then a library call that locks the same folder: the inner exit
    must not release the outer hold."""
    with FolderLock(tmp_path):
        with FolderLock(tmp_path):
            pass
        other = subprocess.run([sys.executable, "-c", TRY, str(tmp_path)], capture_output=True)
        assert other.returncode != 0 and f"process {os.getpid()}".encode() in other.stderr
    assert not (tmp_path / LOCK_NAME).exists()
    assert subprocess.run([sys.executable, "-c", TRY, str(tmp_path)]).returncode == 0


def test_step_limit_on_a_large_map_warns_in_the_cli_and_the_report(tmp_path, capsys):
    rows = ["." * 39 + "T", *["." * 40] * 38, "S" + "." * 39]
    (tmp_path / "big.txt").write_text("\n".join(rows) + "\n")
    exp = tmp_path / "big.toml"
    exp.write_text(
        'name = "big"\nseed = 1\nscenarios = ["big.txt", "open"]\nagents = 4\nepisodes = 10\n'
        '[[conditions]]\nname = "autonomous"\n'
    )
    assert run(str(exp), "--out", str(tmp_path / "out")) == 0
    said = flat(capsys.readouterr().out)
    assert "warning: the step limit (max_steps = 500) ended episodes" in said
    assert "Try max_steps = 2000" in said and " open " not in said.split("warning:")[1]
    report = flat((tmp_path / "out" / "report.md").read_text())
    assert (
        "**Warning:** the step limit (max_steps = 500)" in report and "max_steps = 2000" in report
    )
    # A limit that fits the map: no warning.
    exp.write_text(exp.read_text().replace("agents = 4", "agents = 4\nmax_steps = 2000"))
    assert run(str(exp), "--out", str(tmp_path / "fits")) == 0
    assert "warning" not in capsys.readouterr().out
    assert "Warning" not in (tmp_path / "fits" / "report.md").read_text()


KILL_AFTER = textwrap.dedent(
    """
    import os, signal, sys
    from dronecoach.cli import main
    from dronecoach.experiment.run_folder import RunFolder
    real, n = RunFolder.record_batch, int(sys.argv[1])
    def record_batch(self, agents, phase="main"):
        real(self, agents, phase)
        if self.recorded >= n:
            os.kill(os.getpid(), signal.SIGKILL)  # no cleanup of any kind
    RunFolder.record_batch = record_batch
    sys.exit(main(sys.argv[2:]))
    """
)


def test_run_killed_with_sigkill_resumes_on_two_workers(tiny, tmp_path, uninterrupted, capsys):
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", KILL_AFTER, "8", "run", str(tiny), "--out", str(out), "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == -9, proc.stderr
    dead = int((out / LOCK_NAME).read_text().split()[0])  # the killed process left its lock file
    with pytest.raises(ProcessLookupError):
        os.kill(dead, 0)
    kept, torn = read_journal(out / JOURNAL)
    assert len(kept["main"]) == 11 and torn == 0  # batches of 2, 2, 2, 5: killed after 11
    assert run(str(tiny), "--out", str(out), "--resume", "--workers", "2") == 0
    said = flat(capsys.readouterr().out)
    assert f"took over the lock of process {dead}" in said and "11 agents already done" in said
    for name in ("episodes.csv", "summary.csv"):
        assert table(out / name) == table(uninterrupted / name), name


TEAR_AT = textwrap.dedent(
    """
    import os, signal, sys
    from dronecoach.cli import main
    from dronecoach.experiment.run_folder import RunFolder
    cut = int(sys.argv[1])  # the journal byte at which the process dies, mid-write
    real = RunFolder._prepare
    class Torn:
        def __init__(self, f):
            self.f, self.written = f, f.tell()
        def write(self, text):
            data = text.encode()
            if self.written + len(data) > cut:
                self.f.write(data[: cut - self.written].decode(errors="ignore"))
                self.f.flush()
                os.kill(os.getpid(), signal.SIGKILL)
            self.written += len(data)
            return self.f.write(text)
        def __getattr__(self, name):
            return getattr(self.f, name)
    def prepare(self, force, resume):
        real(self, force, resume)
        self._journal = Torn(self._journal)
    RunFolder._prepare = prepare
    sys.exit(main(sys.argv[2:]))
    """
)


def test_sigkill_mid_write_at_random_bytes_resumes_exactly(tiny, tmp_path, uninterrupted):
    """Killed while writing the journal at random byte offsets (a torn batch, a torn line,
    a line boundary), the run resumes to the uninterrupted tables, again and again."""
    size = (uninterrupted / JOURNAL).stat().st_size
    rng = __import__("random").Random(20)
    out = tmp_path / "out"
    cuts = sorted(rng.randrange(1, size * 9 // 10) for _ in range(3))  # wall times vary
    for i, cut in enumerate(cuts):
        again = ["--resume"] if i else []
        cmd = [sys.executable, "-c", TEAR_AT, str(cut), "run", str(tiny), "--out", str(out)]
        proc = subprocess.run(
            [*cmd, "--quiet", *again], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == -9, proc.stderr
        _, torn = read_journal(out / JOURNAL)
        assert torn <= 1  # at most the line the kill tore
    assert run(str(tiny), "--out", str(out), "--resume") == 0
    for name in ("episodes.csv", "summary.csv"):
        assert table(out / name) == table(uninterrupted / name), name
    assert (out / JOURNAL).read_text().count("\n") == 24  # every agent once, nothing torn


def test_sigkill_at_random_times_resumes_exactly(tiny, tmp_path, uninterrupted):
    """SIGKILL from outside at random moments (start-up, learning, journaling, the report),
    then --resume: the tables are the uninterrupted run's."""
    rng = __import__("random").Random(16)
    for k in range(3):
        out = tmp_path / f"out{k}"
        cmd = [sys.executable, "-m", "dronecoach", "run", str(tiny), "--out", str(out), "--quiet"]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            proc.wait(timeout=rng.uniform(0.5, 4.0))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        finished = (out / "summary.csv").exists()
        if (out / "config.toml").exists():
            assert run(str(tiny), "--out", str(out), "--resume") == 0
        else:  # killed before the folder was started: nothing to resume, run it anew
            assert run(str(tiny), "--out", str(out), "--force") == 0
        for name in ("episodes.csv", "summary.csv"):
            assert table(out / name) == table(uninterrupted / name), (k, finished, name)


def test_the_command_line_process_writes_what_main_writes_and_exits_with_its_code(
    tiny, tmp_path, uninterrupted
):
    """`python -m dronecoach` (the console script's `command`: main, then a frozen exit)
    leaves every table and the journal whole, and exits 0, or 2 for a user error."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "dronecoach", "run", str(tiny), "--out", str(out), "--quiet"]
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    for name in ("episodes.csv", "summary.csv"):
        assert table(out / name) == table(uninterrupted / name), name
    _, torn = read_journal(out / JOURNAL)
    assert torn == 0 and (out / JOURNAL).read_text().count("\n") == 24
    again = subprocess.run(cmd, capture_output=True, text=True)  # the folder holds a run
    assert again.returncode == 2 and "--resume" in again.stderr


@pytest.mark.parametrize("kernel_copy", ["yes", "refused", "absent"])
def test_episode_rows_are_put_in_order_with_or_without_the_kernels_copy(
    tmp_path, monkeypatch, kernel_copy
):
    """finish_episodes copies runs of rows (merged where they lie together) by
    copy_file_range, or by reading and writing where the file system refuses it or the
    platform lacks it: the same bytes; a file shorter than its spans is an error, not a
    short table."""
    import errno

    from dronecoach.experiment import run_folder as rf

    if kernel_copy == "refused":

        def refuse(*a, **k):
            raise OSError(errno.EXDEV, "cross-device")

        monkeypatch.setattr(os, "copy_file_range", refuse, raising=False)
    elif kernel_copy == "absent":
        monkeypatch.delattr(os, "copy_file_range", raising=False)
    rng = np.random.default_rng(3)
    chunks = [
        bytes(rng.integers(97, 123, int(n), dtype=np.uint8)) for n in rng.integers(1, 5000, 60)
    ]
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.write_bytes(b"".join(chunks))
    starts = np.cumsum([0] + [len(c) for c in chunks])[:-1]
    spans = [(int(s), len(c)) for s, c in zip(starts, chunks, strict=True)]
    order = rng.permutation(len(spans))
    wanted = [spans[i] for i in sorted(order[:40])] + [spans[i] for i in order[40:]]
    assert len(rf._runs(wanted)) < len(wanted)  # runs merge
    with src.open("rb") as a, dst.open("wb") as b:
        for offset, size in rf._runs(wanted):
            rf._copy_span(a.fileno(), b.fileno(), offset, size)
    assert dst.read_bytes() == b"".join(src.read_bytes()[o : o + n] for o, n in wanted)
    with src.open("rb") as a, dst.open("wb") as b, pytest.raises(OSError, match="ends before"):
        rf._copy_span(a.fileno(), b.fileno(), src.stat().st_size - 10, 20)
