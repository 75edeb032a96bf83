"""Agent tasks: one agent of one scenario and condition, a pure, picklable unit of work.

`run_task` is a pure function of its task, so any executor can run tasks anywhere and the
numbers stay the same. Each agent's random stream is
`SeedSequence(seed, spawn_key=(crc32(scenario), crc32(condition), agent))`: it depends on
names, never on order, batching or worker count.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from dronecoach.channels import ChannelTable, DirectChannel, TableChannel
from dronecoach.core import draws, seeding
from dronecoach.core.grid import load_scenario
from dronecoach.core.rewards import EnvRewards, ShapingRewards
from dronecoach.core.transitions import (
    TransitionTable,
    build_table,
    with_distribution,
    with_noise,
)
from dronecoach.experiment.config import ConditionConfig, ExperimentConfig, WorldConfig
from dronecoach.learning import kernel
from dronecoach.learning.qlearning import (
    RETURN,
    EpisodeStats,
    EpisodeTable,
    QLearningConfig,
    run_episode,
)
from dronecoach.learning.schedule import advice_rate
from dronecoach.learning.trainer import Trainer


@dataclass(frozen=True)
class AgentTask:
    """Everything one agent's training needs; picklable."""

    scenario: str
    condition: ConditionConfig
    agent: int
    seed: int
    episodes: int
    max_steps: int
    backend: str
    learning: QLearningConfig
    rewards: EnvRewards
    shaping: ShapingRewards
    trainer: Trainer | None = None
    channel: ChannelTable | None = None
    world: WorldConfig = field(default_factory=WorldConfig)
    wind: str = "calm"  # the physics backend's disturbance level

    @property
    def seed_sequence(self) -> np.random.SeedSequence:
        # Keyed by the scenario's label (built-in name or map file stem), never its path, so
        # moving a project or naming a map by another path keeps the numbers.
        return agent_seed(self.seed, scenario_label(self.scenario), self.condition.name, self.agent)


@dataclass
class AgentResult:
    """One trained agent: per-episode statistics, wall time per episode, final Q-table.

    `episodes` is a sequence of EpisodeStats; the learners give an EpisodeTable (the same
    episodes as arrays), which is what a large run keeps (`column` reads it without building
    an object per episode)."""

    scenario: str
    condition: str
    agent: int
    episodes: Sequence[EpisodeStats]
    wall_seconds: Sequence[float]
    q: np.ndarray

    def column(self, name: str = "env_return") -> np.ndarray:
        """One scalar field of every episode as a float64 array (`env_return` by default)."""
        if isinstance(self.episodes, EpisodeTable):
            return self.episodes.column(name)
        return np.array([getattr(e, name) for e in self.episodes], np.float64)

    @property
    def mean_return(self) -> float:
        return float(np.mean(self.column()))

    @property
    def std_return(self) -> float:
        return float(np.std(self.column()))


def return_moments(agents: Sequence[AgentResult]) -> tuple[list[float], list[float]]:
    """Each agent's mean_return and std_return. Agents of the learners (EpisodeTables of one
    length) are read as one (agents, episodes) array: NumPy reduces each row as it reduces
    that agent's own column, so these are the same bits as the properties give."""
    tables = [getattr(a, "episodes", None) for a in agents]
    if (
        agents
        and all(isinstance(t, EpisodeTable) for t in tables)
        and len({len(t) for t in tables}) == 1
        and len(tables[0])
    ):
        returns = np.stack([t.stats[:, RETURN] for t in tables])  # C-contiguous rows
        return returns.mean(axis=-1).tolist(), returns.std(axis=-1).tolist()
    return [a.mean_return for a in agents], [a.std_return for a in agents]


def seed_key(scenario: str, condition: str) -> tuple[int, int]:
    """The names' part of an agent's spawn key (`agent_seed`; run_tasks' one-pass seeds)."""
    return zlib.crc32(scenario.encode()), zlib.crc32(condition.encode())


def agent_seed(root: int, scenario: str, condition: str, agent: int) -> np.random.SeedSequence:
    """The agent's own seed, keyed by names so it never depends on run order."""
    return np.random.SeedSequence(root, spawn_key=(*seed_key(scenario, condition), agent))


