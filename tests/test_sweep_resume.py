"""The result store never loses finished work; resumed sweeps equal uninterrupted ones."""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from sweep_faults import Faults, pool_keys, run_keys
from sweep_helpers import write_sweep

from dronecoach.cli.sweep import main as sweep_main
from dronecoach.errors import UserError
from dronecoach.parallel.local import ProcessExecutor, SerialExecutor
from dronecoach.sweep.runner import run_sweep
from dronecoach.sweep.spec import load_sweep
from dronecoach.sweep.store import RunOutcome, Store, encode_episodes

OUTPUTS = ("runs.csv", "cells.csv", "trainers.csv")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny sweep run once, uninterrupted, serially."""
    tmp = tmp_path_factory.mktemp("ref")
    plan = load_sweep(write_sweep(tmp))
    run_sweep(plan, tmp / "out", SerialExecutor(), progress=False)
    return {name: (tmp / "out" / name).read_text() for name in OUTPUTS}


def stored_rows(out) -> int:
    with sqlite3.connect(out / "store.sqlite") as db:
        return db.execute("SELECT count(*) FROM runs").fetchone()[0]


def test_driver_killed_midway_then_resumed(tmp_path, reference):
    sweep = write_sweep(tmp_path)
    out = tmp_path / "out"
    faults = Path(__file__).with_name("sweep_faults.py")  # the sweep command, killed after 4 chunks
    cmd = [sys.executable, str(faults), "4", str(sweep), "--out", str(out)]
    cmd += ["--executor", "serial", "--chunk-size", "2", "--no-progress"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert stored_rows(out) == 4 * 2  # exactly the committed chunks survive
    assert not (out / "runs.csv").exists()
    # Resume from the folder alone (the sweep file is not needed any more).
    assert sweep_main(["--resume", "--out", str(out), "--executor", "serial", "--no-progress"]) == 0
    for name in OUTPUTS:
        assert (out / name).read_text() == reference[name], name
    assert stored_rows(out) == 42 + 8


def test_failed_run_is_recorded_and_retried(tmp_path, reference):
    plan = load_sweep(write_sweep(tmp_path))
    out = tmp_path / "out"
    faults = Faults(fail=run_keys(plan, 20))
    summary = run_sweep(plan, out, SerialExecutor(), progress=False, job_runner=faults.runner())
    assert summary.failed == 1
    runs = (out / "runs.csv").read_text().splitlines()
    row = runs[1 + 20]
    assert ",failed,RuntimeError: injected failure" in row
    assert sum(",ok," in r for r in runs) == len(plan.runs) - 1  # the sweep went on
    assert "## Failed runs" in (out / "report.md").read_text()
    cells = (out / "cells.csv").read_text()
    assert cells != reference["cells.csv"]
    again = run_sweep(plan, out, SerialExecutor(), progress=False)
    assert again.ran == 1 and again.failed == 0
    for name in OUTPUTS:
        assert (out / name).read_text() == reference[name], name


def test_worker_death_then_resume_with_process_pool(tmp_path, reference):
    plan = load_sweep(write_sweep(tmp_path))
    out = tmp_path / "out"
    faults = Faults(die=run_keys(plan, 30))
    with ProcessExecutor(2) as ex, pytest.raises(UserError, match=r"worker died.*--resume"):
        run_sweep(plan, out, ex, progress=False, chunk=3, job_runner=faults.runner())
    kept = stored_rows(out)
    assert 8 <= kept < 50  # pools and some runs survived, not everything
    with ProcessExecutor(2) as ex:
        summary = run_sweep(plan, out, ex, progress=False, chunk=3)
    assert summary.skipped == kept and summary.failed == 0
    for name in OUTPUTS:
        assert (out / name).read_text() == reference[name], name


def test_rerun_skips_everything(tmp_path, reference):
    plan = load_sweep(write_sweep(tmp_path))
    out = tmp_path / "out"
    run_sweep(plan, out, SerialExecutor(), progress=False)
    again = run_sweep(plan, out, SerialExecutor(), progress=False)
    assert again.ran == 0 and again.skipped == 50
    assert (out / "runs.csv").read_text() == reference["runs.csv"]


def test_failure_never_overwrites_success(tmp_path):
    from dronecoach.learning.qlearning import EpisodeStats

    with Store(tmp_path / "s.sqlite") as store:
        store.put([RunOutcome("k", encode_episodes([EpisodeStats(env_return=1.5, steps=3)]))])
        store.put([RunOutcome("k", None, "boom"), RunOutcome("j", None, "first")])
        store.put([RunOutcome("j", None, "second")])
        got = store.get(["k", "j"])
    assert got["k"].ok and got["k"].episodes[0].env_return == 1.5
    assert got["j"].error == "second" and store_done_is(tmp_path, {"k"})


def store_done_is(tmp_path, keys) -> bool:
    with Store(tmp_path / "s.sqlite") as store:
        return store.done() == keys


def test_folder_with_another_sweep_is_refused(tmp_path):
    out = tmp_path / "out"
    a = write_sweep(tmp_path)
    b = write_sweep(
        tmp_path, (tmp_path / "sweep.toml").read_text().replace("seeds = 3", "seeds = 2"), "b.toml"
    )
    assert sweep_main([str(a), "--out", str(out), "--executor", "serial", "--no-progress"]) == 0
    assert sweep_main([str(b), "--out", str(out), "--executor", "serial", "--no-progress"]) == 2
    assert (
        sweep_main([str(b), "--out", str(out), "--executor", "serial", "--no-progress", "--resume"])
        == 0
    )
    assert len((out / "runs.csv").read_text().splitlines()) == 1 + 16 * 2


def test_dronecoach_cli_has_sweep(tmp_path):
    """`dronecoach sweep` through the main CLI."""
    from dronecoach.cli import main

    sweep = write_sweep(tmp_path)
    out = tmp_path / "out"
    assert (
        main(["sweep", str(sweep), "--out", str(out), "--executor", "serial", "--no-progress"]) == 0
    )
    assert (out / "cells.csv").exists()
    assert main(["sweep", "--out", str(tmp_path / "nothing"), "--resume"]) == 2


def test_failed_pool_agent_blocks_only_advised_runs(tmp_path, reference):
    plan = load_sweep(write_sweep(tmp_path))
    out = tmp_path / "out"
    faults = Faults(fail=pool_keys(plan, 1))
    summary = run_sweep(
        plan, out, SerialExecutor(), progress=False, plots=False, job_runner=faults.runner()
    )
    runs = (out / "runs.csv").read_text().splitlines()[1:]
    blocked = [r for r in runs if ",failed," in r]
    assert len(blocked) == 36 and all(
        "trainer pool" in r and "1 of 4 agents failed" in r for r in blocked
    )
    assert all(",0.0,0.0," in r for r in runs if ",ok," in r)  # unadvised runs went on
    assert summary.failed == 2 + 36  # agent 1 of both pools + every advised run (all distinct)
    run_sweep(plan, out, SerialExecutor(), progress=False)
    for name in OUTPUTS:
        assert (out / name).read_text() == reference[name], name
