"""The deep protocol with one agent per task: serial, a local process pool and Ray give the same
seeded results; each finished agent is kept as it arrives, so a resumed run finishes an
interrupted one with the same numbers; bad executor settings are refused before any folder."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_sweep_executors import needs_ray, ray_cluster  # noqa: F401  (a fixture)

from dronecoach.cli import main
from dronecoach.deep.config import parse_deep_config
from dronecoach.errors import UserError

pytest.importorskip("torch", reason="the deep extra (PyTorch) is not installed")

TINY = {
    "name": "deep-tasks",
    "seed": 3,
    "scenarios": ["tiny"],
    "agents": 2,
    "conditions": ["autonomous", "policy_shaping", "reward_shaping"],
    "deep": {
        "steps": 240,
        "eval_every": 120,
        "eval_episodes": 2,
        "test_episodes": 2,
        "time_limit": 4.0,
        "trainer_agents": 2,
        "trainer_episodes": 5,
    },
}


def config(trainer: str = "lifted"):
    data = json.loads(json.dumps(TINY))
    data["deep"]["trainer"] = trainer
    return parse_deep_config(data)


def timeless(x):
    """A run's content without its wall-clock times (the only thing an executor may change)."""
    if isinstance(x, dict):
        return {k: timeless(v) for k, v in x.items() if k != "wall_s"}
    if isinstance(x, list):
        return [timeless(v) for v in x]
    return x


def outputs(out: Path) -> dict[str, object]:
    """Every run file (JSON without times; networks as bytes) of a finished deep run."""
    got: dict[str, object] = {}
    for p in sorted((out / "runs").iterdir()):
        got[p.name] = p.read_bytes() if p.suffix == ".pt" else timeless(json.loads(p.read_text()))
    return got


def run(out: Path, trainer: str = "lifted", **kw) -> dict:
    from dronecoach.deep.experiment import run_experiment

    return run_experiment(config(trainer), out, echo=lambda line: None, **kw)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The serial run of each trainer kind, once for the module."""
    done = {}
    for trainer in ("lifted", "deep"):
        out = tmp_path_factory.mktemp(f"serial-{trainer}")
        run(out, trainer, executor="serial")
        done[trainer] = outputs(out)
    return done


@pytest.mark.parametrize("trainer", ["lifted", "deep"])
def test_a_local_process_pool_gives_the_serial_results(tmp_path, serial, trainer):
    got = run(tmp_path / "pool", trainer, workers=2, executor="process")
    assert got["ran"] == 6
    mine = outputs(tmp_path / "pool")
    assert mine == serial[trainer]
    names = sorted(mine)
    assert len([n for n in names if n.endswith(".json")]) == 6
    if trainer == "deep":  # the autonomous agents' networks came back from the workers
        assert [n for n in names if n.endswith(".pt")] == [
            "tiny_autonomous_0.pt",
            "tiny_autonomous_1.pt",
        ]
    advised = mine["tiny_policy_shaping_0.json"]
    assert sum(e["advice"] for e in advised["episodes"]) > 0  # the trainer reached the task


def test_an_interrupted_parallel_run_keeps_its_finished_agents_and_resumes_to_the_same(
    tmp_path, serial
):
    from dronecoach.deep.experiment import run_experiment

    out = tmp_path / "cut"
    seen: list[str] = []

    def interrupt(line: str) -> None:  # as Ctrl-C arriving after the first agent finished
        if " agents to train " in line:  # the opening line, before any agent
            return
        seen.append(line)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_experiment(config(), out, echo=interrupt, workers=2, executor="process")
    kept = sorted(p.name for p in (out / "runs").glob("*.json"))
    assert len(kept) == 1 and len(seen) == 1  # journaled as it arrived; nothing else claimed
    assert not (out / "summary.csv").exists()
    stamp = (out / "runs" / kept[0]).stat().st_mtime_ns
    with pytest.raises(UserError, match="already holds a run"):
        run(out, workers=2, executor="process")
    done = run(out, resume=True, workers=2, executor="process")
    assert (done["before"], done["ran"]) == (1, 5)
    assert (out / "runs" / kept[0]).stat().st_mtime_ns == stamp  # not run again
    assert outputs(out) == serial["lifted"]
    assert (out / "summary.csv").exists()


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"executor": "threads"}, "unknown executor 'threads'"),
        ({"workers": 0, "executor": "process"}, "--workers must be >= 1"),
    ],
)
def test_bad_executor_settings_are_refused_before_any_folder(tmp_path, kw, message):
    out = tmp_path / "never"
    with pytest.raises(UserError, match=message):
        run(out, **kw)
    assert not out.exists()


def test_without_ray_the_error_says_how_to_install_and_no_folder_is_made(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setitem(sys.modules, "ray", None)  # find_spec("ray") is None: not installed
    out = tmp_path / "never"
    with pytest.raises(UserError, match=r"pip install 'dronecoach\[ray\]'"):
        run(out, executor="ray")
    assert main(["run", "deep-quick", "--out", str(out), "--executor", "ray"]) == 2
    assert "dronecoach[ray]" in capsys.readouterr().err
    assert not out.exists()


def test_a_used_folder_is_refused_before_the_executor_starts(tmp_path, monkeypatch):
    out = tmp_path / "used"
    out.mkdir()
    (out / "summary.csv").write_text("x")

    def refuse(*a, **k):
        raise AssertionError("an executor was made for a folder that is refused")

    monkeypatch.setattr("dronecoach.parallel.make_executor", refuse)
    with pytest.raises(UserError, match="already holds a run"):
        run(out, workers=2, executor="process")
    assert sorted(p.name for p in out.iterdir()) == ["summary.csv"]


@pytest.mark.ray
@needs_ray
def test_a_ray_cluster_gives_the_serial_results(ray_cluster, tmp_path, serial):  # noqa: F811
    """A real one-node Ray cluster on 127.0.0.1 (its own processes, stopped by the fixture):
    each agent one Ray task, through `dronecoach run --executor ray --address`."""
    import ray

    for trainer in ("lifted", "deep"):
        exp = tmp_path / f"{trainer}.toml"
        exp.write_text(config(trainer).to_toml())
        out = tmp_path / f"ray-{trainer}"
        argv = ["run", str(exp), "--out", str(out), "--quiet"]
        assert main([*argv, "--executor", "ray", "--address", ray_cluster]) == 0
        assert not ray.is_initialized()  # disconnected; the cluster is the fixture's
        assert outputs(out) == serial[trainer]


def test_sac_runs_in_the_protocol_with_both_trainers_the_same_on_any_executor(tmp_path):
    """agent = "sac": continuous commands; the lifted trainer's command and the best autonomous
    SAC actor's (its mean action's nearest command) are executed as unit set-points."""
    data = json.loads(json.dumps(TINY))
    data["conditions"] = ["autonomous", "policy_shaping"]
    data["deep"].update(agent="sac", trainer="deep", steps=200, eval_every=100)
    from dronecoach.deep.experiment import run_experiment

    got = {}
    for trainer in ("lifted", "deep"):
        data["deep"]["trainer"] = trainer
        cfg = parse_deep_config(data)
        kinds = (("serial", 1), ("process", 2)) if trainer == "lifted" else (("serial", 1),)
        for kind, workers in kinds:
            out = tmp_path / f"{trainer}-{kind}"
            run_experiment(cfg, out, echo=lambda line: None, workers=workers, executor=kind)
            got[trainer, kind] = outputs(out)
        assert got[trainer, "serial"] == got.get((trainer, "process"), got[trainer, "serial"])
        shaped = got[trainer, "serial"]["tiny_policy_shaping_0.json"]
        assert sum(e["advice"] for e in shaped["episodes"]) > 0
        assert "# deep-tasks: SAC on UAVFlight-v0" in (out / "report.md").read_text()
    assert got["deep", "serial"]["tiny_autonomous_0.pt"]  # the actor went back as bytes


def test_a_trainers_command_becomes_its_unit_set_point_in_continuous_mode():
    """Policy shaping on SAC's Box: the discrete command the trainer advises is executed as
    the env's own set-point of that command (forward 1, left 1, climb 1 or yaw rate 1)."""
    import numpy as np

    from dronecoach.core.actions import Action
    from dronecoach.deep.advice import PolicyShaping
    from dronecoach.envs.uav_flight import UAVFlightEnv, discrete_command
    from dronecoach.learning.trainer import Trainer

    env = UAVFlightEnv("open", action_mode="continuous")
    q = np.zeros((env.table.n_states, len(Action)))
    q[:, Action.TURN_LEFT] = 1.0  # the trainer says "turn left" everywhere
    shaped = PolicyShaping(env, Trainer(q), 1.0)
    shaped.reset(seed=0)
    for _ in range(5):
        _o, _r, term, trunc, info = shaped.step(np.array([0.3, -0.2, 0.1, 0.0], np.float32))
        assert info["advice"]["policy"] == (Action.TURN_LEFT, Action.TURN_LEFT)
        assert np.array_equal(info["action"], discrete_command(Action.TURN_LEFT))
        assert info["action"].dtype == np.float32
        if term or trunc:
            break


