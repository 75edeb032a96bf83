"""Experiments: determinism, seeding, trainer selection and the protocol's structure."""

import numpy as np
import pytest

from dronecoach.experiment.config import parse_config
from dronecoach.experiment.protocol import pick_trainer, run_experiment
from dronecoach.experiment.results import summary_rows, write_results
from dronecoach.experiment.tasks import agent_seed
from dronecoach.learning.trainer import save_q
from dronecoach.parallel import chunked
from dronecoach.parallel.local import ProcessExecutor, SerialExecutor


def fingerprint(result):
    return [
        (a.scenario, a.condition, a.agent, a.q.tobytes(), [e.env_return for e in a.episodes])
        for a in result.agents
    ]


def test_same_results_whatever_the_worker_count(tiny_config):
    serial = run_experiment(tiny_config, SerialExecutor())
    with ProcessExecutor(2) as pool:
        parallel = run_experiment(tiny_config, pool)
    assert fingerprint(serial) == fingerprint(parallel)
    assert serial.trainers.keys() == parallel.trainers.keys()
    for k in serial.trainers:
        np.testing.assert_array_equal(serial.trainers[k], parallel.trainers[k])


def test_seed_changes_results_and_agents_differ(tiny_config):
    a = run_experiment(tiny_config)
    b = run_experiment(tiny_config.model_copy(update={"seed": 8}))
    assert fingerprint(a) != fingerprint(b)
    first = [x for x in a.agents if x.condition == "autonomous" and x.scenario == "open"]
    assert len({x.q.tobytes() for x in first}) == len(first)


def test_agent_results_do_not_depend_on_how_many_agents_run(tiny_config):
    more = run_experiment(tiny_config.model_copy(update={"agents": 5}))
    few = run_experiment(tiny_config)
    key = lambda r: {(a.scenario, a.condition, a.agent): a.q.tobytes() for a in r.agents}  # noqa: E731
    small, big = key(few), key(more)
    # Autonomous agents 0..2 are identical; advised ones may differ only through the trainer.
    for k, v in small.items():
        if k[1] == "autonomous":
            assert big[k] == v


def test_seeds_are_keyed_by_names():
    s1 = agent_seed(1, "open", "autonomous", 0).generate_state(2)
    s2 = agent_seed(1, "open", "autonomous", 0).generate_state(2)
    s3 = agent_seed(1, "open", "policy_shaping", 0).generate_state(2)
    assert (s1 == s2).all() and not (s1 == s3).all()


def test_protocol_structure_and_trainer_choice(tiny_config):
    result = run_experiment(tiny_config)
    assert len(result.agents) == 2 * 4 * 3
    rows = summary_rows(result.agents)
    assert [(r["scenario"], r["condition"]) for r in rows][:4] == [
        ("open", c)
        for c in ("autonomous", "policy_shaping", "reward_shaping", "policy_and_reward_shaping")
    ]
    for scenario in ("open", "pillars"):
        pool = [a for a in result.agents if a.scenario == scenario and a.condition == "autonomous"]
        best = pick_trainer(pool)
        assert best.mean_return == max(a.mean_return for a in pool)
        np.testing.assert_array_equal(result.trainers[scenario], best.q)
    advised = [a for a in result.agents if a.condition == "policy_shaping"]
    assert all(sum(e.action_advice_intended for e in a.episodes) > 0 for a in advised)
    assert all(sum(e.reward_advice_intended for e in a.episodes) == 0 for a in advised)
    auto = [a for a in result.agents if a.condition == "autonomous"]
    assert all(
        sum(e.action_advice_intended + e.reward_advice_intended for e in a.episodes) == 0
        for a in auto
    )


def test_trainer_ties_go_to_the_lowest_spread():
    class R:
        def __init__(self, agent, mean, std):
            self.agent, self.mean_return, self.std_return = agent, mean, std

    assert pick_trainer([R(0, 10, 5), R(1, 10, 2), R(2, 9, 0)]).agent == 1


def test_trainer_from_file_is_used(tmp_path, tiny_config, open_table):
    q = np.zeros((400, 9))
    q[:, 8] = 1.0  # a trainer that always says "stop"
    save_q(tmp_path / "stop.npz", q, open_table)
    cfg = parse_config(
        {
            "scenarios": ["open"],
            "agents": 2,
            "episodes": 2,
            "trainer": {"source": "files", "files": {"open": "stop.npz"}},
            "conditions": [{"name": "ps", "policy_shaping": 1.0}],
        },
        base_dir=tmp_path,
    )
    result = run_experiment(cfg)
    np.testing.assert_array_equal(result.trainers["open"], q)
    # Every step's action is replaced by "stop": no episode gets anywhere.
    assert all(not e.reached and e.collisions == 0 for a in result.agents for e in a.episodes)


def test_write_results_files(tmp_path, tiny_config):
    result = run_experiment(tiny_config)
    paths = write_results(result, tmp_path)
    assert {p.name for p in paths.values()} >= {
        "config.toml",
        "episodes.csv",
        "summary.csv",
        "trainer_open.npz",
        "trainer_pillars.npz",
    }
    lines = (tmp_path / "episodes.csv").read_text().splitlines()
    assert len(lines) == 1 + 2 * 4 * 3 * 4
    assert lines[0].startswith("scenario,condition,agent,episode,return")
    # The resolved config written out loads back to the same config.
    import tomllib

    again = parse_config(tomllib.loads((tmp_path / "config.toml").read_text()))
    assert again == tiny_config


def test_summary_json_holds_the_summary_csv(tmp_path, tiny_config):
    import csv
    import json

    write_results(run_experiment(tiny_config.model_copy(update={"agents": 1})), tmp_path)
    data = json.loads((tmp_path / "summary.json").read_text())
    with (tmp_path / "summary.csv").open() as f:
        table = list(csv.DictReader(f))
    assert data["columns"] == list(table[0]) and len(data["rows"]) == len(table)
    for ours, theirs in zip(data["rows"], table, strict=True):
        assert ours["std_return"] is None and theirs["std_return"] == "nan"  # one agent
        assert float(theirs["mean_return"]) == ours["mean_return"]


def test_chunked_covers_all_items_in_order():
    items = list(range(23))
    chunks = chunked(items, 4)
    assert [x for c in chunks for x in c] == items and len(chunks) <= 4
    assert chunked([], 3) == []


@pytest.mark.parametrize("workers", [1, 2])
def test_progress_callback_sees_every_agent(tiny_config, workers):
    seen = []
    executor = SerialExecutor() if workers == 1 else ProcessExecutor(workers)
    with executor:
        run_experiment(tiny_config, executor, on_agent=lambda r: seen.append(r.agent))
    assert len(seen) == 24


def test_map_file_results_do_not_depend_on_its_path(tmp_path):
    """Seeds are keyed by the map's name, so a moved or re-pathed map gives the same numbers."""
    for d in ("here", "there"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "corridor.txt").write_text("....T\nS....\n")
    runs = [
        run_experiment(
            parse_config(
                {
                    "scenarios": [str(tmp_path / d / "corridor.txt")],
                    "agents": 2,
                    "episodes": 3,
                    "conditions": [{"name": "autonomous"}],
                }
            )
        )
        for d in ("here", "there")
    ]
    assert fingerprint(runs[0]) == fingerprint(runs[1])
