"""Everything checkable is checked before any folder is created or written: an invalid sweep
file, a transition file made for another map, every config problem at once (duplicate
condition names included), and `fly --format mp4` without its dependency."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from dronecoach.cli import main
from dronecoach.core.grid import load_scenario
from dronecoach.core.transition_file import save_distribution
from dronecoach.core.transitions import build_table
from dronecoach.errors import UserError
from dronecoach.experiment.config import parse_config

TINY = {"name": "tiny", "scenarios": ["open"], "agents": 2, "episodes": 2, "max_steps": 30}


def said(capsys) -> str:
    return " ".join(capsys.readouterr().err.split())


def test_an_invalid_sweep_file_creates_no_folder(tmp_path, capsys):
    bad = tmp_path / "sweep.toml"
    bad.write_text(tomli_w.dumps({"name": "s", "base": TINY, "axes": {"agent.alpah": [0.1]}}))
    out = tmp_path / "never"
    assert main(["sweep", str(bad), "--out", str(out), "--no-progress"]) == 2
    assert "alpah" in said(capsys)
    assert not out.exists()


def deterministic(table):
    shape = (table.n_states, table.n_actions, 1)
    ns, oc, pr = np.zeros(shape, np.int64), np.zeros(shape, np.int64), np.zeros(shape)
    ns[:, :, 0], oc[:, :, 0], pr[:, :, 0] = table.next_state, table.outcome, 1.0
    return ns, oc, pr, np.full(table.next_state.shape, 7, dtype=np.int64)


def test_a_transition_file_for_another_map_fails_before_the_run_folder(tmp_path, capsys):
    table = build_table(load_scenario("pillars"))
    path = save_distribution(tmp_path / "pillars.npz", table, *deterministic(table), "test")
    exp = tmp_path / "exp.toml"
    exp.write_text(tomli_w.dumps({**TINY, "world": {"transitions": str(path)}}))
    out = tmp_path / "run"
    assert main(["run", str(exp), "--out", str(out), "--quiet"]) == 2
    assert "measured on map 'pillars'" in said(capsys)
    assert not out.exists()
    # the same for claims
    assert main(["claims", str(exp), "--seeds", "0", "--out", str(out), "--no-progress"]) == 2
    assert not out.exists()


def test_duplicate_condition_names_are_reported_with_every_other_problem():
    with pytest.raises(UserError) as refused:
        parse_config(
            {
                **TINY,
                "agents": 0,
                "max_steps": -1,
                "conditions": [{"name": "a"}, {"name": "a", "policy_shaping": 0.1}],
            }
        )
    text = str(refused.value)
    assert "agents" in text and "max_steps" in text and "condition names must be unique" in text


@pytest.mark.skipif(
    importlib.util.find_spec("imageio_ffmpeg") is not None, reason="imageio-ffmpeg is installed"
)
def test_fly_mp4_without_its_dependency_fails_before_any_work(tmp_path, capsys):
    out = tmp_path / "fly"
    assert main(["fly", "--scenario", "open", "--format", "mp4", "--out", str(out)]) == 2
    text = said(capsys)
    assert "imageio-ffmpeg" in text and "dronecoach[mp4]" in text
    assert not out.exists()  # no trajectory.png: it failed before the flight


def test_the_all_extra_holds_every_optional_extra_but_test():
    import tomllib

    data = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    extras = data["project"]["optional-dependencies"]
    (spec,) = extras["all"]
    listed = set(spec.split("[", 1)[1].rstrip("]").split(","))
    assert listed == set(extras) - {"all", "test"}
