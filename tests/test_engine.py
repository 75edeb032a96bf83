"""The fast engine reads the env's transition table and equals the scalar Q-learning loop."""

import dataclasses

import numpy as np
import pytest

from dronecoach.channels import NOTHING, ChannelTable, DirectChannel, TableChannel
from dronecoach.core.rewards import ShapingRewards
from dronecoach.envs.uav_grid import UAVGridEnv
from dronecoach.learning import kernel as engine
from dronecoach.learning.qlearning import RETURN, STATS, STEPS, QLearningConfig, run_episode
from dronecoach.learning.trainer import Trainer

CFG = QLearningConfig()


def reference(
    table,
    seed,
    episodes,
    max_steps,
    cfg,
    trainer=None,
    channel=None,
    policy_shaping=0.0,
    reward_shaping=0.0,
):
    env = UAVGridEnv(table=table, max_steps=max_steps)
    rng = np.random.default_rng(seed)
    q = np.full((table.n_states, table.n_actions), cfg.q_init)
    stats = [
        run_episode(env, q, rng, max_steps, cfg, trainer, channel, policy_shaping, reward_shaping)
        for _ in range(episodes)
    ]
    return q, stats


def lossy_table(rng) -> ChannelTable:
    """A random channel: each intended advice has 5 possible deliveries, some rejected."""
    acts = [[int(v) for v in rng.choice([NOTHING, *range(9)], 5)] for _ in range(9)]
    evals = [[int(v) for v in rng.choice([NOTHING, 0, 1, 2, 3], 5)] for _ in range(4)]
    return ChannelTable.from_lists(acts, evals)


def trained_q(table, seed=0):
    return engine.run_agent(table, np.random.default_rng(seed), 10, 500, CFG).q


@pytest.mark.parametrize("scenario", ["open", "pillars"])
def test_autonomous_engine_equals_reference(scenario, open_table, pillars_table):
    table = open_table if scenario == "open" else pillars_table
    run = engine.run_agent(table, np.random.default_rng(3), 8, 300, CFG)
    q, stats = reference(table, 3, 8, 300, CFG)
    np.testing.assert_array_equal(run.q, q)
    assert [e.env_return for e in run.episodes] == [e.env_return for e in stats]
    assert [e.steps for e in run.episodes] == [e.steps for e in stats]
    assert [e.collisions for e in run.episodes] == [e.collisions for e in stats]


@pytest.mark.parametrize(
    ("judge", "availability", "accuracy", "lossy", "q_init", "wrong"),
    [
        ("outcome", 1.0, 1.0, False, 0.0, "uniform"),
        ("q_values", 0.7, 0.6, True, 0.0, "uniform"),
        ("outcome", 0.5, 0.8, True, 5.0, "uniform"),
        ("outcome", 0.9, 0.5, False, 0.0, "adjacent"),
        ("q_values", 1.0, 0.6, True, 0.0, "adjacent"),
    ],
)
def test_advised_engine_equals_reference(
    pillars_table, judge, availability, accuracy, lossy, q_init, wrong
):
    table = pillars_table
    trainer = Trainer(trained_q(table), judge, availability, accuracy, wrong)
    channel = TableChannel(lossy_table(np.random.default_rng(9))) if lossy else DirectChannel()
    cfg = dataclasses.replace(CFG, q_init=q_init)
    run = engine.run_agent(
        table, np.random.default_rng(5), 6, 400, cfg, trainer, channel.table(), 0.3, 0.4
    )
    q, stats = reference(table, 5, 6, 400, cfg, trainer, channel, 0.3, 0.4)
    np.testing.assert_array_equal(run.q, q)
    for fast, ref in zip(run.episodes, stats, strict=True):
        assert fast.received_return == pytest.approx(ref.received_return, abs=1e-9)
        assert (
            fast.action_advice_intended,
            fast.action_advice_delivered,
            fast.action_advice_different,
        ) == (ref.action_advice_intended, ref.action_advice_delivered, ref.action_advice_different)
        assert (
            fast.reward_advice_intended,
            fast.reward_advice_delivered,
            fast.reward_advice_different,
        ) == (ref.reward_advice_intended, ref.reward_advice_delivered, ref.reward_advice_different)
        np.testing.assert_array_equal(fast.action_confusion, ref.action_confusion)
        np.testing.assert_array_equal(fast.evaluation_confusion, ref.evaluation_confusion)
    assert (
        sum(e.action_advice_intended for e in stats) > 0
        and sum(e.reward_advice_intended for e in stats) > 0
    )


