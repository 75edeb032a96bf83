"""The experiment: config -> agent tasks -> (world, agent, trainer <- channel) -> results.

A task is one agent of one scenario and condition; `run_task` is a pure, picklable function of
it, so any executor can run tasks anywhere and the numbers stay the same. Each agent's random
stream is `SeedSequence(seed, spawn_key=(crc32(scenario), crc32(condition), agent))`: it depends
on names, never on order, batching or worker count.

Two phases: the unadvised conditions first (they train the trainer pool), then, once each
scenario's trainer is chosen (best mean return, ties to the lowest spread) or loaded, the
advised conditions.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from dronecoach.channels import AdviceChannel, ChannelTable, DirectChannel, TableChannel
from dronecoach.core.grid import load_scenario
from dronecoach.core.rewards import EnvRewards, ShapingRewards
from dronecoach.core.transitions import TransitionTable, build_table
from dronecoach.experiment.config import ConditionConfig, ExperimentConfig
from dronecoach.learning import kernel as engine
from dronecoach.learning.qlearning import EpisodeStats, QLearningConfig, run_episode
from dronecoach.learning.trainer import Trainer, load_q
from dronecoach.parallel.local import Executor, SerialExecutor, chunked

Progress = Callable[[str, int, int], None]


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

    @property
    def seed_sequence(self) -> np.random.SeedSequence:
        # Keyed by the scenario's label (built-in name or map file stem), never its path, so
        # moving a project or naming a map by another path keeps the numbers.
        return agent_seed(self.seed, scenario_label(self.scenario), self.condition.name, self.agent)


@dataclass
class AgentResult:
    """One trained agent: per-episode statistics, wall time per episode, final Q-table."""

    scenario: str
    condition: str
    agent: int
    episodes: list[EpisodeStats]
    wall_seconds: list[float]
    q: np.ndarray

    @property
    def mean_return(self) -> float:
        return float(np.mean([e.env_return for e in self.episodes]))

    @property
    def std_return(self) -> float:
        return float(np.std([e.env_return for e in self.episodes]))


@dataclass
class ExperimentResult:
    """All agents of an experiment, the trainers used, and how long each phase took."""

    config: ExperimentConfig
    agents: list[AgentResult]
    trainers: dict[str, np.ndarray] = field(default_factory=dict)
    tables: dict[str, TransitionTable] = field(default_factory=dict)
    channel: ChannelTable | None = None
    wall_seconds: float = 0.0
    channel_name: str = "direct"
    channel_seconds: float = 0.0


def agent_seed(root: int, scenario: str, condition: str, agent: int) -> np.random.SeedSequence:
    """The agent's own seed, keyed by names so it never depends on run order."""
    key = (zlib.crc32(scenario.encode()), zlib.crc32(condition.encode()), agent)
    return np.random.SeedSequence(root, spawn_key=key)


@lru_cache(maxsize=256)
def scenario_label(scenario: str) -> str:
    """The name a scenario is reported and seeded under (built-in name or map file stem)."""
    return load_scenario(scenario).name


@lru_cache(maxsize=32)
def transition_table(scenario: str, rewards: EnvRewards) -> TransitionTable:
    """The scenario's table, built once per process."""
    return build_table(load_scenario(scenario), rewards)


@lru_cache(maxsize=8)
def _env(backend: str, scenario: str, max_steps: int, rewards: EnvRewards):
    from dronecoach.envs import make_env

    return make_env(backend, scenario, max_steps=max_steps, rewards=rewards)


def run_task(task: AgentTask) -> AgentResult:
    """Train one agent; pure function of the task."""
    rng = np.random.default_rng(task.seed_sequence)
    cond = task.condition
    trainer = task.trainer if cond.advised else None
    label = scenario_label(task.scenario)
    if task.backend == "grid":
        table = transition_table(task.scenario, task.rewards)
        run = engine.run_agent(
            table, rng, task.episodes, task.max_steps, task.learning, trainer,
            task.channel if trainer is not None else None,
            cond.policy_shaping, cond.reward_shaping, task.shaping,
        )  # fmt: skip
        return AgentResult(label, cond.name, task.agent, run.episodes, run.wall_seconds, run.q)
    env = _env(task.backend, task.scenario, task.max_steps, task.rewards)
    # The env is reused across tasks in a process; reseed its own noise (wind, start jitter)
    # from the task's seed so results never depend on which tasks ran before in that worker.
    env.reset(seed=int(task.seed_sequence.spawn(1)[0].generate_state(1)[0]))
    q = np.full((env.observation_space.n, env.action_space.n), task.learning.q_init)
    channel = TableChannel(task.channel) if task.channel is not None else DirectChannel()
    episodes, walls = [], []
    for _ in range(task.episodes):
        t0 = time.perf_counter()
        episodes.append(
            run_episode(
                env,
                q,
                rng,
                task.max_steps,
                task.learning,
                trainer,
                channel,
                cond.policy_shaping,
                cond.reward_shaping,
                task.shaping,
            )
        )
        walls.append(time.perf_counter() - t0)
    return AgentResult(label, cond.name, task.agent, episodes, walls, q)


