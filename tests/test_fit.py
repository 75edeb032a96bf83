"""`dronecoach fit`: a planted setting's own numbers as the target rank it first."""

from pathlib import Path

from dronecoach.experiment.config import parse_config
from dronecoach.experiment.protocol import run_experiment
from dronecoach.experiment.readings import statistics_by_cell
from dronecoach.fit import run_fit
from dronecoach.fit.runner import parse_fit, parse_reading

BASE = {
    "name": "tiny",
    "seed": 3,
    "scenarios": ["open"],
    "agents": 4,
    "episodes": 4,
    "max_steps": 60,
}


def test_fit_ranks_a_planted_setting_first(tmp_path: Path):
    planted = parse_config({**BASE, "max_steps": 20, "world": {"stall": 0.3}})
    reading = parse_reading("received/curve")
    cells = statistics_by_cell(run_experiment(planted).agents)
    target = {
        k: (c.point[reading.mean_column], c.point[reading.std_column]) for k, c in cells.items()
    }
    spec, plan = parse_fit(
        {
            "name": "t",
            "base": BASE,
            "time_weight": 0.0,
            "axes": {"max_steps": [20, 60], "world.stall": [0.0, 0.3]},
        },
        "test",
        tmp_path,
    )
    settings, paths = run_fit(spec, plan, tmp_path / "fit", progress=False, target=target)
    assert settings[0].values == {"max_steps": 20, "world.stall": 0.3}
    assert settings[0].score.score == 0.0 and settings[0].score.inside == 8
    assert all(s.score.score > 0 for s in settings[1:])
    preset = paths["preset"].read_text()
    assert "max_steps = 20" in preset and "stall = 0.3" in preset
    assert "Residual per cell" in paths["report"].read_text()


def test_fit_axes_reach_dataclass_tables_and_refuse_condition_axes(tmp_path: Path):
    import pytest

    from dronecoach.errors import UserError

    _, plan = parse_fit(
        {"base": BASE, "axes": {"agent.q_init": [0.0, 5.0], "world.slip": [0.0, 0.1]}},
        "test",
        tmp_path,
    )
    assert {r.config.agent.q_init for r in plan.runs} == {0.0, 5.0}
    assert len(plan.runs) == 2 * 2 * 4 * 4  # settings x paper conditions x agents
    with pytest.raises(UserError, match="drop the axes condition"):
        parse_fit({"base": BASE, "axes": {"condition": ["autonomous"]}}, "test", tmp_path)
    with pytest.raises(UserError, match="unknown reading"):
        parse_fit({"base": BASE, "reading": "env/median"}, "test", tmp_path)


def test_fit_over_transition_files_relative_to_the_fit_file(tmp_path: Path):
    """A calibrated wind level is a transition file; the axis finds it beside the fit file."""
    import numpy as np

    from dronecoach.core import build_table, load_scenario
    from dronecoach.core.transition_file import save_distribution
    from dronecoach.core.transitions import with_noise

    table = build_table(load_scenario("open"))
    noisy = with_noise(table, 0.2, 0.1, 0.0)
    samples = np.full(table.next_state.shape, 50)
    save_distribution(
        tmp_path / "gusty.npz",
        table,
        noisy.next_states,
        noisy.outcomes,
        noisy.probs,
        samples,
        "test",
    )
    _, plan = parse_fit(
        {"base": {**BASE, "agents": 2}, "axes": {"world.transitions": ["gusty.npz"]}},
        "test",
        tmp_path,
    )
    assert plan.runs[0].config.world.transitions == tmp_path / "gusty.npz"
    settings, _ = run_fit(
        *parse_fit(
            {
                "base": {**BASE, "agents": 2},
                "time_weight": 0,
                "axes": {"world.transitions": ["gusty.npz"]},
            },
            "t",
            tmp_path,
        ),
        tmp_path / "fit",
        progress=False,
    )
    assert settings[0].values == {"world.transitions": str(tmp_path / "gusty.npz")}