def test_engine_and_env_read_the_same_table(open_table):
    """Rewire one transition: both the env and the engine follow the altered table."""
    s0 = open_table.start_state
    next_state = open_table.next_state.copy()
    reward = open_table.reward.copy()
    target_state = int(np.flatnonzero(open_table.terminal)[0])
    next_state[s0, 8] = target_state  # "stop" at the start now teleports to the exit...
    reward[s0, 8] = 1000.0  # ...and pays for it
    outcome = open_table.outcome.copy()
    outcome[s0, 8] = 3
    table = dataclasses.replace(open_table, next_state=next_state, reward=reward, outcome=outcome)
    env = UAVGridEnv(table=table)
    env.reset(seed=0)
    obs, r, terminated, _, _ = env.step(8)
    assert (obs, r, terminated) == (target_state, 1000.0, True)
    explore = QLearningConfig(epsilon=1.0)
    run = engine.run_agent(table, np.random.default_rng(1), 40, 60, explore)
    q, _ = reference(table, 1, 40, 60, explore)
    np.testing.assert_array_equal(run.q, q)
    assert run.q[s0, 8] > 90  # the engine found the rewired shortcut...
    plain = engine.run_agent(open_table, np.random.default_rng(1), 40, 60, explore)
    assert plain.q[s0, 8] < 50  # ...which the original table does not have


def test_single_update_is_the_q_learning_rule(open_table):
    """One greedy step from a known Q: Q(s,a) += alpha (r + gamma max Q(s') - Q(s,a))."""
    table = open_table
    cfg = QLearningConfig(alpha=0.5, gamma=0.9, epsilon=0.0)
    s = table.start_state
    rng = np.random.default_rng(0)
    q = np.zeros((table.n_states, table.n_actions))
    q[s, 4] = 2.0  # forward is greedy
    s2 = table.next_state[s, 4]
    q[s2, :] = 1.0
    q[s2, 3] = 3.0
    expected = 2.0 + 0.5 * (table.reward[s, 4] + 0.9 * 3.0 - 2.0)
    world = engine.world_of(table, start=s)
    learner = engine.Learner(cfg.alpha, cfg.gamma, cfg.epsilon)
    advice = engine.no_advice(q, 1, np.array(ShapingRewards().by_class()))
    ident = DirectChannel().table()
    wires = engine.Channel(
        ident.actions, ident.action_counts, ident.evaluations, ident.evaluation_counts
    )
    out = engine.Record(
        np.zeros((1, len(STATS))), np.zeros((1, 9, 10), np.int64), np.zeros((1, 4, 5), np.int64)
    )
    engine.episode(q, world, learner, advice, wires, out, rng, rng, 1, 0, 0)
    assert q[s, 4] == pytest.approx(expected)
    assert out.stats[0, STEPS] == 1 and out.stats[0, RETURN] == table.reward[s, 4]


def test_greedy_ties_are_broken_at_random(open_table):
    """From an all-zero Q-table the first actions spread over all nine actions."""
    first = []
    for seed in range(300):
        run = engine.run_agent(open_table, np.random.default_rng(seed), 1, 1, CFG)
        first.append(int(np.flatnonzero(run.q[open_table.start_state])[0]))
    counts = np.bincount(first, minlength=9)
    assert counts.min() > 15  # expected 33 each; all-to-one-action would fail


def test_adjacent_wrong_evaluations_are_one_grade_off():
    """With wrong_evaluation = "adjacent" an error is a neighbouring class; "uniform" (the
    paper's) reaches every other class, "perfect" included, from "very bad"."""
    from dronecoach.core import draws
    from dronecoach.learning.algorithm import garble_evaluation

    row = np.zeros(draws.N_DRAWS)
    row[draws.REWARD + draws.ACCURATE] = 0.99  # wrong for any accuracy below 0.99
    for meant in range(4):
        seen_adj, seen_uni = set(), set()
        for u in np.linspace(0, 0.999, 50):
            row[draws.REWARD + draws.WRONG] = u
            seen_adj.add(int(garble_evaluation(row, 0.5, meant, 4, True)))
            seen_uni.add(int(garble_evaluation(row, 0.5, meant, 4, False)))
        assert seen_adj == {m for m in (meant - 1, meant + 1) if 0 <= m < 4}
        assert seen_uni == set(range(4)) - {meant}
    row[draws.REWARD + draws.ACCURATE] = 0.1  # right: what was meant, either way
    assert garble_evaluation(row, 0.5, 2, 4, True) == garble_evaluation(row, 0.5, 2, 4, False) == 2
