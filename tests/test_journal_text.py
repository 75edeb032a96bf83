"""The journal lines and episodes.csv rows built by hand (`run_folder.agent_text`) are the
bytes the general formatters (json.dumps in `journal_line`, the csv writer in `episode_text`)
write, for ordinary and hostile values alike (NaN, infinities, -0.0, huge and tiny floats,
names a CSV must quote)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.experiment import run_folder
from dronecoach.experiment.batch_text import wall_nanoseconds
from dronecoach.experiment.config import load_config
from dronecoach.experiment.run_folder import agent_text, batch_text, episode_text, journal_line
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
def agents(draw, n=None):
    n = draw(st.integers(0, 6)) if n is None else n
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


def _trained(pool: int, taught: int) -> list[AgentResult]:
    """Paper agents: `pool` unadvised ones, then `taught` of each advised condition, advised by
    the best of them through the paper's channel."""
    cfg = load_config("paper")
    from dronecoach.experiment.protocol import build_channel, make_trainer, pick_trainer

    plain = [c for c in cfg.conditions if not c.advised]
    unadvised = run_tasks(make_tasks(cfg, plain)[:pool])
    trainers = {s: make_trainer(cfg, pick_trainer(unadvised).q) for s in cfg.scenarios}
    advised = [c for c in cfg.conditions if c.advised]
    table = build_channel(cfg).channel.table()
    tasks = [t for t in make_tasks(cfg, advised, trainers, table) if t.agent < taught]
    return unadvised + run_tasks(tasks)


def test_real_agents_take_the_hand_built_path(monkeypatch):
    """Trained agents (unadvised and advised, with confusion counts) get the same bytes without
    the general formatters being called at all."""
    everyone = _trained(pool=4, taught=2)
    want = [expected("main", a, i == 0) for i, a in enumerate(everyone)]

    def general(*args, **kwargs):
        raise AssertionError("the general formatter ran for ordinary values")

    monkeypatch.setattr(run_folder, "journal_line", general)
    monkeypatch.setattr(run_folder, "episode_text", general)
    assert [agent_text("main", a, i == 0) for i, a in enumerate(everyone)] == want
    assert any(a.episodes._action is not None for a in everyone)  # confusion stacks packed too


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


# Values next to the compiled pass's limits, each dropped alone into an otherwise ordinary agent
EDGES = [*HOSTILE, 2.0**50, 2.0**50 - 0.5, -(2.0**50) + 0.5, 2.0**49 + 0.5, 0.25, -0.5, 1e16]


@st.composite
def ordinary_agent(draw, n):
    """An agent as the learners make it (halves, small counts, a float64 array of short wall
    times), with now and then one hostile value in its returns, counts or wall times."""
    stats = np.array(
        [
            [draw(st.integers(-4000, 4000)) / 2 for _ in range(2)]
            + [float(draw(st.integers(0, 600))) for _ in STATS[2:]]
            for _ in range(n)
        ],
        np.float64,
    ).reshape(n, len(STATS))
    walls = np.array([draw(st.floats(0, 10)) for _ in range(n)], np.float64)
    if n and draw(st.booleans()):
        value = draw(st.sampled_from(EDGES)) if draw(st.integers(0, 3)) else draw(floats)
        where, e = draw(st.sampled_from(["return", "count", "wall"])), draw(st.integers(0, n - 1))
        if where == "wall":
            walls[e] = value
        else:
            column = draw(
                st.integers(0, 1) if where == "return" else st.integers(2, len(STATS) - 1)
            )
            stats[e, column] = value
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    advised = draw(st.booleans())
    act = rng.integers(0, 4, size=(n, *ACTION_CONFUSION)).astype(np.uint8) if advised else None
    ev = rng.integers(0, 4, size=(n, *EVALUATION_CONFUSION)).astype(np.uint8) if advised else None
    q = rng.normal(size=(3, 9)) if draw(st.booleans()) else np.zeros((0, 0))
    return AgentResult(
        draw(names),
        draw(names),
        draw(st.integers(-5, 10**6)),
        EpisodeTable(stats, act, ev),
        walls,
        q,
    )


