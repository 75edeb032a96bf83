"""Same sweep, same numbers: serial, process pool and Ray (Ray tests are opt-in)."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from sweep_helpers import write_sweep

from dronecoach.cli.sweep import main as sweep_main
from dronecoach.errors import UserError
from dronecoach.parallel import make_executor
from dronecoach.parallel.local import ProcessExecutor, SerialExecutor
from dronecoach.sweep.runner import run_sweep
from dronecoach.sweep.spec import load_sweep

OUTPUTS = ("runs.csv", "cells.csv", "trainers.csv")
RAY_ENABLED = os.environ.get("DRONECOACH_RAY_TESTS") == "1"
# One token for every Ray instance of this module: a process keeps the first token it loads.
RAY_TOKEN = secrets.token_hex(32)
needs_ray = pytest.mark.skipif(
    not RAY_ENABLED,
    reason="Ray tests are opt-in: set DRONECOACH_RAY_TESTS=1 (starts a local cluster)",
)


@pytest.fixture(scope="module")
def serial_outputs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("serial")
    run_sweep(load_sweep(write_sweep(tmp)), tmp / "out", SerialExecutor(), progress=False)
    return {name: (tmp / "out" / name).read_text() for name in OUTPUTS}


def outputs_with(executor, tmp_path: Path, chunk: int | None = None) -> dict[str, str]:
    out = tmp_path / "out"
    run_sweep(load_sweep(write_sweep(tmp_path)), out, executor, progress=False, chunk=chunk)
    return {name: (out / name).read_text() for name in OUTPUTS}


def test_process_pool_matches_serial(tmp_path, serial_outputs):
    with ProcessExecutor(2) as ex:
        got = outputs_with(ex, tmp_path, chunk=5)
    assert got == serial_outputs
    assert got["runs.csv"].count(",ok,") == 48


def test_make_executor_kinds():
    assert isinstance(make_executor(1), SerialExecutor)
    assert isinstance(make_executor(2), ProcessExecutor)
    assert isinstance(make_executor(4, "serial"), SerialExecutor)
    assert make_executor(3, "process").workers == 3
    with pytest.raises(ValueError, match="unknown executor 'dask'"):
        make_executor(2, "dask")


def test_missing_ray_says_how_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(UserError, match=r"pip install 'dronecoach\[ray\]'"):
        make_executor(2, "ray")
    sweep = write_sweep(tmp_path)
    code = sweep_main(
        [str(sweep), "--out", str(tmp_path / "o"), "--executor", "ray", "--no-progress"]
    )
    assert code == 2
    assert "dronecoach[ray]" in capsys.readouterr().err


def test_address_needs_ray_executor(tmp_path):
    sweep = write_sweep(tmp_path)
    code = sweep_main([str(sweep), "--out", str(tmp_path / "o"), "--address", "127.0.0.1:1"])
    assert code == 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def loopback(monkeypatch) -> None:
    """Ray's loopback switch, set before anything imports ray: Ray reads
    RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER once, at import; without it the driver resolves 127.0.0.1 to
    the machine's address and waits for the cluster's GCS there for ever. Where an earlier test
    of this process already imported ray, the constant the variable sets is set instead."""
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    if "ray" in sys.modules:
        from ray._private import ray_constants

        monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", False)


@pytest.fixture
def ray_cluster(tmp_path, monkeypatch):
    """Our own one-node Ray cluster on 127.0.0.1, stopped by its process group (never `ray stop`)."""
    loopback(monkeypatch)
    pytest.importorskip("ray")
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="dcray-", dir="/tmp")  # Unix socket paths must stay short
    token = RAY_TOKEN
    env = {**os.environ, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_AUTH_TOKEN": token}
    ray_bin = Path(sys.executable).with_name("ray")
    cmd = [
        str(ray_bin),
        "start",
        "--head",
        "--block",
        "--node-ip-address=127.0.0.1",
        f"--port={port}",
        "--num-cpus=2",
        "--include-dashboard=false",
        "--disable-usage-stats",
        f"--temp-dir={temp}",
    ]
    log = (tmp_path / "ray.log").open("w")
    proc = subprocess.Popen(
        cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"ray start failed: {(tmp_path / 'ray.log').read_text()[-2000:]}")
            time.sleep(0.5)
        monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        monkeypatch.setenv("RAY_AUTH_TOKEN", token)
        yield f"127.0.0.1:{port}"
    finally:
        pgid = proc.pid  # start_new_session: the group holds only this cluster's processes
        for sig, wait in ((signal.SIGTERM, 2), (signal.SIGKILL, 10)):
            try:
                os.killpg(pgid, sig)
            except ProcessLookupError:
                break
            end = time.monotonic() + wait
            while time.monotonic() < end:
                proc.poll()
                try:
                    os.killpg(pgid, 0)
                except ProcessLookupError:
                    break
                time.sleep(0.2)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.ray
@needs_ray
def test_ray_cluster_matches_serial(ray_cluster, tmp_path, serial_outputs):
    import ray

    with make_executor(None, "ray", ray_cluster) as ex:
        assert ex.workers == 2
        got = outputs_with(ex, tmp_path, chunk=4)
    assert not ray.is_initialized()  # we disconnected; the fixture stops the cluster
    assert got == serial_outputs


@pytest.mark.ray
@needs_ray
def test_ray_local_instance_matches_serial(tmp_path, serial_outputs, monkeypatch):
    loopback(monkeypatch)
    import ray

    monkeypatch.setenv("RAY_AUTH_TOKEN", RAY_TOKEN)
    with make_executor(2, "ray") as ex:
        node_ip = ray.util.get_node_ip_address()
        got = outputs_with(ex, tmp_path)
    assert node_ip == "127.0.0.1"
    assert not ray.is_initialized()
    assert got == serial_outputs


TOKEN_PROBE = """
import json, os, stat
from dronecoach.parallel import make_executor
with make_executor(2, "ray") as ex:
    path = os.environ["RAY_AUTH_TOKEN_PATH"]
    mode = stat.S_IMODE(os.stat(path).st_mode)
    squares = ex.run(abs, [-1, -2, -3])
print(json.dumps({"path": path, "mode": mode, "squares": squares,
                  "after": os.path.exists(os.path.dirname(path)),
                  "env": os.environ.get("RAY_AUTH_TOKEN_PATH")}))
"""


@pytest.mark.ray
@needs_ray
def test_local_ray_keeps_its_token_in_a_temporary_file_and_removes_it(tmp_path):
    """Without a token of the user's, a local instance must not leave one under the home."""
    import json

    pytest.importorskip("ray")
    home = tmp_path / "home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")}
    env |= {"HOME": str(home), "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
    proc = subprocess.run(
        [sys.executable, "-c", TOKEN_PROBE], env=env, capture_output=True, text=True, timeout=180
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["squares"] == [1, 2, 3]
    assert got["path"].startswith(tempfile.gettempdir()) and got["mode"] == 0o600
    assert not got["after"] and got["env"] is None  # removed on close
    assert not (home / ".ray").exists()  # nothing left under the home