@lru_cache(maxsize=256)
def scenario_label(scenario: str) -> str:
    """The name a scenario is reported and seeded under (built-in name or map file stem)."""
    return load_scenario(scenario).name


def transition_table(
    scenario: str, rewards: EnvRewards, world: WorldConfig | None = None
) -> TransitionTable:
    """The scenario's table under the config's world (noise or a measured distribution),
    built once per process."""
    if world is None or not world.stochastic:
        return _table(scenario, rewards, 0.0, 0.0, 0.0, None)
    path = world.file_for(scenario)
    return _table(
        scenario,
        rewards,
        world.slip,
        world.stall,
        world.overshoot,
        None if path is None else str(path),
    )


@lru_cache(maxsize=32)
def _table(
    scenario: str,
    rewards: EnvRewards,
    slip: float,
    stall: float,
    overshoot: float,
    path: str | None,
) -> TransitionTable:
    table = build_table(load_scenario(scenario), rewards)
    if path is not None:
        from dronecoach.core.transition_file import load_distribution

        return with_distribution(table, *load_distribution(path, table), source=path)
    return with_noise(table, slip, stall, overshoot)


@lru_cache(maxsize=8)
def _env(backend: str, scenario: str, max_steps: int, rewards: EnvRewards, wind: str = "calm"):
    from dronecoach.envs import make_env

    extra = {"wind": wind} if wind != "calm" else {}
    return make_env(backend, scenario, max_steps=max_steps, rewards=rewards, **extra)


def run_task(task: AgentTask) -> AgentResult:
    """Train one agent; pure function of the task."""
    return run_tasks([task])[0]


def _grid_setup(task: AgentTask) -> kernel.Setup:
    cond = task.condition
    trainer = task.trainer if cond.advised else None
    return kernel.condition_setup(
        transition_table(task.scenario, task.rewards, task.world),
        task.episodes,
        task.learning,
        trainer,
        task.channel if trainer is not None else None,
        advice_rate(cond.policy_shaping, task.episodes),
        advice_rate(cond.reward_shaping, task.episodes),
        task.shaping,
    )


def _setup_key(task: AgentTask) -> tuple:
    # What a Setup depends on, by identity (the tasks hold these objects for the whole call;
    # a chunk's tasks share them, as pickling keeps shared references).
    return (
        task.scenario,
        task.episodes,
        id(task.condition),
        id(task.trainer),
        id(task.channel),
        id(task.learning),
        id(task.rewards),
        id(task.shaping),
        id(task.world),
    )


def _physics_task(task: AgentTask) -> AgentResult:
    rng = np.random.default_rng(task.seed_sequence)
    cond = task.condition
    trainer = task.trainer if cond.advised else None
    label = scenario_label(task.scenario)
    policy = advice_rate(cond.policy_shaping, task.episodes)
    reward = advice_rate(cond.reward_shaping, task.episodes)
    env = _env(task.backend, task.scenario, task.max_steps, task.rewards, task.wind)
    # The env is reused across tasks in a process; reseed its own noise (wind, start jitter)
    # from the task's seed so results never depend on which tasks ran before in that worker.
    env.reset(seed=int(task.seed_sequence.spawn(1)[0].generate_state(1)[0]))
    q = np.full((env.observation_space.n, env.action_space.n), task.learning.q_init)
    channel = TableChannel(task.channel) if task.channel is not None else DirectChannel()
    episodes, walls = [], []
    steps = 0
    for e in range(task.episodes):
        t0 = time.perf_counter()
        stats = run_episode(
            env,
            q,
            rng,
            task.max_steps,
            task.learning,
            trainer,
            channel,
            policy,
            reward,
            task.shaping,
            episode=e,
            steps_before=steps,
        )
        episodes.append(stats)
        steps += stats.steps
        walls.append(round(time.perf_counter() - t0, 9))  # to the nanosecond, as the kernel's
    return AgentResult(label, cond.name, task.agent, EpisodeTable.of(episodes), walls, q)


VECTOR_SEEDS = 32  # grid tasks in a chunk from which their seeds are done in one pass


