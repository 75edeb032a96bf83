"""Sweep files: expansion into runs, keys, and validation messages."""

from __future__ import annotations

import pytest
from sweep_helpers import TINY, write_sweep

from dronecoach.experiment.config import load_config
from dronecoach.experiment.protocol import run_experiment
from dronecoach.parallel.local import SerialExecutor
from dronecoach.sweep.runner import run_sweep
from dronecoach.sweep.spec import SweepError, load_sweep, parse_sweep
from dronecoach.sweep.store import Store


def plan_of(axes: str, extra: str = "", base: str = 'base = "paper"') -> object:
    import tomllib

    return parse_sweep(tomllib.loads(f"{extra}\n{base}\n[axes]\n{axes}"), source="t.toml")


def test_expansion_counts_order_and_ranges(tmp_path):
    plan = load_sweep(write_sweep(tmp_path))
    assert plan.axes == {
        "scenario": ["open", "pillars"],  # implicit: the base has two scenarios
        "policy_shaping": [0.0, 0.5],
        "reward_shaping": [0.0, 0.5],
        "trainer.accuracy": [0.5, 1.0],
    }
    assert plan.cells == 16 and len(plan.runs) == 16 * 3
    first = plan.runs[:4]
    assert [r.replicate for r in first] == [0, 1, 2, 0]
    assert dict(first[3].cell) == {
        "scenario": "open",
        "policy_shaping": 0.0,
        "reward_shaping": 0.0,
        "trainer.accuracy": 1.0,
    }
    run = plan.runs[-1]
    assert run.config.scenarios == ["pillars"] and run.config.trainer.accuracy == 1.0
    assert run.condition.policy_shaping == 0.5 and run.condition.reward_shaping == 0.5
    assert run.config.agents == 4 and run.config.episodes == 5 and run.config.seed == 7
    assert len(plan.pools) == 2  # one per scenario; accuracy does not change the pool


def test_range_forms():
    plan = plan_of(
        "policy_shaping = {start = 0, stop = 1, step = 0.25}\n"
        "reward_shaping = {start = 0.0, stop = 0.3, num = 4}\n"
        "episodes = {start = 5, stop = 9, step = 2}\n"
        'scenario = ["open"]'
    )
    assert plan.axes["policy_shaping"] == [0, 0.25, 0.5, 0.75, 1.0]
    assert plan.axes["reward_shaping"] == [0.0, 0.1, 0.2, 0.3]
    assert plan.axes["episodes"] == [5, 7, 9]


def test_keys_stable_unique_and_shared_by_unadvised_runs(tmp_path):
    a = load_sweep(write_sweep(tmp_path))
    b = load_sweep(write_sweep(tmp_path, TINY.replace('name = "tiny"', 'name = "other"')))
    assert [r.key for r in a.runs] == [r.key for r in b.runs]
    by_cell = {}
    for r in a.runs:
        by_cell.setdefault(r.key, set()).add(r.cell)
    shared = [cells for cells in by_cell.values() if len(cells) > 1]
    # L_a = L_rho = 0: accuracy 0.5 and 1.0 are the same run (2 scenarios x 3 seeds)
    assert len(shared) == 6
    assert all({dict(c)["policy_shaping"] for c in cells} == {0.0} for cells in shared)
    assert len(by_cell) == 48 - 6
    # Reordering axes keeps every run's key.
    c = load_sweep(
        write_sweep(
            tmp_path,
            TINY.replace("trainer.accuracy = [0.5, 1.0]\n", "").replace(
                "[axes]\n", "[axes]\ntrainer.accuracy = [0.5, 1.0]\n"
            ),
            "c.toml",
        )
    )
    assert {r.key for r in c.runs} == {r.key for r in a.runs}
    assert [r.key for r in c.runs] != [r.key for r in a.runs]


@pytest.mark.parametrize(
    ("axes", "extra", "expected"),
    [
        (
            "trainer.acuracy = [0.5]",
            "",
            ["axes.trainer.acuracy", "unknown config field 'acuracy'", "accuracy"],
        ),
        ("agents = [3]", "", ["axes.agents: not an axis", "seeds"]),
        (
            "trainer.accuracy = [0.5, 1.5]",
            "",
            ["axes.trainer.accuracy = 1.5", "at most 1"],
        ),
        (
            "policy_shaping = {start = 0, stop = 1, step = 0}",
            "",
            ["axes.policy_shaping", "never gets"],
        ),
        ("policy_shaping = {start = 0, stop = 1}", "", ["step or num"]),
        ("reward_shaping = []", "", ["axes.reward_shaping: needs at least one value"]),
        ("episodes = [5, 5]", "", ["listed twice"]),
        ('condition = ["nope"]', "", ["axes.condition", "'nope'", "autonomous"]),
        ('scenario = ["moon"]', "", ["axes.scenario = 'moon'"]),
        ("episodes = [0]", "", ["axes.episodes = 0", "at least 1"]),
        ("episodes = [5]", "sedes = 3", ["unknown key 'sedes'", "seeds"]),
        ("episodes = [5]", "seeds = 0", ["seeds must be at least 1"]),
    ],
)
def test_validation_messages(axes, extra, expected):
    with pytest.raises(SweepError) as info:
        plan_of(axes, extra)
    message = str(info.value)
    assert message.startswith("t.toml: invalid sweep")
    for part in expected:
        assert part in message, message


