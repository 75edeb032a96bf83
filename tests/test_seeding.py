"""Agents' generators seeded in one pass (`core.seeding`) are numpy's: the same PCG64 state and
stream as `default_rng(SeedSequence(root, spawn_key=key))`, and a run's agents learn the same."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.core.seeding import agent_states
from dronecoach.experiment import tasks as tasks_module
from dronecoach.experiment.config import load_config
from dronecoach.experiment.tasks import make_tasks, run_task, run_tasks

word = st.integers(0, 2**32 - 1)
edge = st.sampled_from([0, 1, 2**31, 2**32 - 1])


@settings(max_examples=60, deadline=None)
@given(
    roots=st.lists(
        word | edge | st.integers(2**32, 2**70) | st.integers(-3, -1), min_size=1, max_size=8
    ),
    data=st.data(),
)
def test_states_are_numpys(roots, data):
    n = len(roots)
    keys = [(data.draw(word | edge), data.draw(word | edge)) for _ in range(n)]
    agents = [data.draw(word | edge | st.integers(2**32, 2**40)) for _ in range(n)]
    states = agent_states(roots, keys, agents)
    for root, key, agent, state in zip(roots, keys, agents, states, strict=True):
        one_word = all(0 <= v < 2**32 for v in (root, *key, agent))
        assert (state is not None) == one_word
        if state is None:
            continue
        ref = np.random.default_rng(np.random.SeedSequence(root, spawn_key=(*key, agent)))
        assert state == ref.bit_generator.state
        gen = np.random.Generator(np.random.PCG64())
        gen.bit_generator.state = state
        assert gen.random(40).tolist() == ref.random(40).tolist()


@pytest.mark.parametrize("one_pass_from", [1, 10_000])
def test_a_chunk_learns_what_each_agent_learns_alone(monkeypatch, one_pass_from):
    """run_tasks (one set-up per condition; seeds in one pass into a reused generator, or
    numpy's way) gives every agent exactly what run_task gives it on its own, advised
    conditions included."""
    cfg = load_config("paper")
    from dronecoach.experiment.protocol import build_channel, make_trainer, pick_trainer

    plain = [c for c in cfg.conditions if not c.advised]
    pool = run_tasks(make_tasks(cfg, plain)[:6])
    trainers = {s: make_trainer(cfg, pick_trainer(pool).q) for s in cfg.scenarios}
    table = build_channel(cfg).channel.table()
    tasks = [t for t in make_tasks(cfg, cfg.conditions, trainers, table) if t.agent < 3]
    alone = [run_task(t) for t in tasks]  # one task: numpy's SeedSequence and Generator
    monkeypatch.setattr(tasks_module, "VECTOR_SEEDS", one_pass_from)
    together = run_tasks(tasks)
    for a, b in zip(together, alone, strict=True):
        assert (a.scenario, a.condition, a.agent) == (b.scenario, b.condition, b.agent)
        assert a.episodes.stats.tobytes() == b.episodes.stats.tobytes()
        assert a.episodes.action_confusion.tobytes() == b.episodes.action_confusion.tobytes()
        assert a.q.tobytes() == b.q.tobytes()
