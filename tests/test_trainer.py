"""Advice frequencies and trainer files."""

import numpy as np
import pytest

from dronecoach.channels import DirectChannel
from dronecoach.core import Evaluation, Outcome, build_table, draws, load_scenario
from dronecoach.errors import UserError
from dronecoach.learning import kernel as engine
from dronecoach.learning.algorithm import greedy
from dronecoach.learning.qlearning import QLearningConfig
from dronecoach.learning.trainer import Trainer, load_q, save_q

N = 20_000


def within(count: int, n: int, p: float, sigmas: float = 5.0) -> bool:
    return abs(count - n * p) <= sigmas * np.sqrt(n * p * (1 - p)) + 1


@pytest.fixture(scope="module")
def rows():
    return np.random.default_rng(11).random((N, draws.N_DRAWS))


@pytest.fixture(scope="module")
def trainer_q():
    table = build_table(load_scenario("open"))
    return engine.run_agent(table, np.random.default_rng(0), 20, 500, QLearningConfig()).q


@pytest.mark.parametrize(("l_a", "availability"), [(0.15, 1.0), (0.5, 0.47), (1.0, 0.24)])
def test_policy_advice_rate_is_la_times_availability(rows, trainer_q, l_a, availability):
    t = Trainer(trainer_q, availability=availability)
    given = sum(t.advise_action(0, r, l_a, DirectChannel()) is not None for r in rows)
    assert within(given, N, l_a * availability)


@pytest.mark.parametrize(("l_rho", "availability"), [(0.15, 1.0), (0.6, 0.5)])
def test_reward_advice_rate_is_lrho_times_availability(rows, trainer_q, l_rho, availability):
    t = Trainer(trainer_q, availability=availability)
    given = sum(
        t.advise_evaluation(0, 4, Outcome.CLOSER, r, l_rho, DirectChannel()) is not None
        for r in rows
    )
    assert within(given, N, l_rho * availability)


@pytest.mark.parametrize("accuracy", [1.0, 0.95, 0.47])
def test_accuracy_sets_how_often_the_intended_advice_is_right(rows, trainer_q, accuracy):
    t = Trainer(trainer_q, accuracy=accuracy)
    s = 0  # the start state: visited in every episode, one clear greedy action
    right = greedy(trainer_q, s, 0.0)
    assert len(np.flatnonzero(trainer_q[s] >= trainer_q[s].max() - 1e-9)) == 1
    advice = [t.advise_action(s, r, 1.0, DirectChannel()) for r in rows]
    correct = sum(a.intended == right for a in advice)
    assert within(correct, N, accuracy)
    wrong = [a.intended for a in advice if a.intended != right]
    if wrong:  # wrong advice is spread uniformly over the eight other actions
        counts = np.bincount(wrong, minlength=9)
        assert counts[right] == 0
        assert all(within(c, len(wrong), 1 / 8) for i, c in enumerate(counts) if i != right)
    evals = [t.advise_evaluation(s, 4, Outcome.FURTHER, r, 1.0, DirectChannel()) for r in rows]
    assert within(sum(e.intended == Evaluation.BAD for e in evals), N, accuracy)


def test_engine_advice_counts_match_probabilities(open_table, trainer_q):
    trainer = Trainer(trainer_q, availability=0.5)
    run = engine.run_agent(
        open_table,
        np.random.default_rng(4),
        200,
        500,
        QLearningConfig(),
        trainer,
        DirectChannel().table(),
        0.2,
        0.3,
    )
    steps = sum(e.steps for e in run.episodes)
    assert within(sum(e.action_advice_intended for e in run.episodes), steps, 0.2 * 0.5)
    assert within(sum(e.reward_advice_intended for e in run.episodes), steps, 0.3 * 0.5)
    assert all(
        e.action_advice_delivered == e.action_advice_intended and e.action_advice_different == 0
        for e in run.episodes
    )


def test_outcome_judge_maps_outcomes_to_classes(trainer_q):
    t = Trainer(trainer_q)
    assert [t.evaluate(0, 0, o) for o in Outcome] == [0, 1, 2, 3]


def test_q_values_judge_uses_only_the_trainer_q():
    q = np.zeros((1, 9))
    q[0] = [5, 1, 2, 3, 9, 0, -4, -5, 4]  # mean 15/9 = 1.67
    t = Trainer(q, judge="q_values")
    assert t.evaluate(0, 4, Outcome.COLLISION) == Evaluation.WELL  # greedy, whatever the outcome
    assert t.evaluate(0, 3, Outcome.CLOSER) == Evaluation.BAD  # above the mean
    assert t.evaluate(0, 1, Outcome.CLOSER) == Evaluation.VERY_BAD  # below the mean
    assert t.evaluate(0, 6, Outcome.TARGET) == Evaluation.PERFECT


def test_trainer_file_round_trip_and_checks(tmp_path, open_table, pillars_table, trainer_q):
    path = tmp_path / "t.npz"
    save_q(path, trainer_q, open_table)
    np.testing.assert_array_equal(load_q(path, open_table), trainer_q)
    with pytest.raises(UserError, match="trained on map 'open'"):
        load_q(path, pillars_table)
    with pytest.raises(UserError, match="does not exist"):
        load_q(tmp_path / "missing.npz", open_table)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(UserError, match="not a dronecoach trainer"):
        load_q(tmp_path / "junk.npz", open_table)