@given(
    kind=st.one_of(st.none(), st.text(max_size=12)),
    workers=st.one_of(st.none(), st.integers(-5, 64)),
)
def test_executor_settings_are_accepted_or_refused_by_name(kind, workers):
    """Any kind and worker count: a known kind with workers >= 1 passes; anything else is a
    UserError naming what is wrong (never another exception)."""
    from dronecoach.deep.experiment import check_executor
    from dronecoach.parallel import EXECUTORS

    ok = (kind is None or kind in EXECUTORS) and (workers is None or workers >= 1)
    if ok:
        check_executor(kind, workers)  # ray is installed with the test extra
    else:
        with pytest.raises(UserError, match=r"unknown executor|--workers must be"):
            check_executor(kind, workers)


def test_a_killed_run_resumes_to_the_serial_results(tmp_path, serial):
    """`dronecoach run` on a pool, killed (SIGKILL, its workers too) once an agent's file is
    there: the files left are whole, and `--resume` trains only the missing agents, to the
    serial numbers."""
    import os
    import signal
    import subprocess
    import time

    exp = tmp_path / "tasks.toml"
    exp.write_text(config().to_toml())
    out = tmp_path / "killed"
    argv = [sys.executable, "-m", "dronecoach", "run", str(exp), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(
        [*argv, "--executor", "process", "--workers", "2"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 300
        while not list(out.glob("runs/*.json")) and proc.poll() is None:
            assert time.monotonic() < deadline, "no agent finished"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    kept = {p.name for p in (out / "runs").glob("*.json")}
    assert 1 <= len(kept) < 6 and not (out / "summary.csv").exists()
    for name in kept:  # whole files only (atomic writes)
        json.loads((out / "runs" / name).read_text())
    (out / "runs" / ".tiny_reward_shaping_1.json.tmp").write_text('{"torn')  # as if mid-write
    done = run(out, resume=True, workers=2, executor="process")
    assert done["before"] == len(kept) and done["ran"] == 6 - len(kept)
    assert not list((out / "runs").glob("*.tmp"))
    assert outputs(out) == serial["lifted"]
