"""The power analysis: its nested runs equal separate experiments, and its tables and CLI."""

import csv

import pytest

from dronecoach.cli import main
from dronecoach.experiment.config import load_config
from dronecoach.experiment.power import needed, power_rows, power_table, write_power
from dronecoach.experiment.protocol import run_experiment
from dronecoach.experiment.readings import HOLDS, statistics_by_cell, verdicts


@pytest.fixture(scope="module")
def small():
    return load_config("paper").model_copy(update={"episodes": 4, "max_steps": 150})


def test_nested_runs_equal_separate_experiments(small):
    result = power_rows(small, [3, 6], [0, 1])
    got = {
        (r["agents"], r["seed"], r["reading"], r["claim"], r["scenario"]): r["verdict"]
        for r in result.rows
    }
    for n in (3, 6):
        for seed in (0, 1):
            ref = run_experiment(small.model_copy(update={"agents": n, "seed": seed}))
            for v in verdicts(statistics_by_cell(ref.agents)):
                key = (n, seed, v.reading.short, v.claim.text, v.scenario)
                assert got.pop(key) == v.verdict, key
    assert not got


def test_tables_and_needed_agents(small, tmp_path):
    result = power_rows(small, [4, 8], [0, 1, 2])
    table = power_table(result)
    assert {r["seeds"] for r in table} == {3}
    assert all(0 <= r["clearly"] <= r["holds"] <= 1 for r in table)
    need = needed(table, "received/curve", target=0.0)
    assert set(need.values()) == {4}  # every claim "reaches" a share of 0 at the first N
    paths = write_power(result, tmp_path)
    text = paths["report"].read_text()
    # The markdown shows the headline reading's shares (not another reading's).
    for row in table:
        if row["reading"] == "received/curve" and row["agents"] == 8:
            line = next(
                ln
                for ln in text.splitlines()
                if ln.startswith(f"| {row['claim']} | {row['scenario']} |")
            )
            assert line.split(" | ")[3] == f"{100 * row['clearly']:.0f} %"
    assert "agents needed" in text and paths["figure"].stat().st_size > 10_000
    rows = list(csv.DictReader(paths["by_seed"].open()))
    assert len(rows) == len(result.rows)
    assert {r["clearly"] for r in rows} <= {"0", "1"}
    assert all((r["clearly"] == "1") == (r["verdict"] == HOLDS) for r in rows)


def test_claims_agents_cli(tmp_path, capsys):
    exp = tmp_path / "e.toml"
    exp.write_text(
        'name = "tiny"\nscenarios = ["open"]\nagents = 3\nepisodes = 3\nmax_steps = 100\n'
        '[[conditions]]\nname = "autonomous"\n[[conditions]]\nname = "policy_shaping"\n'
        'policy_shaping = 0.15\n[[conditions]]\nname = "reward_shaping"\nreward_shaping = 0.15\n'
        '[[conditions]]\nname = "policy_and_reward_shaping"\npolicy_shaping = 0.15\n'
        "reward_shaping = 0.15\n"
    )
    out = tmp_path / "power"
    assert main(["claims", str(exp), "--agents", "2,4", "--seeds", "0-1", "--out", str(out)]) == 0
    assert "━" in capsys.readouterr().err  # the progress bar is drawn by default
    assert (out / "power.md").exists() and (out / "power.png").exists()
    assert (
        "not reached at 4" in (out / "power.md").read_text()
        or "| 2 |" in (out / "power.md").read_text()
    )
    quiet = ["--no-progress", "--out", str(tmp_path / "quiet")]
    assert main(["claims", str(exp), "--agents", "2", "--seeds", "0", *quiet]) == 0
    assert "━" not in capsys.readouterr().err  # --no-progress: no bar at all
    assert main(["claims", str(exp), "--agents", "1,x", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()
    assert "--agents" in capsys.readouterr().err
