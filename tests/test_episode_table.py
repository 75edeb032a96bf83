"""An agent's episodes kept as the learner's arrays (EpisodeTable) are the same episodes as a
list of EpisodeStats, and a worker's pre-formatted journal text is the text the run process
would format."""

import pickle

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.experiment.config import load_config
from dronecoach.experiment.run_folder import MAIN, batch_lines, episode_text, pack_batch
from dronecoach.experiment.tasks import make_tasks, run_tasks
from dronecoach.learning.qlearning import (
    ACTION_CONFUSION,
    EVALUATION_CONFUSION,
    STATS,
    EpisodeStats,
    EpisodeTable,
)
from dronecoach.sweep.store import encode_episodes


def fields(e: EpisodeStats) -> tuple:
    return (
        *(getattr(e, n) for n in STATS),
        e.action_confusion.tolist(),
        e.evaluation_confusion.tolist(),
    )


@settings(max_examples=40, deadline=None)
@given(
    episodes=st.integers(0, 12),
    top=st.sampled_from([0, 1, 255, 256, 65_535, 65_536, 2**31]),
    seed=st.integers(0, 2**32 - 1),
)
def test_table_gives_the_episodes_of_the_list(episodes, top, seed):
    """Whatever the counts (zero, a byte, two, four or eight bytes' worth), the table gives
    back exactly the EpisodeStats the list holds, also after pickling and slicing."""
    rng = np.random.default_rng(seed)
    stats = rng.integers(0, 500, size=(episodes, len(STATS))).astype(float)
    stats[:, :2] = rng.normal(900, 300, size=(episodes, 2))
    stats[:, STATS.index("reached")] = rng.integers(0, 2, size=episodes)
    act = rng.integers(0, top + 1, size=(episodes, *ACTION_CONFUSION))
    ev = rng.integers(0, top + 1, size=(episodes, *EVALUATION_CONFUSION))
    listed = [EpisodeStats.from_record(s, a, v) for s, a, v in zip(stats, act, ev, strict=True)]
    table = EpisodeTable(stats, act, ev)
    again = pickle.loads(pickle.dumps(table))
    for t in (table, again, EpisodeTable.of(listed)):
        assert len(t) == episodes
        assert [fields(e) for e in t] == [fields(e) for e in listed]
        assert [fields(e) for e in t[1:-1]] == [fields(e) for e in listed[1:-1]]
        assert encode_episodes(t) == encode_episodes(listed)
        totals = t.confusion_totals()
        assert totals[0].tolist() == act.sum(axis=0, dtype=np.int64).tolist()


def test_worker_text_is_the_run_process_text():
    """What pack_batch formats on a worker is byte for byte what the run process formats."""
    cfg = load_config("paper")
    agents = run_tasks(make_tasks(cfg, cfg.conditions[:1])[:6])
    pool = frozenset({cfg.conditions[0].name})
    batch = pickle.loads(pickle.dumps(pack_batch(MAIN, pool, agents)))
    assert batch.journal == batch_lines(MAIN, pool, agents)
    assert batch.rows == episode_text(agents)
    assert [a.agent for a in batch] == [a.agent for a in agents]
    # Of the pool only each scenario's best agent of the batch keeps its Q-table.
    assert batch.journal.count('"q":null') == len(agents) - 1


@settings(max_examples=60, deadline=None)
@given(
    agents=st.integers(1, 30),
    episodes=st.integers(1, 300),
    scale=st.sampled_from([0.5, 1e-3, 1.0, 1e6, 1e300]),
    seed=st.integers(0, 2**32 - 1),
)
def test_return_moments_are_each_agents_own(agents, episodes, scale, seed):
    """The agents' means and spreads read as one array are the bits each agent's
    mean_return and std_return give (what pick_trainer and the report rank by)."""
    from dronecoach.experiment.protocol import pick_trainer
    from dronecoach.experiment.tasks import AgentResult, return_moments

    rng = np.random.default_rng(seed)
    group = []
    for i in range(agents):
        stats = np.zeros((episodes, len(STATS)))
        stats[:, 0] = (
            np.round(rng.normal(0, 1, episodes) * scale * 2) / 2
            if scale == 0.5
            else (rng.normal(0, 1, episodes) * scale)
        )
        group.append(AgentResult("s", "c", i, EpisodeTable(stats), np.zeros(episodes), np.ones(1)))
    means, stds = return_moments(group)
    assert means == [a.mean_return for a in group]
    assert stds == [a.std_return for a in group]
    assert pick_trainer(group) is min(group, key=lambda r: (-r.mean_return, r.std_return, r.agent))


def test_a_batch_travels_as_stacked_arrays_and_comes_back_the_same():
    """A worker's batch is pickled as a few stacked arrays (Batch.__reduce__): every agent
    comes back with the same names, episodes (stats and confusion stacks), wall times and
    Q-table; a batch with anything else in it travels as it is."""
    from dronecoach.channels import DirectChannel
    from dronecoach.experiment.protocol import _drop_q, make_trainer, pick_trainer
    from dronecoach.experiment.run_folder import _stack_agents
    from dronecoach.experiment.tasks import AgentResult

    cfg = load_config("paper")
    plain = [c for c in cfg.conditions if not c.advised]
    pool = run_tasks(make_tasks(cfg, plain)[:8])
    trainer = make_trainer(cfg, pick_trainer(pool).q)
    advised = [c for c in cfg.conditions if c.advised]
    trainers = {s: trainer for s in cfg.scenarios}
    agents = pool[:4] + run_tasks(make_tasks(cfg, advised, trainers, DirectChannel().table())[:4])
    _drop_q(agents[1:])  # one kept Q-table, the rest dropped, as a chunk sends them
    batch = pack_batch(MAIN, frozenset({plain[0].name}), agents)
    back = pickle.loads(pickle.dumps(batch))
    assert _stack_agents(batch) is not None
    assert (back.phase, back.journal, back.rows) == (batch.phase, batch.journal, batch.rows)
    assert len(back) == len(batch)
    for a, b in zip(batch, back, strict=True):
        assert (a.scenario, a.condition, a.agent) == (b.scenario, b.condition, b.agent)
        assert type(a.agent) is type(b.agent)
        assert np.array_equal(a.episodes.stats, b.episodes.stats)
        assert np.array_equal(a.episodes.action_confusion, b.episodes.action_confusion)
        assert np.array_equal(a.episodes.evaluation_confusion, b.episodes.evaluation_confusion)
        assert (a.episodes._action is None) == (b.episodes._action is None)
        assert a.wall_seconds.tobytes() == b.wall_seconds.tobytes()
        assert a.q.shape == b.q.shape and a.q.tobytes() == b.q.tobytes()
    assert any(b.episodes._action is not None for b in back)  # advised stacks came back
    assert back[0].q.size  # the kept table
    # Anything else (episodes as a list, walls as a list) travels as it is.
    odd = AgentResult("open", "c", 0, list(agents[0].episodes), [0.1] * 20, np.ones(2))
    mixed = pack_batch(MAIN, frozenset(), [odd, *agents[1:3]])
    assert _stack_agents(mixed) is None
    again = pickle.loads(pickle.dumps(mixed))
    assert again.journal == mixed.journal and again[0].wall_seconds == [0.1] * 20
    assert np.array_equal(
        EpisodeTable.of(again[0].episodes).stats, EpisodeTable.of(odd.episodes).stats
    )
