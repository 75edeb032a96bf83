"""`dronecoach compare`: paired where seeds match, unpaired where not, and bad folders refused
before anything is written."""

import json

import pytest

from dronecoach.cli import main
from dronecoach.experiment.config import parse_config
from dronecoach.experiment.protocol import run_experiment
from dronecoach.experiment.results import write_results

BASE = {
    "agents": 4,
    "episodes": 3,
    "scenarios": ["open"],
    "conditions": [{"name": "autonomous"}, {"name": "both", "policy_shaping": 0.3}],
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    made = {}
    for label, extra in (
        ("a", {"seed": 1}),
        ("b", {"seed": 1, "trainer": {"accuracy": 0.5}}),
        ("c", {"seed": 2}),
    ):
        write_results(run_experiment(parse_config({**BASE, **extra})), root / label)
        made[label] = root / label
    return made


def test_compare_pairs_same_seeds_and_says_so(runs, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", str(runs["a"]), str(runs["b"]), str(runs["c"]), "--out", str(out)]) == 0
    data = json.loads((out / "comparison.json").read_text())
    rows = {(r["b"], r["condition"], r["reading"]): r for r in data["rows"]}
    assert rows[("b", "both", "return")]["paired"] == 1
    assert rows[("c", "both", "return")]["paired"] == 0
    # same seed, no advice: the autonomous agents are the same agents
    assert rows[("b", "autonomous", "return")]["verdict"] == "identical"
    text = (out / "comparison.md").read_text()
    assert "## Verdict (environment return)" in text and "unpaired otherwise" in text
    assert (out / "differences.png").stat().st_size > 0
    assert "paired" in capsys.readouterr().out


def test_compare_refuses_what_is_not_a_run(runs, tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", str(runs["a"]), str(tmp_path / "nope"), "--out", str(out)]) == 2
    assert main(["compare", str(runs["a"]), "--out", str(out)]) == 2
    assert not out.exists()
