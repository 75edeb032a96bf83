"""The fast learner: Algorithm 1 compiled with Numba, over the transition table.

Same step pieces (`learning.algorithm`), same draw layout (`core.draws`) and same channel
semantics as the reference loop in `learning.qlearning`; the table (`core.transitions`)
replaces the Gymnasium environment and a `ChannelTable` the channel object. One compiled call
runs every episode of one agent. Its arguments come in named groups, built once by
`run_agent`: the world, the learner's hyper-parameters, the advice settings, the channel and
the per-episode record.

The world is the table's distribution: in a stochastic world each step takes one uniform from
the world's own generator (`core.draws.world_rng`) to pick the outcome, exactly as the
Gymnasium env does with its `np_random`; a deterministic world draws nothing from it. The
advice rates follow their schedules (`learning.schedule`): a value per episode, or a ramp over
the agent's steps counted across episodes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from dronecoach.channels import ChannelTable, DirectChannel
from dronecoach.channels.table import deliver
from dronecoach.core import draws
from dronecoach.core.actions import Outcome
from dronecoach.core.rewards import ShapingRewards
from dronecoach.core.transitions import TransitionTable
from dronecoach.learning.algorithm import (
    choose_action,
    garble,
    garble_evaluation,
    greedy,
    judge,
    record,
    speaks,
)
from dronecoach.learning.algorithm import update as q_update
from dronecoach.learning.qlearning import (
    ACTION_CONFUSION,
    COLLISIONS,
    EVALUATION_CONFUSION,
    PS_ADVICE,
    REACHED,
    RECEIVED,
    RETURN,
    RS_ADVICE,
    STATS,
    STEPS,
    EpisodeTable,
    QLearningConfig,
)
from dronecoach.learning.schedule import AdviceRate, advice_rate
from dronecoach.learning.trainer import Trainer

COLLISION = int(Outcome.COLLISION)


class World(NamedTuple):
    next_states: np.ndarray  # (S, A, K)
    rewards: np.ndarray  # (S, A, K)
    outcomes: np.ndarray  # (S, A, K)
    cdf: np.ndarray  # (S, A, K) cumulative probabilities, last = 1
    stochastic: bool
    terminal: np.ndarray
    start: int


class Learner(NamedTuple):
    alpha: float
    gamma: float
    epsilon: float


class Advising(NamedTuple):
    advised: bool
    policy_rates: np.ndarray  # L_a per episode
    policy_ramp: np.ndarray  # (steps, start, end); steps 0: use policy_rates
    reward_rates: np.ndarray  # L_rho per episode
    reward_ramp: np.ndarray
    availability: float
    accuracy: float
    trainer_q: np.ndarray
    judge: int
    shaping: np.ndarray  # reward per evaluative class
    adjacent: bool  # wrong evaluations one grade off (else any other class)


class Channel(NamedTuple):
    actions: np.ndarray
    action_counts: np.ndarray
    evaluations: np.ndarray
    evaluation_counts: np.ndarray


class Record(NamedTuple):
    stats: np.ndarray  # (episodes, len(STATS))
    action_confusion: np.ndarray  # (episodes, 9, 10)
    evaluation_confusion: np.ndarray  # (episodes, 4, 5)


# PCG64 (numpy's default bit generator) in compiled code, for a batch of agents in one call
# (`run_batch`): a generator is four words, the 128-bit state and increment as (high, low)
# halves; a step and a double are numpy's own (pcg64.h: the state advances by one LCG step,
# then XSL-RR makes 64 bits, of which a double takes the top 53).
_M32 = np.uint64(0xFFFFFFFF)
_MULT_HI = np.uint64(0x2360ED051FC65DA4)
_MULT_LO = np.uint64(0x4385DF649FCCF645)
_U32, _U11, _U58, _U63, _U64 = (np.uint64(v) for v in (32, 11, 58, 63, 64))
_ONE, _ZERO = np.uint64(1), np.uint64(0)


@njit(cache=True, inline="always")
def _mulhi(a, b):
    """The high 64 bits of the 128-bit product of two uint64."""
    a0, a1 = a & _M32, a >> _U32
    b0, b1 = b & _M32, b >> _U32
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> _U32) + (p01 & _M32) + (p10 & _M32)
    return p11 + (p01 >> _U32) + (p10 >> _U32) + (mid >> _U32)


@njit(cache=True, inline="always")
def pcg64_random(g):
    """The next double in [0, 1) of the PCG64 generator g (uint64[4]: state high, state low,
    increment high, increment low), advancing g: Generator.random()'s value and step."""
    hi, lo = g[0], g[1]
    low = lo * _MULT_LO
    new_lo = low + g[3]
    carry = _ONE if new_lo < low else _ZERO
    new_hi = _mulhi(lo, _MULT_LO) + lo * _MULT_HI + hi * _MULT_LO + g[2] + carry
    g[0], g[1] = new_hi, new_lo
    x = new_hi ^ new_lo
    rot = new_hi >> _U58
    out = (x >> rot) | (x << ((_U64 - rot) & _U63))
    return float(out >> _U11) * (1.0 / 9007199254740992.0)


