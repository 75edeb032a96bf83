"""Tabular Q-learning with two sources of advice (the paper's Algorithm 1), read top to bottom.

This is the reference learner: it drives any Gymnasium environment of ours (grid or physics)
one step at a time, and any advice channel (a table, a live person). `learning.kernel` runs
the same algorithm compiled on the transition table; both call the step pieces of
`learning.algorithm`, and tests hold the two to identical results on identical draws.

Per step: pick a_t epsilon-greedily (random tie-breaking); with probability L_a the trainer's
advice replaces it; take a_t; with probability L_rho the trainer's evaluation replaces the
reward; update Q with the executed action and the delivered reward.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

from dronecoach.channels import AdviceChannel
from dronecoach.core import draws
from dronecoach.core.actions import ACTION_NAMES, EVALUATION_NAMES, OUTCOME_NAMES, Outcome
from dronecoach.core.rewards import ShapingRewards
from dronecoach.learning.algorithm import choose_action, record, update
from dronecoach.learning.schedule import AdviceRate
from dronecoach.learning.trainer import Advice, Trainer

OUTCOME_BY_NAME = {name: i for i, name in enumerate(OUTCOME_NAMES)}
N_ACTIONS, N_EVALUATIONS = len(ACTION_NAMES), len(EVALUATION_NAMES)


@dataclass(frozen=True)
class QLearningConfig:
    """Hyper-parameters of the paper (Section "Experimental Setup"); also the schema of the
    experiment file's `[agent]` table."""

    __pydantic_config__: ClassVar[dict] = {"extra": "forbid"}

    alpha: float = 0.1
    gamma: float = 0.95
    epsilon: float = 0.1
    q_init: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha}")
        for name in ("gamma", "epsilon"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")


# Confusion matrices: intended advice (rows) x delivered advice, last column "nothing arrived".
ACTION_CONFUSION = (N_ACTIONS, N_ACTIONS + 1)
EVALUATION_CONFUSION = (N_EVALUATIONS, N_EVALUATIONS + 1)


def _action_confusion() -> np.ndarray:
    return np.zeros(ACTION_CONFUSION, np.int64)


def _evaluation_confusion() -> np.ndarray:
    return np.zeros(EVALUATION_CONFUSION, np.int64)


@dataclass
class EpisodeStats:
    """What one episode did; advice counts are per kind (ps: actions, rs: evaluations).

    The confusion matrices count intended (rows) against delivered advice (columns; the last
    column: nothing arrived).
    """

    env_return: float = 0.0
    received_return: float = 0.0
    steps: int = 0
    collisions: int = 0
    reached: bool = False
    action_advice_intended: int = 0
    action_advice_delivered: int = 0
    action_advice_different: int = 0
    reward_advice_intended: int = 0
    reward_advice_delivered: int = 0
    reward_advice_different: int = 0
    action_confusion: np.ndarray = field(default_factory=_action_confusion)
    evaluation_confusion: np.ndarray = field(default_factory=_evaluation_confusion)

    @classmethod
    def from_record(
        cls,
        scalars: Sequence[float],
        actions: np.ndarray | None = None,
        evaluations: np.ndarray | None = None,
    ) -> EpisodeStats:
        """Build from the scalar fields in `STATS` order (a learner's stats vector or a stored
        row) and, if known, the two confusion matrices (they follow the scalars)."""
        if isinstance(scalars, np.ndarray):
            scalars = scalars.tolist()
        values = [cast(v) for cast, v in zip(_CASTS, scalars, strict=True)]
        if actions is None:
            return cls(*values)
        return cls(*values, actions, evaluations)


# The scalar fields of EpisodeStats, as slots of the stats vector both learners fill.
STATS: tuple[str, ...] = tuple(
    f.name for f in fields(EpisodeStats) if not f.name.endswith("_confusion")
)
RETURN, RECEIVED, STEPS, COLLISIONS, REACHED = (
    STATS.index(n) for n in ("env_return", "received_return", "steps", "collisions", "reached")
)
PS_ADVICE, RS_ADVICE = STATS.index("action_advice_intended"), STATS.index("reward_advice_intended")
_CASTS = tuple(
    {"float": float, "int": int, "bool": bool}[f.type]
    for f in fields(EpisodeStats)
    if f.name in STATS
)


def _small(counts: np.ndarray) -> np.ndarray | None:
    """Non-negative counts in the smallest unsigned dtype that holds them (None: all zero)."""
    top = int(counts.max()) if counts.size else 0
    if top == 0:
        return None
    for dtype in (np.uint8, np.uint16, np.uint32):
        if top <= np.iinfo(dtype).max:
            return counts.astype(dtype)
    return np.ascontiguousarray(counts, np.int64)


class EpisodeTable(Sequence[EpisodeStats]):
    """An agent's episodes as the learner's arrays: what a list of EpisodeStats holds, column
    by column, in about a tenth of the memory (the kernel's record, kept as it comes).

    `stats` is (episodes, len(STATS)) float64 in STATS order (the vector both learners fill);
    the confusion matrices are kept in the smallest dtype that holds their counts, or not at
    all where they are zero (an unadvised agent). Indexing or iterating gives the same
    EpisodeStats the list would; `column(name)` and the `*_confusion` arrays (int64) are what
    tables, statistics and the journal read without building an object per episode.
    """

    __slots__ = ("_action", "_evaluation", "stats")

    def __init__(
        self,
        stats: np.ndarray,
        action_confusion: np.ndarray | None = None,
        evaluation_confusion: np.ndarray | None = None,
    ):
        self.stats = np.ascontiguousarray(stats, np.float64).reshape(-1, len(STATS))
        self._action = None if action_confusion is None else _small(action_confusion)
        self._evaluation = None if evaluation_confusion is None else _small(evaluation_confusion)

    @classmethod
    def of(cls, episodes: Sequence[EpisodeStats]) -> EpisodeTable:
        """The table of episodes (itself when it already is one)."""
        if isinstance(episodes, EpisodeTable):
            return episodes
        stats = np.array([[getattr(e, n) for n in STATS] for e in episodes], np.float64)
        if not episodes:
            return cls(stats.reshape(0, len(STATS)))
        act = np.stack([e.action_confusion for e in episodes])
        ev = np.stack([e.evaluation_confusion for e in episodes])
        return cls(stats, act, ev)

    def __len__(self) -> int:
        return self.stats.shape[0]

    def __getitem__(self, i):
        if isinstance(i, slice):
            act, ev = self._action, self._evaluation
            return EpisodeTable(
                self.stats[i],
                None if act is None else act[i],
                None if ev is None else ev[i],
            )
        act, ev = self.action_confusion_of(i), self.evaluation_confusion_of(i)
        return EpisodeStats.from_record(self.stats[i], act, ev)

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def __reduce__(self):
        return (_table_from, (self.stats, self._action, self._evaluation))

    def column(self, name: str) -> np.ndarray:
        """One scalar field over the episodes, a contiguous float64 array (ints and bools as
        their float values, as the learners count them)."""
        return self.stats[:, STATS.index(name)].copy()

    def action_confusion_of(self, i: int) -> np.ndarray:
        if self._action is None:
            return _action_confusion()
        return self._action[i].astype(np.int64)

    def evaluation_confusion_of(self, i: int) -> np.ndarray:
        if self._evaluation is None:
            return _evaluation_confusion()
        return self._evaluation[i].astype(np.int64)

    @property
    def action_confusion(self) -> np.ndarray:
        """(episodes, *ACTION_CONFUSION) int64."""
        if self._action is None:
            return np.zeros((len(self), *ACTION_CONFUSION), np.int64)
        return self._action.astype(np.int64)

    @property
    def evaluation_confusion(self) -> np.ndarray:
        """(episodes, *EVALUATION_CONFUSION) int64."""
        if self._evaluation is None:
            return np.zeros((len(self), *EVALUATION_CONFUSION), np.int64)
        return self._evaluation.astype(np.int64)

    def confusion_totals(self) -> tuple[np.ndarray, np.ndarray]:
        """Both confusion matrices summed over the episodes (int64)."""
        act = np.zeros(ACTION_CONFUSION, np.int64)
        ev = np.zeros(EVALUATION_CONFUSION, np.int64)
        if self._action is not None:
            act += self._action.sum(axis=0, dtype=np.int64)
        if self._evaluation is not None:
            ev += self._evaluation.sum(axis=0, dtype=np.int64)
        return act, ev

    def __repr__(self) -> str:
        return f"EpisodeTable({len(self)} episodes)"


def _table_from(stats, action, evaluation) -> EpisodeTable:
    table = EpisodeTable.__new__(EpisodeTable)
    table.stats, table._action, table._evaluation = stats, action, evaluation
    return table


@dataclass
class Held:
    """Step t between its two halves: taken, not yet learned from."""

    s: int
    a: int
    r: float
    s2: int
    terminated: bool
    truncated: bool
    outcome: int
    row: np.ndarray
    info: dict = field(default_factory=dict)


class Learner:
    """One agent running Algorithm 1 one step at a time, on any Gymnasium env of ours and any
    advisor (a simulated `Trainer`, a person) speaking through any channel.

    A step has two halves: `act()` chooses a_t (the advisor's action may replace it) and takes
    it; `learn()` lets the advisor's evaluation replace r_t and updates Q. `run_episode` calls
    them back to back; a live session waits between them for a person's evaluation.
    """

    def __init__(
        self,
        env,
        config: QLearningConfig,
        rng: np.random.Generator,
        advisor=None,
        channel=None,
        shaping: ShapingRewards | None = None,
        policy_shaping: float | AdviceRate = 1.0,
        reward_shaping: float | AdviceRate = 1.0,
        q: np.ndarray | None = None,
    ):
        self.env, self.config, self.rng = env, config, rng
        self.advisor, self.channel = advisor, channel
        self.shaping_values = (shaping or ShapingRewards()).by_class()
        self.policy_shaping, self.reward_shaping = policy_shaping, reward_shaping
        if q is None:
            q = np.full((env.observation_space.n, env.action_space.n), config.q_init)
        self.q = q
        self.s, self.info = 0, {}
        self.t = 0
        self.episode, self.steps_before = 0, 0
        self.held: Held | None = None
        self.done = False
        self._new_stats()

    def _new_stats(self) -> None:
        self.stats = np.zeros(len(STATS))
        self.act_conf = np.zeros(ACTION_CONFUSION, np.int64)
        self.eval_conf = np.zeros(EVALUATION_CONFUSION, np.int64)

    @property
    def env_return(self) -> float:
        return float(self.stats[RETURN])

    @property
    def received_return(self) -> float:
        return float(self.stats[RECEIVED])

    def episode_stats(self) -> EpisodeStats:
        """The episode so far, as the reference loop reports it."""
        return EpisodeStats.from_record(self.stats, self.act_conf.copy(), self.eval_conf.copy())

    def begin_episode(self, episode: int = 0, steps_before: int = 0) -> None:
        """Start episode `episode`, the agent having made `steps_before` steps (schedules)."""
        self.episode, self.steps_before = episode, steps_before
        self._new_stats()
        self.s, self.info = self.env.reset()
        self.t, self.held, self.done = 0, None, False

    def rate(self, schedule: float | AdviceRate, step: int | None = None) -> float:
        """The advice probability now: a constant, or the schedule at this episode and step."""
        if not isinstance(schedule, AdviceRate):
            return schedule
        return schedule.at(self.episode, self.steps_before + (self.t if step is None else step))

    def act(self) -> Held:
        """First half of step t: a_t (maybe the advisor's), taken in the environment."""
        return self.take(*self.choose())

    def choose(self) -> tuple[int, np.ndarray]:
        """a_t and the step's draw row: the agent's choice, or the advisor's action."""
        row = draws.step_draws(self.rng)
        a = self.own_action(row)
        if self.advisor is not None:
            rate = self.rate(self.policy_shaping)
            advice = self.advisor.advise_action(self.s, row, rate, self.channel)
            if advice is not None:
                record(self.stats, PS_ADVICE, self.act_conf, advice.intended, _received(advice))
                if advice.delivered is not None:
                    a = advice.delivered
        return a, row

    def own_action(self, row: np.ndarray) -> int:
        """The agent's own a_t: epsilon-greedy on its Q-table with the row's slots."""
        return choose_action(self.q, self.s, row, self.config.epsilon)

    def q_row(self) -> np.ndarray:
        """The agent's Q-values of the current state."""
        return self.q[self.s]

    def take(self, a: int, row: np.ndarray) -> Held:
        """Take a_t in the environment; the step is then held until `learn()`."""
        s2, r, terminated, truncated, info = self.env.step(a)
        outcome = OUTCOME_BY_NAME[info["outcome"]]
        self.stats[RETURN] += r
        self.stats[COLLISIONS] += outcome == Outcome.COLLISION
        self.held = Held(self.s, a, float(r), s2, terminated, truncated, outcome, row, info)
        self.info = info
        return self.held

    def learn(self) -> None:
        """Second half of step t: r_t (maybe the advisor's evaluation), then the Q-update."""
        h, stats = self.held, self.stats
        r = h.r
        if self.advisor is not None:
            rate = self.rate(self.reward_shaping, step=self.t)
            advice = self.advisor.advise_evaluation(h.s, h.a, h.outcome, h.row, rate, self.channel)
            if advice is not None:
                record(stats, RS_ADVICE, self.eval_conf, advice.intended, _received(advice))
                if advice.delivered is not None:
                    r = self.shaping_values[advice.delivered]
        stats[RECEIVED] += r
        self.update_q(h, r)
        self.s = h.s2
        self.t += 1
        stats[STEPS] = self.t
        if h.terminated:
            stats[REACHED] = 1
        self.done = h.terminated or h.truncated
        self.held = None

    def update_q(self, h: Held, r: float) -> None:
        """The Q-update of the held step with the reward received."""
        cfg = self.config
        update(self.q, h.s, h.a, r, h.s2, h.terminated, cfg.alpha, cfg.gamma)


def _received(advice: Advice) -> int:
    return draws.NOTHING if advice.delivered is None else advice.delivered


def run_episode(
    env,
    q: np.ndarray,
    rng: np.random.Generator,
    max_steps: int,
    config: QLearningConfig,
    trainer: Trainer | None = None,
    channel: AdviceChannel | None = None,
    policy_shaping: float | AdviceRate = 0.0,
    reward_shaping: float | AdviceRate = 0.0,
    shaping: ShapingRewards | None = None,
    episode: int = 0,
    steps_before: int = 0,
) -> EpisodeStats:
    """One episode of Algorithm 1 on `env`, updating q in place; draws come from rng.

    policy_shaping and reward_shaping are constants or `AdviceRate`s of a schedule, read at
    `episode` and at the agent's step count (`steps_before` this episode plus the steps so
    far). The env draws its own world noise (its `np_random`)."""
    learner = Learner(
        env, config, rng, trainer, channel, shaping, policy_shaping, reward_shaping, q
    )
    learner.begin_episode(episode, steps_before)
    while learner.t < max_steps and not learner.done:
        learner.act()
        learner.learn()
    return learner.episode_stats()