def run_tasks(tasks: list[AgentTask]) -> list[AgentResult]:
    """A chunk of tasks (the unit shipped to a worker). On the grid what the agents of one
    condition share is built once (`kernel.condition_setup`) and each agent's generator is
    seeded in one pass over the chunk (`seeding.agent_states`): the same streams `default_rng(
    task.seed_sequence)` gives, without a SeedSequence and a Generator per agent. Consecutive
    agents of one condition in a deterministic world then learn in one compiled call
    (`kernel.run_prepared_batch`, each from its generator's words), not one call each."""
    grid = [t for t in tasks if t.backend == "grid"]
    if not grid:
        return [_physics_task(t) for t in tasks]
    kernel.warm_up()
    keys = [seed_key(scenario_label(t.scenario), t.condition.name) for t in grid]
    # One pass pays off from a few dozen agents (a sweep's single runs go numpy's way).
    states = iter(
        seeding.agent_states([t.seed for t in grid], keys, [t.agent for t in grid])
        if len(grid) >= VECTOR_SEEDS
        else [None] * len(grid)
    )
    rng = None  # one Generator, re-seeded for each agent
    setups: dict[tuple, kernel.Setup] = {}
    results: list[AgentResult] = []
    batch: list[tuple[AgentTask, tuple[int, int, int, int]]] = []  # one condition's, in order

    def flush() -> None:
        if not batch:
            return
        first = batch[0][0]
        runs = kernel.run_prepared_batch(
            setups[_setup_key(first)], np.array([w for _, w in batch], np.uint64), first.max_steps
        )
        for (task, _), run in zip(batch, runs, strict=True):
            results.append(_result(task, run))
        batch.clear()

    for task in tasks:
        if task.backend != "grid":
            flush()
            results.append(_physics_task(task))
            continue
        state = next(states)
        key = _setup_key(task)
        setup = setups.get(key)
        if setup is None:
            setup = setups[key] = _grid_setup(task)
        if state is not None and not setup.stochastic:
            if batch and (_setup_key(batch[0][0]), batch[0][0].max_steps) != (key, task.max_steps):
                flush()
            gen = state["state"]
            batch.append((task, seeding.pcg64_words(gen["state"], gen["inc"])))
            continue
        flush()
        if state is None:  # a seed the fast pass does not cover: numpy's own way
            agent_rng = np.random.default_rng(task.seed_sequence)
        else:
            if rng is None:
                rng = np.random.Generator(np.random.PCG64(0))
            rng.bit_generator.state = state
            agent_rng = rng
        world_rng = draws.world_rng(task.seed_sequence) if setup.stochastic else None
        results.append(
            _result(task, kernel.run_prepared(setup, agent_rng, task.max_steps, world_rng))
        )
    flush()
    return results


def _result(task: AgentTask, run: kernel.AgentRun) -> AgentResult:
    label = scenario_label(task.scenario)
    return AgentResult(
        label, task.condition.name, task.agent, run.episodes, run.wall_seconds, run.q
    )


def agent_task(
    config: ExperimentConfig,
    scenario: str,
    condition: ConditionConfig,
    agent: int,
    trainer: Trainer | None = None,
    channel: ChannelTable | None = None,
) -> AgentTask:
    """The task of one agent of `config` (advice only reaches advised conditions)."""
    return AgentTask(
        scenario=scenario,
        condition=condition,
        agent=agent,
        seed=config.seed,
        episodes=config.episodes,
        max_steps=config.max_steps,
        backend=config.backend,
        learning=config.agent,
        rewards=config.rewards,
        shaping=config.shaping,
        trainer=trainer if condition.advised else None,
        channel=channel if condition.advised else None,
        world=config.world,
        wind=config.physics.wind,
    )


def make_tasks(
    config: ExperimentConfig,
    conditions: list[ConditionConfig],
    trainers: dict[str, Trainer] | None = None,
    channel: ChannelTable | None = None,
) -> list[AgentTask]:
    """One task per scenario x condition x agent, in that order."""
    return [
        agent_task(config, scenario, cond, agent, (trainers or {}).get(scenario), channel)
        for scenario in config.scenarios
        for cond in conditions
        for agent in range(config.agents)
    ]