def uniform(rng):
    """The next uniform in [0, 1) of rng: a numpy Generator, or PCG64 words (`pcg64_random`)."""
    if isinstance(rng, np.random.Generator):
        return rng.random()
    return pcg64_random(rng)


@overload(uniform)
def _uniform(rng):
    if isinstance(rng, types.NumPyRandomGeneratorType):
        return lambda rng: rng.random()
    if isinstance(rng, types.Array):
        return lambda rng: pcg64_random(rng)
    return None


@njit(cache=True, inline="always")
def rate_at(rates, ramp, e, t):
    """The scheduled probability in episode e at the agent's step t (see learning.schedule)."""
    if ramp[0] > 0:
        return ramp[1] + (ramp[2] - ramp[1]) * min(t, ramp[0]) / ramp[0]
    return rates[e]


@njit(cache=True, inline="always")
def sample(cdf, s, a, u):
    """The outcome k of (s, a) that the world's uniform u picks."""
    last = cdf.shape[2] - 1
    for k in range(last):
        if u < cdf[s, a, k]:
            return k
    return last


@njit(cache=True)
def episode(q, world, learner, advice, channel, out, rng, world_rng, max_steps, e, t0):
    """Episode e of Algorithm 1 (the agent has made t0 steps before it); q and out[e] are
    updated in place. Returns the steps taken."""
    n_actions = q.shape[1]
    n_classes = channel.evaluation_counts.shape[0]
    advised = advice.advised
    stats = out.stats[e]
    s = world.start
    row = np.empty(draws.N_DRAWS)
    for t in range(max_steps):
        for k in range(draws.N_DRAWS):
            row[k] = uniform(rng)
        a = choose_action(q, s, row, learner.epsilon)
        policy_rate = rate_at(advice.policy_rates, advice.policy_ramp, e, t0 + t)
        if advised and speaks(row, draws.POLICY, policy_rate, advice.availability):
            meant = greedy(advice.trainer_q, s, row[draws.TRAINER_TIE])
            said = garble(row, draws.POLICY, advice.accuracy, meant, n_actions)
            u = row[draws.POLICY + draws.CHANNEL]
            got = deliver(channel.actions, channel.action_counts, said, u)
            record(stats, PS_ADVICE, out.action_confusion[e], said, got)
            if got != draws.NOTHING:
                a = got
        k = sample(world.cdf, s, a, uniform(world_rng)) if world.stochastic else 0
        s2 = world.next_states[s, a, k]
        r = world.rewards[s, a, k]
        o = world.outcomes[s, a, k]
        stats[RETURN] += r
        if o == COLLISION:
            stats[COLLISIONS] += 1
        reward_rate = rate_at(advice.reward_rates, advice.reward_ramp, e, t0 + t)
        if advised and speaks(row, draws.REWARD, reward_rate, advice.availability):
            meant = judge(advice.trainer_q, s, a, o, advice.judge)
            said = garble_evaluation(row, advice.accuracy, meant, n_classes, advice.adjacent)
            u = row[draws.REWARD + draws.CHANNEL]
            got = deliver(channel.evaluations, channel.evaluation_counts, said, u)
            record(stats, RS_ADVICE, out.evaluation_confusion[e], said, got)
            if got != draws.NOTHING:
                r = advice.shaping[got]
        stats[RECEIVED] += r
        done = world.terminal[s2]
        q_update(q, s, a, r, s2, done, learner.alpha, learner.gamma)
        s = s2
        stats[STEPS] = t + 1
        if done:
            stats[REACHED] = 1
            break
    return int(stats[STEPS])


