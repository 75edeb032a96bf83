"""The journal lines and episodes.csv rows built by hand (`run_folder.agent_text`) are the
bytes the general formatters (json.dumps in `journal_line`, the csv writer in `episode_text`)
write, for ordinary and hostile values alike (NaN, infinities, -0.0, huge and tiny floats,
names a CSV must quote)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.experiment import run_folder
from dronecoach.experiment.config import load_config
from dronecoach.experiment.run_folder import agent_text, episode_text, journal_line
from dronecoach.experiment.tasks import AgentResult, make_tasks, run_tasks
from dronecoach.learning.qlearning import (
    ACTION_CONFUSION,
    EVALUATION_CONFUSION,
    STATS,
    EpisodeTable,
)

HOSTILE = [
    float("nan"),
    float("inf"),
    float("-inf"),
    -0.0,
    0.0,
    1e300,
    -1e300,
    5e-324,
    2.2250738585072014e-308,
    2.0**53,
    2.0**63,
    -(2.0**70),
    0.1,
    1 / 3,
]
floats = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(HOSTILE)
# Ordinary values (what the learners give: returns in halves, small counts, short walls) take
# the hand-built path; hostile ones mostly the general one. Either way the bytes must agree.
ordinary = {
    "return": st.integers(-4000, 4000).map(lambda k: k / 2) | st.floats(-1e6, 1e6),
    "count": st.integers(0, 600).map(float) | st.integers(-5, 10**7).map(float),
    "wall": st.floats(0, 10),
}
hostile = {
    "return": ordinary["return"] | floats,
    "count": ordinary["count"] | floats,
    "wall": ordinary["wall"] | floats,
}
names = st.sampled_from(["open", "house", "autonomous", "a,b", 'say "hi"', "x\ny", "50%", "é"])


def expected(phase: str, agent: AgentResult, keep_q: bool) -> tuple[str, str]:
    return journal_line(phase, agent, keep_q), episode_text([agent])[0]


@st.composite
def agents(draw):
    n = draw(st.integers(0, 6))
    pick = hostile if draw(st.booleans()) else ordinary
    returns, counts = pick["return"], pick["count"]
    stats = np.array(
        [[draw(returns), draw(returns)] + [draw(counts) for _ in STATS[2:]] for _ in range(n)],
        np.float64,
    ).reshape(n, len(STATS))
    top = draw(st.sampled_from([0, 1, 300, 70_000]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    act = rng.integers(0, top + 1, size=(n, *ACTION_CONFUSION)) if draw(st.booleans()) else None
    ev = rng.integers(0, top + 1, size=(n, *EVALUATION_CONFUSION)) if act is not None else None
    walls = [draw(pick["wall"]) for _ in range(n)]
    wall_seconds = np.array(walls) if draw(st.booleans()) else walls
    q = rng.normal(size=(3, 9)) if draw(st.booleans()) else np.zeros((0, 0))
    return AgentResult(
        draw(names),
        draw(names),
        draw(st.integers(0, 10**6)),
        EpisodeTable(stats, act, ev),
        wall_seconds,
        q,
    )


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")
@settings(max_examples=200, deadline=None)
@given(agent=agents(), phase=st.sampled_from(["main", "baseline"]), keep_q=st.booleans())
def test_hand_built_text_is_the_general_text(agent, phase, keep_q):
    keep_q = keep_q and agent.q.size > 0
    assert agent_text(phase, agent, keep_q) == expected(phase, agent, keep_q)
    assert agent_text(phase, agent, keep_q, rows=False) == (
        journal_line(phase, agent, keep_q),
        None,
    )


def test_real_agents_take_the_hand_built_path(monkeypatch):
    """Trained agents (unadvised and advised, with confusion counts) get the same bytes without
    the general formatters being called at all."""
    cfg = load_config("paper")
    from dronecoach.experiment.protocol import build_channel, make_trainer, pick_trainer

    plain = [c for c in cfg.conditions if not c.advised]
    pool = run_tasks(make_tasks(cfg, plain)[:4])
    trainers = {s: make_trainer(cfg, pick_trainer(pool).q) for s in cfg.scenarios}
    advised = [c for c in cfg.conditions if c.advised]
    table = build_channel(cfg).channel.table()
    taught = run_tasks([t for t in make_tasks(cfg, advised, trainers, table) if t.agent < 2])
    everyone = pool + taught
    want = [expected("main", a, i == 0) for i, a in enumerate(everyone)]

    def general(*args, **kwargs):
        raise AssertionError("the general formatter ran for ordinary values")

    monkeypatch.setattr(run_folder, "journal_line", general)
    monkeypatch.setattr(run_folder, "episode_text", general)
    assert [agent_text("main", a, i == 0) for i, a in enumerate(everyone)] == want
    assert any(a.episodes._action is not None for a in taught)  # confusion stacks packed too


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 2.0**60])
def test_an_unusual_value_takes_the_general_path(value):
    stats = np.zeros((2, len(STATS)))
    stats[1, 0] = value
    agent = AgentResult("open", "autonomous", 0, EpisodeTable(stats), [0.5, 0.25], np.zeros((0, 0)))
    assert agent_text("main", agent, False) == expected("main", agent, False)


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")
def test_most_generated_agents_are_ordinary():
    """The property above exercises the hand-built path, not only the fallback."""
    fast = []
    real = run_folder.journal_line

    @settings(max_examples=100, deadline=None, derandomize=True, database=None)
    @given(agent=agents())
    def probe(agent):
        called = []
        run_folder.journal_line = lambda *a: called.append(1) or real(*a)
        try:
            agent_text("main", agent, False)
        finally:
            run_folder.journal_line = real
        fast.append(not called)

    probe()
    assert sum(fast) >= 10