def run_tasks(tasks: list[AgentTask]) -> list[AgentResult]:
    """A chunk of tasks (the unit shipped to a worker)."""
    if any(t.backend == "grid" for t in tasks):
        engine.warm_up()
    return [run_task(t) for t in tasks]


def pick_trainer(results: list[AgentResult]) -> AgentResult:
    """Best autonomous agent: highest mean episode return, ties to the lowest spread."""
    return min(results, key=lambda r: (-r.mean_return, r.std_return, r.agent))


def make_channel(
    config: ExperimentConfig, base_dir: Path | None = None, progress: Progress | None = None
) -> AdviceChannel:
    """The advice channel the config asks for, built once in this process (the voice channel
    decodes its clips here, cached on disk, and ships to workers as a table)."""
    if config.channel.kind == "direct":
        return DirectChannel()
    if config.channel.kind == "voice":
        from dronecoach.channels.voice import build_voice_channel

        return build_voice_channel(config.channel, base_dir or Path.cwd(), progress)
    raise ValueError(f"unknown channel kind {config.channel.kind!r}")


def make_tasks(
    config: ExperimentConfig,
    conditions: list[ConditionConfig],
    trainers: dict[str, Trainer] | None = None,
    channel: ChannelTable | None = None,
) -> list[AgentTask]:
    """One task per scenario x condition x agent, in that order."""
    learning = QLearningConfig(**config.agent.model_dump())
    tasks = []
    for scenario in config.scenarios:
        for cond in conditions:
            for agent in range(config.agents):
                tasks.append(
                    AgentTask(
                        scenario=scenario,
                        condition=cond,
                        agent=agent,
                        seed=config.seed,
                        episodes=config.episodes,
                        max_steps=config.max_steps,
                        backend=config.backend,
                        learning=learning,
                        rewards=config.rewards.scheme(),
                        shaping=config.shaping.scheme(),
                        trainer=(trainers or {}).get(scenario) if cond.advised else None,
                        channel=channel if cond.advised else None,
                    )
                )
    return tasks


def run_experiment(
    config: ExperimentConfig,
    executor: Executor | None = None,
    on_agent: Callable[[AgentResult], None] | None = None,
    base_dir: Path | None = None,
    channel: AdviceChannel | None = None,
    channel_progress: Progress | None = None,
    done: Mapping[tuple[str, str, int], AgentResult] | None = None,
    on_trainer: Callable[[str, np.ndarray], None] | None = None,
) -> ExperimentResult:
    """Run every phase of the experiment; `on_agent` is called as each agent finishes.

    `channel` overrides the config's (e.g. one already built); `channel_progress(description,
    done, total)` reports a cold voice channel's corpus synthesis and decoding. `done` holds
    agents already trained, by (scenario label, condition, agent): they are reused, not run
    (a resumed run). `on_trainer(label, q)` is called as each scenario's trainer is chosen.
    """
    done = done or {}
    executor = executor or SerialExecutor()
    if config.backend == "grid":
        engine.warm_up()
    t_channel = time.perf_counter()
    channel = channel or make_channel(config, base_dir, channel_progress)
    t0 = time.perf_counter()
    channel_table = channel.table()
    if channel_table is None and executor.workers > 1:
        raise ValueError("a channel without a table can only run with the serial executor")
    rewards = config.rewards.scheme()
    tables = {scenario_label(s): transition_table(s, rewards) for s in config.scenarios}

    def execute(tasks: list[AgentTask]) -> list[AgentResult]:
        keys = [(scenario_label(t.scenario), t.condition.name, t.agent) for t in tasks]
        kept = [done[k] for k in keys if k in done]
        chunks = chunked(
            [t for t, k in zip(tasks, keys, strict=True) if k not in done], executor.workers * 4
        )
        ran = executor.run(
            run_tasks, chunks, (lambda i, rs: [on_agent(r) for r in rs]) if on_agent else None
        )
        return kept + [r for chunk in ran for r in chunk]

    plain = [c for c in config.conditions if not c.advised]
    advised = [c for c in config.conditions if c.advised]
    results = execute(make_tasks(config, plain))

    trainers: dict[str, Trainer] = {}
    trainer_q: dict[str, np.ndarray] = {}
    if advised:
        for scenario in config.scenarios:
            label = scenario_label(scenario)
            if config.trainer.source == "files":
                q = load_q(config.trainer.files[scenario], tables[label])
            else:
                pool = [r for r in results if r.scenario == label and r.condition == plain[0].name]
                q = pick_trainer(pool).q
            trainer_q[label] = q
            if on_trainer:
                on_trainer(label, q)
            trainers[scenario] = Trainer(
                q, config.trainer.judge, config.trainer.availability, config.trainer.accuracy
            )
        results += execute(make_tasks(config, advised, trainers, channel_table))
    order = {c.name: i for i, c in enumerate(config.conditions)}
    scen = {scenario_label(s): i for i, s in enumerate(config.scenarios)}
    results.sort(key=lambda r: (scen[r.scenario], order[r.condition], r.agent))
    return ExperimentResult(
        config, results, trainer_q, tables, channel_table, time.perf_counter() - t0,
        channel.name, t0 - t_channel,
    )  # fmt: skip
