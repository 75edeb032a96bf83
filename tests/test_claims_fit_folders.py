"""`claims` and `fit` treat their --out as `run` and `sweep` do: a used folder is refused
unless --resume or --force, a changed spec is refused, another command's folder is refused,
a locked folder names its holder, and resuming keeps what was finished."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import tomli_w

from dronecoach.cli import main
from dronecoach.output_folder import FolderLock

TINY = {
    "name": "tiny",
    "seed": 3,
    "scenarios": ["open"],
    "agents": 3,
    "episodes": 3,
    "max_steps": 40,
}


def said(capsys) -> str:
    """What the command printed on stderr, re-joined across rich's line wrapping."""
    return " ".join(capsys.readouterr().err.split())


def write(path: Path, data: dict) -> Path:
    path.write_text(tomli_w.dumps(data))
    return path


@pytest.fixture
def experiment(tmp_path) -> Path:
    return write(tmp_path / "tiny.toml", TINY)


def claims(experiment, out, *extra, seeds="0-1"):
    return main(
        ["claims", str(experiment), "--seeds", seeds, "--out", str(out), "--no-progress", *extra]
    )


def test_claims_twice_into_one_folder_is_refused_unless_resume_or_force(
    experiment, tmp_path, capsys
):
    out = tmp_path / "c"
    assert claims(experiment, out) == 0
    first = (out / "claims_by_seed.csv").read_bytes()
    assert "wrote" in said(capsys)
    assert claims(experiment, out) == 2
    err = said(capsys)
    assert "already holds this claims" in err and "--resume" in err and "--force" in err
    assert (out / "claims_by_seed.csv").read_bytes() == first  # untouched
    # --resume: both seeds are kept, none runs again; the tables are the same
    assert claims(experiment, out, "--resume") == 0
    assert "2 of 2 seeds already done" in said(capsys)
    assert (out / "claims_by_seed.csv").read_bytes() == first
    # --resume with one more seed runs only that seed
    assert claims(experiment, out, "--resume", seeds="0-2") == 0
    assert "2 of 3 seeds already done" in said(capsys)
    assert len({json.loads(x)["seed"] for x in (out / "claims_seeds.jsonl").open()}) == 3
    # --force replaces
    (out / "notes.txt").write_text("mine")
    assert claims(experiment, out, "--force") == 0
    assert (out / "claims_by_seed.csv").read_bytes() == first
    assert (out / "notes.txt").read_text() == "mine"  # --force removes only its own files


def test_claims_resumed_after_a_torn_journal_equals_a_fresh_run(experiment, tmp_path):
    fresh, torn = tmp_path / "fresh", tmp_path / "torn"
    assert claims(experiment, fresh) == 0
    assert claims(experiment, torn) == 0
    lines = (torn / "claims_seeds.jsonl").read_text().splitlines()
    (torn / "claims_seeds.jsonl").write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])
    (torn / "claims_by_seed.csv").unlink()
    assert claims(experiment, torn, "--resume") == 0
    assert (torn / "claims_by_seed.csv").read_bytes() == (fresh / "claims_by_seed.csv").read_bytes()
    assert (torn / "claims_share.md").read_bytes() == (fresh / "claims_share.md").read_bytes()


def test_claims_refuses_a_changed_experiment_and_other_commands_folders(
    experiment, tmp_path, capsys
):
    out = tmp_path / "c"
    assert claims(experiment, out) == 0
    other = write(tmp_path / "other.toml", {**TINY, "episodes": 4})
    capsys.readouterr()
    assert claims(other, out, "--resume") == 2
    assert "another spec" in said(capsys)
    run_dir = tmp_path / "r"
    run_dir.mkdir()
    (run_dir / "config.toml").write_text("name = 'x'\n")
    assert claims(experiment, run_dir, "--force") == 2
    assert "holds a dronecoach run" in said(capsys)
    assert claims(experiment, tmp_path / "nothing", "--resume") == 2
    assert "no claims to resume" in said(capsys)


def test_claims_validates_before_touching_the_folder(tmp_path, capsys):
    bad = write(tmp_path / "bad.toml", {**TINY, "agents": 0})
    out = tmp_path / "never"
    assert claims(bad, out) == 2
    assert claims(tmp_path / "tiny.toml", out, seeds="3-1") == 2
    assert not out.exists()


def test_a_locked_claims_folder_names_its_holder(experiment, tmp_path, capsys):
    out = tmp_path / "c"
    out.mkdir()
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from dronecoach.output_folder import FolderLock\n"
            f"with FolderLock({str(out)!r}, 'claims'):\n"
            "    print('held', flush=True); time.sleep(30)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        assert claims(experiment, out) == 2
        assert f"process {holder.pid} (another dronecoach claims)" in said(capsys)
    finally:
        holder.kill()
        holder.wait()


# -- fit -----------------------------------------------------------------------------------------
FIT = {"name": "t", "base": TINY, "time_weight": 0.0, "axes": {"max_steps": [20, 40]}}


def fit(file, out, *extra):
    return main(["fit", str(file), "--out", str(out), "--no-progress", *extra])


def test_fit_folder_resume_force_and_a_changed_fit(tmp_path, capsys):
    file = write(tmp_path / "fit.toml", FIT)
    out = tmp_path / "f"
    assert fit(file, out) == 0
    report = (out / "settings.csv").read_bytes()
    capsys.readouterr()
    assert fit(file, out) == 2
    assert "already holds this fit" in said(capsys)
    assert fit(file, out, "--resume") == 0
    assert (out / "settings.csv").read_bytes() == report
    edited = write(tmp_path / "fit2.toml", {**FIT, "axes": {"max_steps": [20]}})
    capsys.readouterr()
    assert fit(edited, out) == 2
    err = said(capsys)
    assert "another spec" in err and "--resume to reuse" in err
    assert fit(edited, out, "--resume") == 0
    err = said(capsys)
    assert "run the old fit file with --resume" in err and "old sweep file" not in err
    assert fit(file, out, "--force") == 0
    assert (out / "settings.csv").read_bytes() == report


def test_fit_validates_before_touching_the_folder(tmp_path, capsys):
    bad = write(tmp_path / "bad.toml", {**FIT, "axes": {"max_stepz": [1]}})
    out = tmp_path / "never"
    assert fit(bad, out) == 2
    assert not out.exists()


def test_lock_message_names_the_holders_command(tmp_path):
    out = tmp_path / "x"
    out.mkdir()
    code = (
        "import sys, time; from dronecoach.output_folder import FolderLock\n"
        f"with FolderLock({str(out)!r}, 'sweep'):\n"
        "    print('held', flush=True); time.sleep(30)"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(Exception) as refused, FolderLock(out, "run"):
            pass
        assert "another dronecoach sweep" in str(refused.value)
    finally:
        holder.kill()
        holder.wait()
    assert os.path.exists(out) and time.time()
