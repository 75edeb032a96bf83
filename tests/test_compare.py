"""`dronecoach compare`: paired where seeds match, unpaired where not, and bad folders refused
before anything is written."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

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


def _with_field(line: str, i: int, value: str) -> str:
    fields = line.split(",")
    fields[i] = value
    return ",".join(fields)


@pytest.mark.parametrize(
    "damage, said",
    [
        (lambda lines: [*lines[:2], lines[2].rsplit(",", 3)[0], *lines[3:]], "fields, not"),
        (lambda lines: [*lines[:2], _with_field(lines[2], 4, "abc"), *lines[3:]], "'abc'"),
    ],
    ids=["short row", "not a number"],
)
def test_compare_names_the_damaged_line_and_writes_nothing(runs, tmp_path, capsys, damage, said):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(runs["a"], bad)
    table = bad / "episodes.csv"
    table.write_text("\n".join(damage(table.read_text().splitlines())) + "\n")
    out = tmp_path / "cmp"
    assert main(["compare", str(runs["a"]), str(bad), "--out", str(out)]) == 2
    err = "".join(capsys.readouterr().err.split())  # the console wraps long lines anywhere
    assert said.replace(" ", "") in err and "episodes.csv,line3" in err
    assert not out.exists()


def test_compare_reads_past_blank_lines_as_before(runs, tmp_path):
    import shutil

    spaced = tmp_path / "spaced"
    shutil.copytree(runs["a"], spaced)
    table = spaced / "episodes.csv"
    lines = table.read_text().splitlines()
    table.write_text("\n".join([*lines[:3], "", *lines[3:], ""]) + "\n")
    out = tmp_path / "cmp"
    assert main(["compare", str(runs["a"]), str(spaced), "--out", str(out)]) == 0
    rows = json.loads((out / "comparison.json").read_text())["rows"]
    assert {r["verdict"] for r in rows} == {"identical"}


def test_compare_sweeps_cell_by_cell(tmp_path):
    import csv
    import shutil

    from sweep_helpers import write_sweep

    from dronecoach.parallel.local import SerialExecutor
    from dronecoach.sweep.runner import run_sweep
    from dronecoach.sweep.spec import load_sweep

    plan = load_sweep(write_sweep(tmp_path))
    run_sweep(plan, tmp_path / "a", SerialExecutor(), progress=False)
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    runs = tmp_path / "b" / "runs.csv"
    with runs.open() as f:
        table = list(csv.DictReader(f))
    for r in table:  # every run of b scores exactly 1 more than its twin in a
        if r["status"] == "ok":
            r["mean_return"] = str(float(r["mean_return"]) + 1)
    with runs.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    out = tmp_path / "cmp"
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)]) == 0
    rows = [
        r
        for r in json.loads((out / "comparison.json").read_text())["rows"]
        if r["reading"] == "return"
    ]
    assert rows and all(r["paired"] == 1 for r in rows)
    assert all(
        abs(r["difference"] - 1) < 1e-9 and r["verdict"] == "b higher (better)" for r in rows
    )
    across = [r for r in rows if r["scenario"] == "all (stratified)"]
    assert across and all(r["paired"] == 1 and r["agents_a"] == 3 for r in across)


@st.composite
def episode_tables(draw):
    """Rows (scenario, agent, return, received, steps): a few agents of two cells with as many
    episodes each (or, ragged, some rows dropped), in any interleaving."""
    agents, episodes = draw(st.integers(1, 4)), draw(st.integers(1, 30))
    value = st.floats(-1e6, 1e6, allow_nan=False)
    rows = [
        (scenario, a, draw(value), draw(st.one_of(value, st.just(float("nan")))), float(e))
        for scenario in ("open", "pillars")
        for a in range(agents)
        for e in range(episodes)
    ]
    if draw(st.booleans()):  # ragged
        rows = [r for r in rows if draw(st.booleans())] or rows[:1]
    return draw(st.permutations(rows))


@settings(max_examples=60, deadline=None)
@given(episode_tables())
def test_episode_scores_are_each_agents_np_mean(tmp_path_factory, rows):
    """Agents' scores read a cell at a time are, bit for bit, np.mean of each agent's values
    in file order, in the order cells and agents first come, for any interleaving of rows
    and agents with different numbers of episodes."""
    import csv

    from dronecoach.experiment.compare import _episode_scores

    path = tmp_path_factory.mktemp("scores") / "episodes.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["scenario", "condition", "agent", "episode", "return", "received_return", "steps"]
        )
        for e, (scenario, agent, ret, rec, steps) in enumerate(rows):
            w.writerow([scenario, "c", agent, e, repr(ret), repr(rec), repr(steps)])
    want: dict = {}
    for scenario, agent, *values in rows:
        cell = want.setdefault((scenario, "c"), {})
        for name, v in zip(("return", "received_return", "steps"), values, strict=True):
            cell.setdefault(name, {}).setdefault(agent, []).append(v)
    want = {
        k: {r: {a: float(np.mean(v)) for a, v in agents.items()} for r, agents in cell.items()}
        for k, cell in want.items()
    }
    got = _episode_scores(path)
    assert list(got) == list(want)
    for key, cell in want.items():
        for reading, agents in cell.items():
            assert list(got[key][reading]) == list(agents)
            assert np.array(list(got[key][reading].values())).tobytes() == (
                np.array(list(agents.values())).tobytes()
            )