@njit(cache=True)
def run_episodes(q, world, learner, advice, channel, out, rng, world_rng, max_steps):
    """All episodes of one agent in one compiled call (a call costs ~12 us to dispatch)."""
    t = 0
    for e in range(out.stats.shape[0]):
        t += episode(q, world, learner, advice, channel, out, rng, world_rng, max_steps, e, t)


@njit(cache=True)
def run_batch(qs, world, learner, advice, channel, stats, actions, evaluations, gens, max_steps):
    """Every episode of a batch of agents of one condition in one call (one dispatch, not one
    per agent): agent k learns qs[k] into stats[k] (and its confusion stacks actions[k],
    evaluations[k] when advised; unadvised agents share the placeholders [0]), drawing from
    the PCG64 words gens[k]; a deterministic world (it draws nothing of its own)."""
    for k in range(qs.shape[0]):
        c = k if advice.advised else 0
        out = Record(stats[k], actions[c], evaluations[c])
        run_episodes(qs[k], world, learner, advice, channel, out, gens[k], gens[k], max_steps)


def run_prepared_batch(setup: Setup, gens: np.ndarray, max_steps: int) -> list[AgentRun]:
    """Train one agent per row of `gens` (PCG64 words, `core.seeding.agent_words`) of a
    prepared condition of a deterministic world, in one compiled call: each agent learns
    what `run_prepared` gives it with the Generator of those words. The call's wall time is
    split over the agents' episodes by their steps, as one agent's is over its episodes."""
    if setup.stochastic:
        raise ValueError("a batch runs a deterministic world (a stochastic one draws its own)")
    n, episodes = len(gens), setup.episodes
    qs = np.full((n, setup.n_states, setup.n_actions), setup.q_init, dtype=np.float64)
    stats = np.zeros((n, episodes, len(STATS)))
    if setup.advised:
        actions = np.zeros((n, episodes, *ACTION_CONFUSION), np.int64)
        evaluations = np.zeros((n, episodes, *EVALUATION_CONFUSION), np.int64)
    else:
        actions = setup.action_confusion[None]
        evaluations = setup.evaluation_confusion[None]
    gens = np.array(gens, dtype=np.uint64).reshape(n, 4)  # a copy: the draws advance it
    t0 = time.perf_counter()
    run_batch(
        qs,
        setup.world,
        setup.learner,
        setup.advice,
        setup.wires,
        stats,
        actions,
        evaluations,
        gens,
        max_steps,
    )
    wall = time.perf_counter() - t0
    steps = stats[:, :, STEPS]
    walls = nanoseconds(wall * steps / max(steps.sum(), 1))
    runs = []
    for k in range(n):
        if setup.advised:
            table = EpisodeTable(stats[k], actions[k], evaluations[k])
        else:
            table = EpisodeTable(stats[k])
        runs.append(AgentRun(table, walls[k], qs[k].copy()))
    return runs


