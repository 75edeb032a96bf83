"""A batch of agents in one compiled call learns what each learns alone.

`kernel.run_prepared_batch` runs a condition's agents in one call, each drawing from PCG64
words (`kernel.pcg64_random`) instead of a numpy Generator; these hold the words' stream to
numpy's and every agent's episodes and Q-table to `run_prepared`'s, bit for bit.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.channels import DirectChannel
from dronecoach.core import seeding
from dronecoach.experiment.config import load_config
from dronecoach.experiment.protocol import make_trainer, pick_trainer
from dronecoach.experiment.tasks import _grid_setup, make_tasks, run_tasks
from dronecoach.learning import kernel


def _generator(state: int, inc: int) -> np.random.Generator:
    g = np.random.Generator(np.random.PCG64(0))
    g.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": state, "inc": inc},
        "has_uint32": 0,
        "uinteger": 0,
    }
    return g


@settings(max_examples=100, deadline=None)
@given(
    state=st.integers(0, 2**128 - 1),
    inc=st.integers(0, 2**127 - 1).map(lambda i: 2 * i + 1),
    draws=st.integers(1, 200),
)
def test_pcg64_words_draw_numpys_stream(state, inc, draws):
    words = np.array(seeding.pcg64_words(state, inc), np.uint64)
    got = np.array([kernel.pcg64_random(words) for _ in range(draws)])
    assert got.tobytes() == _generator(state, inc).random(draws).tobytes()


def _check_batch(tasks):
    setup = _grid_setup(tasks[0])
    keys = [(t.condition.name, t.agent) for t in tasks]
    roots = [t.seed for t in tasks]
    from dronecoach.experiment.tasks import scenario_label, seed_key

    names = [seed_key(scenario_label(t.scenario), t.condition.name) for t in tasks]
    states = seeding.agent_states(roots, names, [t.agent for t in tasks])
    words = np.array(
        [seeding.pcg64_words(s["state"]["state"], s["state"]["inc"]) for s in states], np.uint64
    )
    runs = kernel.run_prepared_batch(setup, words, tasks[0].max_steps)
    assert len(runs) == len(keys)
    for task, run in zip(tasks, runs, strict=True):
        alone = kernel.run_prepared(
            setup, np.random.default_rng(task.seed_sequence), task.max_steps
        )
        assert run.episodes.stats.tobytes() == alone.episodes.stats.tobytes()
        assert np.array_equal(run.episodes.action_confusion, alone.episodes.action_confusion)
        assert np.array_equal(
            run.episodes.evaluation_confusion, alone.episodes.evaluation_confusion
        )
        assert run.q.tobytes() == alone.q.tobytes()
        assert run.wall_seconds.shape == alone.wall_seconds.shape
    return runs


def test_a_batch_learns_what_each_agent_learns_alone():
    cfg = load_config("paper")
    plain = [c for c in cfg.conditions if not c.advised]
    pool = _check_batch(make_tasks(cfg, plain)[:12])
    assert all(r.episodes._action is None for r in pool)  # unadvised: nothing counted
    q = pick_trainer(run_tasks(make_tasks(cfg, plain)[:6])).q
    trainers = {s: make_trainer(cfg, q) for s in cfg.scenarios}
    for cond in (c for c in cfg.conditions if c.advised):
        runs = _check_batch(make_tasks(cfg, [cond], trainers, DirectChannel().table())[:6])
        assert any(
            r.episodes._action is not None or r.episodes._evaluation is not None for r in runs
        )


def test_a_chunk_gives_each_agent_what_it_learns_alone_across_conditions():
    """run_tasks batches runs of one condition; a chunk that crosses conditions and holds
    more than the fast pass's minimum gives each agent its own episodes."""
    cfg = load_config("paper").model_copy(update={"agents": 20})
    tasks = make_tasks(cfg, [c for c in cfg.conditions if not c.advised])  # 2 scenarios
    chunk = run_tasks(tasks[10:50])
    for task, got in zip(tasks[10:50], chunk, strict=True):
        alone = run_tasks([task])[0]
        assert (got.scenario, got.condition, got.agent) == (
            alone.scenario,
            alone.condition,
            alone.agent,
        )
        assert got.episodes.stats.tobytes() == alone.episodes.stats.tobytes()
        assert got.q.tobytes() == alone.q.tobytes()