def test_several_mistakes_listed_at_once():
    with pytest.raises(SweepError) as info:
        plan_of("trainer.accuracy = [2.0]\nagent.alpha = [0.0]\nfoo = [1]")
    lines = str(info.value).splitlines()
    assert any("axes.foo" in line for line in lines)
    assert len(lines) >= 2


def test_bad_base_is_reported():
    with pytest.raises(SweepError, match="base experiment"):
        plan_of("episodes = [5]", base='base = "no_such_preset.toml"')
    with pytest.raises(
        SweepError,
        match=r"base experiment: sweep base: invalid experiment config\n  - unknown key 'episdes'",
    ):
        plan_of("episodes = [5]", base="[base]\nepisdes = 3")


def test_paper_sweep_equals_run_experiment(tmp_path):
    """A sweep over the paper's conditions with seeds = agents reproduces `run_experiment`."""
    config = load_config("paper").model_copy(update={"agents": 6, "episodes": 8})
    data = {
        "name": "paper",
        "seeds": 6,
        "base": config.model_dump(mode="json"),
        "axes": {"condition": [c.name for c in config.conditions]},
    }
    plan = parse_sweep(data)
    out = tmp_path / "out"
    run_sweep(plan, out, SerialExecutor(), progress=False)
    expected = run_experiment(config)
    with Store(out / "store.sqlite") as store:
        got = store.get(r.key for r in plan.runs)
    by_name = {(r.scenario, r.condition, r.agent): r for r in expected.agents}
    assert len(plan.runs) == len(by_name) == 2 * 4 * 6
    for run in plan.runs:
        ref = by_name[(dict(run.cell)["scenario"], run.condition.name, run.replicate)]
        eps = got[run.key].episodes
        assert [e.env_return for e in eps] == [e.env_return for e in ref.episodes]
        assert [e.steps for e in eps] == [e.steps for e in ref.episodes]
        assert [e.action_advice_delivered for e in eps] == [
            e.action_advice_delivered for e in ref.episodes
        ]


def test_trainer_files_and_map_paths_relative_to_the_sweep(tmp_path):
    """trainer.source = "files" needs no pool; a map file on the scenario axis resolves next to
    the sweep file."""
    from importlib import resources

    import numpy as np

    from dronecoach.experiment.tasks import transition_table
    from dronecoach.learning.trainer import save_q

    table = transition_table("open", load_config("paper").rewards)
    save_q(tmp_path / "open.npz", np.zeros((table.n_states, table.n_actions)), table)
    sweep = write_sweep(
        tmp_path,
        "seeds = 2\n[base]\nepisodes = 3\nscenarios = ['open']\n"
        "trainer = {source = 'files', files = {open = 'open.npz'}}\n"
        "[axes]\npolicy_shaping = [0.0, 0.5]\n",
    )
    plan = load_sweep(sweep)
    assert plan.pools == {}
    summary = run_sweep(plan, tmp_path / "out", SerialExecutor(), progress=False, plots=False)
    assert summary.failed == 0 and summary.ran == 4

    maps = tmp_path / "maps"
    maps.mkdir()
    pillars = resources.files("dronecoach.maps").joinpath("pillars.txt").read_text()
    (maps / "mine.txt").write_text(pillars)
    sweep = write_sweep(
        tmp_path,
        "seeds = 2\ntrainer_pool = 2\n[base]\nepisodes = 3\n"
        "[axes]\nscenario = ['open', 'maps/mine.txt']\npolicy_shaping = [0.0, 0.5]\n",
        "maps.toml",
    )
    plan = load_sweep(sweep)
    assert plan.axes["scenario"] == ["open", str(maps / "mine.txt")]
    summary = run_sweep(plan, tmp_path / "out2", SerialExecutor(), progress=False, plots=False)
    assert summary.failed == 0
    runs = (tmp_path / "out2" / "runs.csv").read_text()
    assert ",mine,0.5," in runs  # reported under the map's name


def test_resolved_sweep_file_round_trips_a_voice_base():
    """The sweep folder's self-contained sweep.toml must load again, unset options included."""
    import tomllib

    from dronecoach.sweep.folder import resolved_toml

    plan = parse_sweep(
        {
            "name": "v",
            "seeds": 2,
            "base": {
                "scenarios": ["open"],
                "channel": {"kind": "voice", "language": "es"},
                "conditions": [{"name": "ps", "policy_shaping": 0.2}, {"name": "a"}],
            },
            "axes": {"channel.snr_db": [40, 20]},
        }
    )
    again = parse_sweep(tomllib.loads(resolved_toml(plan)))
    assert again.base.channel == plan.base.channel
    assert [r.key for r in again.runs] == [r.key for r in plan.runs]
