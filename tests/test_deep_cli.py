"""`dronecoach run` with the deep protocol: presets and [deep] files, the folder checks of
`run` (refused when used, --resume finishes it), the report, and clear errors before any folder
is touched (unknown keys, no PyTorch)."""

import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dronecoach.cli import main
from dronecoach.deep.config import load_deep_config, parse_deep_config
from dronecoach.experiment.config import ConfigError

TINY = """
name = "deep-tiny"
seed = 5
scenarios = ["tiny"]
agents = 1
conditions = ["autonomous", "policy_shaping"]

[deep]
agent = "dqn"
steps = 300
eval_every = 150
eval_episodes = 2
time_limit = 5.0
trainer_agents = 2
trainer_episodes = 5
"""


def _said(text: str) -> str:
    return " ".join(text.split())  # rich wraps long lines


FILES = ["config.toml", "curves.csv", "learning_curves.png", "report.md", "runs", "summary.csv"]


def test_run_trains_reports_refuses_a_used_folder_and_resumes(tmp_path, capsys):
    pytest.importorskip("torch", reason="the deep extra (PyTorch) is not installed")
    exp = tmp_path / "tiny.toml"
    exp.write_text(TINY)
    out = tmp_path / "run"
    assert main(["run", str(exp), "--out", str(out)]) == 0
    printed = _said(capsys.readouterr().out)
    assert "tiny policy_shaping agent 0: 300 steps" in printed  # progress, one line per run
    wrote = printed[printed.index("Wrote") :]
    for name in ("config.toml", "summary.csv", "curves.csv", "learning_curves.png", "report.md"):
        assert name in wrote
    assert "runs/ (2 files)" in wrote
    assert sorted(p.name for p in out.iterdir()) == FILES
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs == ["tiny_autonomous_0.json", "tiny_policy_shaping_0.json"]
    assert (out / "learning_curves.png").stat().st_size > 1000
    report = (out / "report.md").read_text()
    assert "| tiny | autonomous | 1 |" in report and "| tiny | policy shaping | 1 |" in report
    assert "![" in report and "(learning_curves.png)" in report and "## Times" in report
    assert len((out / "summary.csv").read_text().splitlines()) == 3
    kept = (out / "runs" / runs[0]).read_bytes()
    stamp = (out / "runs" / runs[0]).stat().st_mtime_ns

    assert main(["run", str(exp), "--out", str(out), "--quiet"]) == 2  # used: refused
    assert "already holds a run" in _said(capsys.readouterr().err)
    assert (out / "runs" / runs[0]).stat().st_mtime_ns == stamp

    # An interrupted run: one run file and the table missing. --resume runs only that one.
    (out / "runs" / runs[1]).unlink()
    (out / "summary.csv").unlink()
    assert main(["run", str(exp), "--out", str(out), "--resume", "--quiet"]) == 0
    assert "1 runs (1 from before)" in _said(capsys.readouterr().out)
    assert (out / "runs" / runs[0]).read_bytes() == kept
    assert (out / "runs" / runs[0]).stat().st_mtime_ns == stamp
    again = json.loads((out / "runs" / runs[1]).read_text())
    assert again["env_steps"] == 300 and again["seed"] == 5000
    assert len((out / "summary.csv").read_text().splitlines()) == 3

    # Other settings into the folder: refused with --resume, before any training.
    exp.write_text(TINY.replace("steps = 300", "steps = 400"))
    assert main(["run", str(exp), "--out", str(out), "--resume"]) == 2
    assert "different config" in _said(capsys.readouterr().err)
    from dronecoach.deep import experiment

    with pytest.raises(SystemExit):  # the module's entry point has the same checks
        experiment.main(["--preset", "deep-quick", "--out", str(out), "--resume"])
    assert (out / "runs" / runs[0]).stat().st_mtime_ns == stamp

    # --force replaces the run's own outputs, nothing else.
    (out / "notes.txt").write_text("mine")
    assert main(["run", str(exp), "--out", str(out), "--force", "--quiet"]) == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert "steps = 400" in (out / "config.toml").read_text()
    assert json.loads((out / "runs" / runs[0]).read_text())["env_steps"] == 400


def test_a_tabular_run_folder_is_refused(tmp_path, capsys):
    pytest.importorskip("torch", reason="the deep extra (PyTorch) is not installed")
    exp = tmp_path / "tiny.toml"
    exp.write_text(TINY)
    out = tmp_path / "tabular"
    out.mkdir()
    (out / "agents.jsonl").write_text("")
    assert main(["run", str(exp), "--out", str(out), "--force"]) == 2
    assert "holds a dronecoach run (agents.jsonl), not a deep run" in _said(capsys.readouterr().err)
    assert sorted(p.name for p in out.iterdir()) == ["agents.jsonl"]