@dataclass
class AgentRun:
    """Everything one agent's training produced."""

    episodes: EpisodeTable  # a Sequence[EpisodeStats], kept as the kernel's arrays
    wall_seconds: np.ndarray
    q: np.ndarray


@dataclass(frozen=True)
class Setup:
    """What every agent of one scenario x condition shares (`condition_setup`): the kernel's
    world, learner, advice and channel arguments, built once for a chunk of agents.
    An agent that is never advised shares placeholder confusion stacks, which the kernel never
    writes (advice is counted only when `advised`)."""

    n_states: int
    n_actions: int
    q_init: float
    episodes: int
    stochastic: bool
    world: World
    learner: Learner
    advice: Advising
    wires: Channel
    advised: bool
    action_confusion: np.ndarray | None  # the shared zeros when not advised
    evaluation_confusion: np.ndarray | None


def condition_setup(
    table: TransitionTable,
    episodes: int,
    config: QLearningConfig,
    trainer: Trainer | None = None,
    channel: ChannelTable | None = None,
    policy_shaping: float | AdviceRate = 0.0,
    reward_shaping: float | AdviceRate = 0.0,
    shaping: ShapingRewards | None = None,
) -> Setup:
    """The per-condition part of `run_agent` (policy_shaping and reward_shaping are constants
    or `AdviceRate`s of a schedule)."""
    policy = (
        policy_shaping
        if isinstance(policy_shaping, AdviceRate)
        else advice_rate(float(policy_shaping), episodes)
    )
    reward = (
        reward_shaping
        if isinstance(reward_shaping, AdviceRate)
        else advice_rate(float(reward_shaping), episodes)
    )
    advised = policy.peak > 0 or reward.peak > 0
    if advised and (trainer is None or channel is None):
        raise ValueError("advice needs a trainer and a channel table")
    learner = Learner(config.alpha, config.gamma, config.epsilon)
    shaping_values = np.array((shaping or ShapingRewards()).by_class(), dtype=np.float64)
    if trainer is None:
        # The trainer's table is never read without advice: a placeholder of q's type.
        advice = no_advice(np.zeros((1, table.n_actions)), episodes, shaping_values)
        advised = False
    else:
        advice = Advising(
            advised,
            _rates(policy, episodes),
            _ramp(policy),
            _rates(reward, episodes),
            _ramp(reward),
            trainer.availability,
            trainer.accuracy,
            trainer.q,
            trainer.judge_code,
            shaping_values,
            trainer.adjacent,
        )
    tab = channel or _direct_table()
    wires = Channel(tab.actions, tab.action_counts, tab.evaluations, tab.evaluation_counts)
    return Setup(
        table.n_states,
        table.n_actions,
        config.q_init,
        episodes,
        table.stochastic,
        world_of(table),
        learner,
        advice,
        wires,
        advised,
        None if advised else np.zeros((episodes, *ACTION_CONFUSION), np.int64),
        None if advised else np.zeros((episodes, *EVALUATION_CONFUSION), np.int64),
    )


def run_prepared(
    setup: Setup,
    rng: np.random.Generator,
    max_steps: int,
    world_rng: np.random.Generator | None = None,
) -> AgentRun:
    """Train one agent of a prepared condition; every step draws from `rng` (see core.draws),
    and in a stochastic world one uniform from `world_rng`."""
    if setup.stochastic and world_rng is None:
        raise ValueError("a stochastic world needs its own generator (world_rng)")
    episodes = setup.episodes
    q = np.full((setup.n_states, setup.n_actions), setup.q_init, dtype=np.float64)
    if setup.advised:
        out = Record(
            np.zeros((episodes, len(STATS))),
            np.zeros((episodes, *ACTION_CONFUSION), np.int64),
            np.zeros((episodes, *EVALUATION_CONFUSION), np.int64),
        )
    else:
        out = Record(
            np.zeros((episodes, len(STATS))), setup.action_confusion, setup.evaluation_confusion
        )
    t0 = time.perf_counter()
    run_episodes(
        q,
        setup.world,
        setup.learner,
        setup.advice,
        setup.wires,
        out,
        rng,
        world_rng or _NO_WORLD_RNG,
        max_steps,
    )
    wall = time.perf_counter() - t0
    # One call runs every episode: split its wall time over episodes by their steps.
    steps = out.stats[:, STEPS]
    walls = nanoseconds(wall * steps / max(steps.sum(), 1))  # an array, not 20 objects
    if setup.advised:
        result = EpisodeTable(out.stats, out.action_confusion, out.evaluation_confusion)
    else:  # nothing was counted: no confusion stacks, as EpisodeTable keeps all-zero ones
        result = EpisodeTable(out.stats)
    return AgentRun(result, walls, q)


