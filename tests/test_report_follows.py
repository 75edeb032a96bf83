"""The run report follows the experiment: the paper's Table and claims only for the paper's
protocol (or `compare_to = "paper"`), the user's conditions whatever their names, n/a where a
statistic needs more agents, and one claims table."""

import numpy as np
import pytest

from dronecoach.experiment.config import parse_config
from dronecoach.experiment.protocol import run_experiment
from dronecoach.experiment.report import paper_protocol, write_report

OWN = {
    "name": "own",
    "seed": 3,
    "agents": 3,
    "episodes": 4,
    "scenarios": ["open"],
    "trainer": {"accuracy": 0.9},
    "conditions": [
        {"name": "autonomous"},
        {"name": "policy_shaping", "policy_shaping": 0.15},
        {"name": "both", "policy_shaping": 0.15, "reward_shaping": 0.15},
    ],
}


def report(tmp_path, data):
    result = run_experiment(parse_config(data))
    return write_report(result, tmp_path / "run").read_text(), result


def test_own_experiment_has_no_paper_row_and_keeps_every_condition(tmp_path):
    text, _ = report(tmp_path, OWN)
    assert "paper" not in text.lower().replace("paper's", "")  # no paper column, row or claim
    assert "Which of the paper's claims" not in text
    for table in ("Average reward per condition", "Spread under each reading", "against"):
        assert table in text
    rows = [line for line in text.splitlines() if line.startswith("| open | both |")]
    assert len(rows) == 3  # summary, spreads, comparison
    assert "| open | both | autonomous |" in text  # the comparison against the reference
    assert "a wrong evaluation is drawn uniformly" in text  # accuracy < 1 with reward shaping


def test_paper_protocol_gets_the_paper_and_one_claims_table(tmp_path, tiny_config):
    text, result = report(tmp_path, tiny_config.model_dump(mode="json"))
    assert paper_protocol(result.config)
    assert "ours beside the paper's" in text
    assert text.count("## Which of the paper's claims") == 1
    assert "point estimates, environment return" not in text


def test_compare_to_paper_brings_the_paper_back(tmp_path):
    cfg = parse_config({**OWN, "compare_to": "paper"})
    assert paper_protocol(cfg) and not paper_protocol(parse_config(OWN))
    dump = parse_config(OWN).model_dump(mode="json")
    assert "compare_to" not in dump and "wrong_evaluation" not in dump["trainer"]  # store keys
    adjacent = parse_config({**OWN, "trainer": {"wrong_evaluation": "adjacent"}})
    assert adjacent.model_dump(mode="json")["trainer"]["wrong_evaluation"] == "adjacent"


def test_one_agent_shows_na_not_zero(tmp_path):
    text, result = report(tmp_path, {**OWN, "agents": 1})
    row = next(line for line in text.splitlines() if line.startswith("| open | autonomous |"))
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert cells[3] == "n/a" and cells[4] == "n/a"  # std and 95 % CI
    assert all(np.isnan(r["std_return"]) for r in result.summary)
    assert "no interval, no verdict" in text


@pytest.mark.parametrize("name", ["autonomous", "policy_shaping"])
def test_paper_pattern_needs_the_papers_advice(name):
    conds = [
        {"name": "autonomous"},
        {"name": "policy_shaping", "policy_shaping": 0.15},
        {"name": "reward_shaping", "reward_shaping": 0.15},
        {"name": "policy_and_reward_shaping", "policy_shaping": 0.1, "reward_shaping": 0.2},
    ]
    assert paper_protocol(parse_config({"conditions": conds}))
    swapped = [dict(c) for c in conds]
    swapped[1] = {"name": "policy_shaping", "reward_shaping": 0.15}
    assert not paper_protocol(parse_config({"conditions": swapped}))


def test_claims_refuses_an_experiment_without_the_papers_conditions(tmp_path, capsys):
    import tomli_w

    from dronecoach.cli import main

    exp = tmp_path / "own.toml"
    exp.write_text(tomli_w.dumps(OWN))
    out = tmp_path / "claims"
    assert main(["claims", str(exp), "--seeds", "0-1", "--out", str(out)]) == 2
    err = " ".join(capsys.readouterr().err.split())  # rich wraps the line
    assert "missing reward_shaping" in err and "dronecoach compare" in err
    assert not out.exists()