@st.composite
def batches(draw):
    """A worker chunk: ordinary agents of one episode count, now and then any other agent."""
    n = draw(st.integers(0, 6))
    batch = draw(st.lists(ordinary_agent(n) | agents(), min_size=0, max_size=6))
    keep = {id(a) for a in batch if a.q.size and draw(st.booleans())}
    return batch, keep


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")
@settings(max_examples=200, deadline=None)
@given(batch=batches(), phase=st.sampled_from(["main", "baseline"]), rows=st.booleans())
def test_a_batch_is_written_as_each_agent_alone(batch, phase, rows):
    """batch_text (the numbers of ordinary agents written in one compiled pass) gives each
    agent the general formatters' bytes, whatever the mix of ordinary and hostile agents."""
    agents_, keep = batch
    want = [expected(phase, a, id(a) in keep) for a in agents_]
    if not rows:
        want = [(line, None) for line, _ in want]
    assert batch_text(phase, agents_, keep, rows) == want


def test_real_batches_take_the_compiled_path(monkeypatch):
    """A trained chunk (every condition, advised agents with confusion counts, one trainer
    table kept) is written by the compiled pass alone, to the general formatters' bytes."""
    chunk = _trained(pool=6, taught=3)
    keep = {id(chunk[0])}
    want = [expected("main", a, id(a) in keep) for a in chunk]

    def per_agent(*args, **kwargs):
        raise AssertionError("an ordinary agent was formatted one at a time")

    monkeypatch.setattr(run_folder, "agent_text", per_agent)
    assert batch_text("main", chunk, keep) == want
    # the learners keep whole nanoseconds, which the compiled pass writes itself
    assert (wall_nanoseconds(np.stack([a.wall_seconds for a in chunk])) >= 0).all()


NANOSECOND_EDGES = [0, 1, 9, 10, 99_999, 100_000, 10**9 - 1, 10**9, 10**9 + 1, 123 * 10**9]


@settings(max_examples=300, deadline=None)
@given(
    ks=st.lists(
        st.integers(0, 10**14 - 1) | st.integers(0, 10**6) | st.sampled_from(NANOSECOND_EDGES),
        min_size=1,
        max_size=6,
    )
)
def test_whole_nanoseconds_are_written_as_repr_writes_them(ks):
    """Wall times of whole nanoseconds (positional from 1e-4 s, exponent below, whole
    seconds, up to a day) get repr's text from the compiled pass."""
    walls = np.array(ks, np.float64) / 1e9
    assert wall_nanoseconds(walls).tolist() == ks
    stats = np.ones((len(ks), len(STATS)))
    chunk = [
        AgentResult("open", "autonomous", k, EpisodeTable(stats), walls, np.zeros((0, 0)))
        for k in range(2)
    ]
    assert batch_text("main", chunk, set()) == [expected("main", a, False) for a in chunk]


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")
@pytest.mark.parametrize("where", ["return", "received", "count", "reached", "wall"])
@pytest.mark.parametrize("value", EDGES)
def test_each_edge_value_in_a_batch(where, value):
    """Every value next to the compiled pass's limits (-0.0, halves near 2**50, non-finite,
    huge, non-half returns), alone in one agent of an ordinary chunk."""
    column = {"return": 0, "received": 1, "count": 2, "reached": STATS.index("reached")}
    chunk = []
    for k in range(3):
        stats = np.tile(np.arange(len(STATS), dtype=np.float64), (4, 1))
        walls = np.array([0.25, 1e-5, 3.0, 0.1]) * (k + 1)
        if k == 1:
            if where == "wall":
                walls[2] = value
            else:
                stats[2, column[where]] = value
        chunk.append(
            AgentResult("open", "autonomous", k, EpisodeTable(stats), walls, np.zeros((0, 0)))
        )
    assert batch_text("main", chunk, set()) == [expected("main", a, False) for a in chunk]