def run_agent(
    table: TransitionTable,
    rng: np.random.Generator,
    episodes: int,
    max_steps: int,
    config: QLearningConfig,
    trainer: Trainer | None = None,
    channel: ChannelTable | None = None,
    policy_shaping: float | AdviceRate = 0.0,
    reward_shaping: float | AdviceRate = 0.0,
    shaping: ShapingRewards | None = None,
    world_rng: np.random.Generator | None = None,
) -> AgentRun:
    """Train one agent for `episodes` episodes; every step draws from `rng` (see core.draws),
    and in a stochastic world one uniform from `world_rng`. policy_shaping and reward_shaping are constants or
    `AdviceRate`s of a schedule. (`condition_setup` once, then `run_prepared` per agent, is
    the same for many agents of one condition.)"""
    setup = condition_setup(
        table, episodes, config, trainer, channel, policy_shaping, reward_shaping, shaping
    )
    return run_prepared(setup, rng, max_steps, world_rng)


def world_of(table: TransitionTable, start: int | None = None) -> World:
    """The kernel's view of a transition table (optionally from another start state)."""
    return World(
        table.next_states,
        table.rewards_k,
        table.outcomes,
        table.cdf,
        table.stochastic,
        table.terminal,
        table.start_state if start is None else start,
    )


def no_advice(q: np.ndarray, episodes: int, shaping: np.ndarray) -> Advising:
    """Advice settings of an unadvised agent."""
    none, flat = np.zeros(episodes), np.zeros(3)
    return Advising(False, none, flat, none, flat, 1.0, 1.0, q, 0, shaping, False)


def _rates(rate: AdviceRate, episodes: int) -> np.ndarray:
    if len(rate.per_episode) != episodes:
        raise ValueError(f"schedule has {len(rate.per_episode)} episodes, the run {episodes}")
    return np.asarray(rate.per_episode, dtype=np.float64)


def _ramp(rate: AdviceRate) -> np.ndarray:
    return np.array([rate.ramp_steps, rate.ramp_start, rate.ramp_end], dtype=np.float64)


# Passed (never drawn from) where the world is deterministic: compiled code needs a Generator.
_NO_WORLD_RNG = np.random.default_rng(0)


def nanoseconds(seconds: np.ndarray) -> np.ndarray:
    """Wall times to the nanosecond (perf_counter's resolution; the split over episodes is an
    estimate anyway): the double nearest a whole number of nanoseconds has a short exact text,
    which the run folder's journal and episodes.csv write quickly (`experiment.batch_text`)."""
    return np.round(seconds, 9)


@cache
def _direct_table() -> ChannelTable:
    return DirectChannel().table()


@cache
def warm_up() -> None:
    """Compile (or load from Numba's cache) the episode kernel, so timings exclude it."""
    from dronecoach.core.grid import GridMap
    from dronecoach.core.transitions import build_table

    tiny = build_table(GridMap(2, 1, (0, 0), (1, 0)))
    run_agent(tiny, np.random.default_rng(0), 1, 1, QLearningConfig())
    setup = condition_setup(tiny, 1, QLearningConfig())
    run_prepared_batch(setup, np.ones((1, 4), np.uint64), 1)
