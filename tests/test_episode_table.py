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