def test_unknown_keys_are_named_before_any_folder(tmp_path, capsys):
    exp = tmp_path / "bad.toml"
    exp.write_text(TINY.replace("eval_every", "eval_evry").replace("agents = 1", "agentz = 1"))
    out = tmp_path / "never"
    assert main(["run", str(exp), "--out", str(out)]) == 2
    err = _said(capsys.readouterr().err)
    assert "unknown key 'deep.eval_evry'" in err and "eval_every" in err
    assert "unknown key 'agentz'" in err
    assert not out.exists()


def test_without_torch_the_error_names_the_extra_and_no_folder_is_made(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.setitem(sys.modules, "torch", None)  # find_spec("torch") is None: not installed
    out = tmp_path / "never"
    assert main(["run", "deep-quick", "--out", str(out)]) == 2
    assert "pip install 'dronecoach[deep]'" in _said(capsys.readouterr().err)
    assert not out.exists()


def test_presets_are_the_deep_protocols_and_the_tabular_loader_refuses_them():
    quick, paper = load_deep_config("deep-quick"), load_deep_config("deep-paper")
    assert (quick.scenarios, quick.agents, quick.deep.steps, quick.seed) == (
        ["tiny"], 2, 3_000, 2022,
    )  # fmt: skip
    assert (paper.scenarios, paper.agents, paper.deep.steps, len(paper.conditions)) == (
        ["open", "pillars"], 10, 100_000, 4,
    )  # fmt: skip
    from dronecoach.experiment.config import load_config

    with pytest.raises(ConfigError, match="deep experiment"):
        load_config("deep-quick")  # sweep, fit and claims take presets through it


def test_the_documented_deep_file_is_valid():
    text = (Path(__file__).parents[1] / "docs" / "deep.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    config = parse_deep_config(tomllib.loads(block), "docs/deep.md")
    assert config.deep.minutes == 15 and config.conditions == ["autonomous", "policy_shaping"]


def test_the_best_autonomous_deep_agent_advises_when_asked(tmp_path, capsys):
    pytest.importorskip("torch", reason="the deep extra (PyTorch) is not installed")
    exp = tmp_path / "tiny.toml"
    text = TINY.replace("agents = 1", "agents = 2").replace(
        'agent = "dqn"', 'agent = "dqn"\ntrainer = "deep"\navailability = 0.5\naccuracy = 0.9'
    )
    exp.write_text(text)
    out = tmp_path / "run"
    assert main(["run", str(exp), "--out", str(out)]) == 0
    printed = _said(capsys.readouterr().out)
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert "tiny_autonomous_0.pt" in runs and "tiny_autonomous_1.pt" in runs
    results = [json.loads((out / "runs" / f"tiny_autonomous_{i}.json").read_text()) for i in (0, 1)]
    from dronecoach.deep.experiment import best_deep_agent

    chosen = best_deep_agent(results)["agent"]
    assert f"tiny: trainer = autonomous agent {chosen}" in printed
    assert printed.index("trainer = autonomous") < printed.index("tiny policy_shaping agent 0")
    report = (out / "report.md").read_text()
    assert "best autonomous deep agent" in report and "availability 0.5, accuracy 0.9" in report
    shaped = json.loads((out / "runs" / "tiny_policy_shaping_0.json").read_text())
    assert sum(e["advice"] for e in shaped["episodes"]) > 0  # the deep trainer spoke


def test_best_deep_agent_is_the_highest_mean_then_the_lowest_spread():
    from dronecoach.deep.experiment import best_deep_agent

    def run(agent, returns):
        return {"agent": agent, "episodes": [{"return": r} for r in returns]}

    a, b, c = run(0, [0, 10]), run(1, [5, 5]), run(2, [4, 4])
    assert best_deep_agent([a, b, c])["agent"] == 1  # same mean as 0, smaller spread
    assert best_deep_agent([c, run(3, [1, 100])])["agent"] == 3  # the mean comes first


def test_deep_trainer_without_autonomous_agents_is_refused():
    data = tomllib.loads(TINY.replace('agent = "dqn"', 'agent = "dqn"\ntrainer = "deep"'))
    data["conditions"] = ["policy_shaping"]
    with pytest.raises(ConfigError, match='add "autonomous" to conditions'):
        parse_deep_config(data, "test")


@given(st.lists(st.one_of(st.integers(0, 10**6).map(float), st.just(math.inf)), min_size=2,
                max_size=12))  # fmt: skip
def test_the_bootstrap_interval_of_the_median_brackets_it(values):
    from dronecoach.deep.experiment import bootstrap_median

    lo, hi = bootstrap_median(values)
    median = float(np.median(values))
    assert min(values) <= lo <= median <= hi <= max(values)
    assert bootstrap_median(values) == (lo, hi)  # seeded


@pytest.mark.parametrize(
    "path", sorted((Path(__file__).parents[1] / "examples").glob("deep_*.toml")), ids=str
)
def test_every_deep_example_file_is_valid(path):
    from dronecoach.deep.config import is_deep

    assert is_deep(path)
    config = load_deep_config(path)
    assert config.name.startswith("deep-")
