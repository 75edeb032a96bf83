"""`dronecoach teach` as a person runs it: URL with token on 127.0.0.1, Ctrl-C saves the
session, a restart leaves the saved session readable, mistakes exit 2 before anything starts."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from dronecoach.cli import main
from dronecoach.core import build_table, load_scenario
from dronecoach.experiment.results import EPISODE_COLUMNS
from dronecoach.learning.trainer import load_q

pytest.importorskip("fastapi")


def start(out: Path, *extra: str) -> tuple[subprocess.Popen, str, str]:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from dronecoach.cli import main; sys.exit(main())",
            "teach",
            "--port",
            "0",
            "--out",
            str(out),
            "--no-baseline",
            "--scenario",
            "open",
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    line = proc.stdout.readline()
    m = re.search(r"(http://127\.0\.0\.1:\d+)/\?token=(\S+)", line)
    assert m, line + proc.stderr.read()
    return proc, m.group(1), m.group(2)


def stop(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGINT)
    # Ctrl-C saves at once, then waits for a recogniser still warming up (the default is
    # Whisper: import, load, one decode; several seconds on a loaded machine) before exiting.
    out, err = proc.communicate(timeout=90)
    assert proc.returncode == 0, err
    return out


def assert_loopback_only(port: int) -> None:
    """The port answers on 127.0.0.1 only, not on this machine's outward address."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.connect(("10.255.255.255", 1))  # UDP: picks the outgoing address, sends nothing
        lan = probe.getsockname()[0]
    if not lan.startswith("127."):
        with pytest.raises(OSError):
            socket.create_connection((lan, port), timeout=1).close()


@pytest.mark.slow  # two server processes, each saving a report: about 7-11 s
def test_teach_serves_saves_and_survives_a_restart(tmp_path):
    proc, base, token = start(tmp_path)
    try:
        assert_loopback_only(int(base.rsplit(":", 1)[1]))
        auth = {"X-Dronecoach-Token": token}
        assert httpx.post(f"{base}/api/control", json={"action": "resume"}).status_code == 403
        httpx.post(f"{base}/api/advice", json={"command": "forward"}, headers=auth)
        httpx.post(f"{base}/api/control", json={"action": "resume", "speed": 1000}, headers=auth)
        t0 = time.monotonic()
        while httpx.get(f"{base}/api/state", headers=auth).json()["episode"] < 2:
            assert time.monotonic() - t0 < 20
            time.sleep(0.05)
        page = httpx.get(f"{base}/?token={token}")
        assert page.status_code == 200 and "dronecoach" in page.text
    finally:
        out = stop(proc)
    (folder,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    wrote = out.strip().splitlines()[-1]
    assert wrote.startswith("wrote ")
    for p in folder.iterdir():  # every file of the session is named in the "wrote" line
        assert p.name in wrote, (p.name, wrote)
    # A second server on the same --out: a new session folder; the first stays as it was.
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    proc, base, token = start(tmp_path)
    stop(proc)
    assert len([p for p in tmp_path.iterdir() if p.is_dir()]) == 2
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    rows = (folder / "episodes.csv").read_text().splitlines()
    assert rows[0].split(",") == list(EPISODE_COLUMNS) and len(rows) >= 3
    q = load_q(folder / "q.npz", build_table(load_scenario("open")))
    assert np.any(q != 0)
    log = [json.loads(line) for line in (folder / "advice.jsonl").read_text().splitlines()]
    assert log[0]["command"] == "forward" and log[0]["status"] == "applied"
    report = (folder / "report.md").read_text()
    assert "Episodes of the taught agent" in report and "| api | applied | 1 |" in report


@pytest.mark.slow  # three server processes
@pytest.mark.parametrize(
    "sig, delay", [(signal.SIGINT, 0.0), (signal.SIGINT, 0.3), (signal.SIGTERM, 0.1)]
)
def test_a_signal_during_start_up_still_saves_and_exits(tmp_path, sig, delay):
    """Ctrl-C (or SIGTERM) while the server starts and the recogniser warms up in its helper
    thread: the process saves the session and exits instead of hanging on the warm-up."""
    proc, _, _ = start(tmp_path)
    time.sleep(delay)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=90)
    assert proc.returncode == 0, err
    assert out.strip().splitlines()[-1].startswith("wrote ")


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scenario", "nowhere"], "unknown scenario"),
        (["--lang", "fr"], "unknown language"),
        (["--speed", "0"], "speed"),
        (["--takes", "0"], "--takes"),
        (["--max-takes", "0"], "--max-takes"),
        (["--port", "70000"], "--port"),
    ],
)
def test_teach_mistakes_exit_2_with_a_message(args, message, capsys, tmp_path):
    assert main(["teach", "--out", str(tmp_path), *args]) == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing started, nothing written


def test_teach_port_in_use_is_a_user_error(capsys, tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["teach", "--port", str(port), "--out", str(tmp_path)]) == 2
    assert "cannot listen" in capsys.readouterr().err
