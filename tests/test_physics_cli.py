"""`dronecoach fly`: writes an animation, a plot and a summary; clear errors for bad input."""

import argparse
import json

import numpy as np
import pytest

from dronecoach.cli import physics as cli
from dronecoach.core.grid import load_scenario
from dronecoach.core.transitions import build_table
from dronecoach.errors import UserError
from dronecoach.learning.kernel import run_agent
from dronecoach.learning.trainer import save_q
from dronecoach.physics.gl import renderer_error

RENDER_ERROR = renderer_error()


def _run(*argv):
    parser = argparse.ArgumentParser()
    cli.add_commands(parser.add_subparsers())
    args = parser.parse_args(["fly", *argv])
    return args.func(args)


@pytest.fixture(scope="module")
def trainer_file(tmp_path_factory):
    table = build_table(load_scenario("open"))
    from dronecoach.learning.qlearning import QLearningConfig

    q = run_agent(table, np.random.default_rng(3), 300, 500, QLearningConfig()).q
    path = tmp_path_factory.mktemp("trainer") / "open.npz"
    save_q(path, q, table)
    return path


def test_fly_plot_only_with_a_trainer_reaches_the_exit(tmp_path, trainer_file):
    out = tmp_path / "run"
    assert _run("--scenario", "open", "--trainer", str(trainer_file), "--out", str(out),
                "--no-animation") == 0  # fmt: skip
    summary = json.loads((out / "flight.json").read_text())
    assert summary["reached_exit"] and summary["collisions"] == 0
    assert len(summary["actions"]) >= 18  # the shortest path has 18 moves
    assert (out / "trajectory.png").stat().st_size > 10_000
    assert not (out / "fly.gif").exists()


@pytest.mark.skipif(RENDER_ERROR is not None, reason=RENDER_ERROR or "")
def test_fly_trains_a_policy_and_writes_a_gif(tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "run"
    assert _run("--scenario", "pillars", "--out", str(out), "--max-steps", "3", "--fps", "5") == 0
    frames = iio.imread(out / "fly.gif")
    assert frames.ndim == 4 and frames.shape[0] > 3 and frames.shape[1:3] == (360, 480)
    band = frames[0][:10].astype(float)  # the overlay's dark band with white text
    assert band.mean() < 110 and band.max() > 200


def test_captions_are_written_on_the_frames():
    import numpy as np

    from dronecoach.physics.media import caption

    frame = np.full((120, 160, 3), 200, np.uint8)
    out = caption(frame, "step 3  action: go forward  last: closer")
    assert out.shape == frame.shape and (out[:10] != frame[:10]).any()
    assert (out[40:] == frame[40:]).all()  # only the band changes


def test_trainer_of_another_map_is_a_user_error(tmp_path, trainer_file):
    with pytest.raises(UserError, match="differs"):
        _run("--scenario", "pillars", "--trainer", str(trainer_file), "--out", str(tmp_path))


def test_bad_numbers_are_a_user_error(tmp_path):
    with pytest.raises(UserError):
        _run("--max-steps", "0", "--out", str(tmp_path))


def test_fly_is_a_dronecoach_command_and_errors_exit_2(tmp_path, capsys):
    from dronecoach.cli import main

    assert main(["fly", "--max-steps", "0", "--out", str(tmp_path)]) == 2
    assert "--max-steps" in capsys.readouterr().err
