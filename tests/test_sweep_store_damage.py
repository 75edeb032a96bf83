"""A damaged or shared sweep folder: clear errors that say what survives, and recovery."""

from __future__ import annotations

import contextlib
import os
import sqlite3
import subprocess
import sys
import textwrap

import pytest
from sweep_helpers import TINY, write_sweep

from dronecoach.cli.sweep import main as sweep_main
from dronecoach.errors import UserError
from dronecoach.parallel.local import SerialExecutor
from dronecoach.sweep.runner import run_sweep
from dronecoach.sweep.spec import load_sweep
from dronecoach.sweep.store import Store, StoreDamaged

OUTPUTS = ("runs.csv", "cells.csv", "trainers.csv")
ARGS = ["--executor", "serial", "--no-progress"]


def flat(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """The tiny sweep run once: its folder's store bytes and outputs."""
    tmp = tmp_path_factory.mktemp("ref")
    plan = load_sweep(write_sweep(tmp))
    run_sweep(plan, tmp / "out", SerialExecutor(), progress=False, plots=False)
    outputs = {name: (tmp / "out" / name).read_text() for name in OUTPUTS}
    return (tmp / "out" / "store.sqlite").read_bytes(), outputs


def damaged_folder(tmp_path, finished, damage):
    """A sweep folder holding the finished store, damaged by `damage(path)`."""
    store, _ = finished
    sweep = write_sweep(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    path = out / "store.sqlite"
    path.write_bytes(store)
    damage(path)
    return sweep, out


def rows_in(path) -> int:
    with sqlite3.connect(path) as db:
        return db.execute("SELECT count(*) FROM runs").fetchone()[0]


def truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 95 // 100])  # the last pages (and their rows) are gone


def garbage_in_middle(path):
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 3000] = os.urandom(3000)
    path.write_bytes(bytes(data))


def garbage_in_header(path):
    data = bytearray(path.read_bytes())
    data[:100] = b"\xde\xad\xbe\xef" * 25
    path.write_bytes(bytes(data))


def number_changed_by_hand(path):
    with sqlite3.connect(path) as db:
        key, episodes = db.execute(
            "SELECT key, episodes FROM runs WHERE status = 'ok' AND q IS NULL LIMIT 1"
        ).fetchone()
        db.execute(
            "UPDATE runs SET episodes = ? WHERE key = ?", (episodes.replace("[", "[9", 2), key)
        )


@pytest.mark.parametrize(
    "damage, survive",
    [
        (truncate, "some"),
        (garbage_in_middle, "some"),
        (garbage_in_header, "all"),
        (number_changed_by_hand, "all but one"),
    ],
)
def test_damaged_store_is_refused_then_repaired(tmp_path, finished, capsys, damage, survive):
    sweep, out = damaged_folder(tmp_path, finished, damage)
    assert sweep_main([str(sweep), "--out", str(out), *ARGS]) == 2
    err = flat(capsys.readouterr().err)
    assert "store.sqlite is damaged" in err and "--repair" in err, err
    assert "runs this sweep needs are intact and verified" in err
    if survive == "all but one":
        assert "49 of the 50 runs" in err and "1 rows fail their checksum" in err
    assert not (out / "runs.csv").exists()  # refused before any work

    assert sweep_main([str(sweep), "--out", str(out), *ARGS, "--repair"]) == 0
    said = flat(capsys.readouterr().err)
    assert "repaired" in said and "kept" in said
    kept = int(said.split("kept ")[1].split()[0])
    reran = int(said.split("done: ")[1].split()[0])
    assert kept + reran == 50  # every verified row kept, only the rest ran again
    if survive == "all":
        assert reran == 0
    elif survive == "all but one":
        assert reran == 1
    else:
        assert 0 < kept < 50
    assert (out / "store.sqlite.damaged").exists()  # the damaged file is kept, not deleted
    _, outputs = finished
    for name in OUTPUTS:
        assert (out / name).read_text() == outputs[name], name


def test_store_from_before_checksums_gets_them(tmp_path, finished):
    store, _ = finished
    path = tmp_path / "store.sqlite"
    path.write_bytes(store)
    with sqlite3.connect(path) as db:  # an old store: no checksum column
        db.execute("ALTER TABLE runs DROP COLUMN checksum")
    with Store(path) as s:
        assert len(s.done()) == rows_in(path) - 0
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT count(*) FROM runs WHERE checksum IS NULL").fetchone()[0] == 0
    with sqlite3.connect(path) as db:
        db.execute("UPDATE runs SET wall_seconds = wall_seconds + 1 WHERE rowid = 3")
    with pytest.raises(StoreDamaged, match="1 rows fail their checksum"):
        Store(path)


HOLD = textwrap.dedent(
    """
    import sys, time
    from dronecoach.output_folder import FolderLock
    with FolderLock(sys.argv[1], "sweep"):
        print("locked", flush=True)
        time.sleep(60)
    """
)


def test_second_sweep_on_a_locked_folder_is_refused(tmp_path, capsys):
    sweep = write_sweep(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert sweep_main([str(sweep), "--out", str(out), *ARGS]) == 2
        err = flat(capsys.readouterr().err)
        assert f"in use by process {holder.pid} (another dronecoach sweep)" in err
        assert not (out / "sweep.toml").exists() and not (out / "store.sqlite").exists()
    finally:
        holder.kill()
        holder.wait()
    assert sweep_main([str(sweep), "--out", str(out), *ARGS]) == 0  # the dead holder's lock
    assert f"took over the lock of process {holder.pid}" in flat(capsys.readouterr().err)


@pytest.mark.slow  # four sweep passes through the CLI, figures included (about 8 s)
def test_edited_sweep_file_resumed_updates_fingerprint_and_says_what_changed(tmp_path, capsys):
    sweep = write_sweep(tmp_path)
    out = tmp_path / "out"
    assert sweep_main([str(sweep), "--out", str(out), *ARGS]) == 0
    assert len((out / "runs.csv").read_text().splitlines()) == 1 + 48
    saved = out / "sweep.toml"
    old_line = saved.read_text().splitlines()[0]
    saved.write_text(saved.read_text().replace("seeds = 3", "seeds = 4"))  # the user edits it
    capsys.readouterr()
    assert sweep_main(["--resume", "--out", str(out), *ARGS]) == 0
    said = flat(capsys.readouterr().err)
    assert "was edited since the last pass; its fingerprint is now" in said
    assert "runs.csv goes from 48 to 64 runs" in said
    assert saved.read_text().splitlines()[0] != old_line
    assert len((out / "runs.csv").read_text().splitlines()) == 1 + 64
    # The folder accepts its own (edited) file, and refuses the original without --resume.
    assert sweep_main([str(saved), "--out", str(out), *ARGS]) == 0
    assert sweep_main([str(sweep), "--out", str(out), *ARGS]) == 2
    assert "holds a different sweep" in flat(capsys.readouterr().err)
    # With --resume the original runs again: the outputs shrink, and it says so.
    assert sweep_main([str(sweep), "--out", str(out), *ARGS, "--resume"]) == 0
    said = flat(capsys.readouterr().err)
    assert "runs.csv goes from 64 to 48 runs" in said and "keep their results" in said
    assert len((out / "runs.csv").read_text().splitlines()) == 1 + 48
    assert TINY  # the helper's sweep is the one edited above


def test_disk_full_midway_keeps_committed_runs_then_resumes(tmp_path, finished):
    """A sweep whose disk fills: a clear error, the committed chunks kept, resume finishes."""
    fs = tmp_path / "fs"
    fs.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(fs)])
    if mounted.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        plan = load_sweep(write_sweep(tmp_path))
        out = fs / "out"
        chunks = []

        def fill_after_two(outcomes):
            chunks.append(len(outcomes))
            if len(chunks) == 2:
                with (fs / "filler").open("wb", buffering=0) as f, contextlib.suppress(OSError):
                    while True:
                        f.write(b"\0" * 4096)

        with pytest.raises(UserError, match=r"cannot write .*store\.sqlite.*--resume"):
            run_sweep(
                plan,
                out,
                SerialExecutor(),
                progress=False,
                plots=False,
                chunk=4,
                on_chunk=fill_after_two,
            )
        (fs / "filler").unlink()
        with Store(out / "store.sqlite") as store:
            assert len(store.done()) >= sum(chunks)  # nothing committed was lost
        run_sweep(plan, out, SerialExecutor(), progress=False, plots=False)
        _, outputs = finished
        for name in OUTPUTS:
            assert (out / name).read_text() == outputs[name], name
    finally:
        subprocess.run(["umount", "-l", str(fs)], check=False)
