"""The protocol: unadvised agents -> trainer choice -> advised agents, for `run` and `sweep`.

Phase 1 trains the unadvised conditions (they are the trainer pool). Phase 2 picks each
scenario's trainer, the best pool agent (highest mean return, ties to the lowest spread), or
loads it from a file. Phase 3 trains the advised conditions with that trainer, speaking
through the channel. `run_experiment` runs all three for one experiment; the sweep runner
calls the same phase functions (`trainer_q`, `make_trainer`, `build_channel`) per run, with
its pools in a store.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path

import numpy as np

from dronecoach.channels import AdviceChannel, DirectChannel
from dronecoach.core.rewards import EnvRewards
from dronecoach.experiment.config import ExperimentConfig
from dronecoach.experiment.results import ExperimentResult
from dronecoach.experiment.tasks import (
    AgentResult,
    AgentTask,
    make_tasks,
    return_moments,
    run_tasks,
    scenario_label,
    transition_table,
)
from dronecoach.learning import kernel
from dronecoach.learning.trainer import Trainer, load_q
from dronecoach.parallel import Executor, chunked
from dronecoach.parallel.local import SerialExecutor

Progress = Callable[[str, int, int], None]
# At most this many agents per worker chunk (about a second of learning on the grid): a chunk
# is what comes back at once, what a kill can lose, and one journal write.
CHUNK_AGENTS = 500


@dataclass(frozen=True)
class BuiltChannel:
    """An advice channel and the seconds it took to build (a cold voice channel decodes)."""

    channel: AdviceChannel
    seconds: float


def build_channel(
    config: ExperimentConfig, base_dir: Path | None = None, progress: Progress | None = None
) -> BuiltChannel:
    """The advice channel the config asks for, built once in this process (the voice channel
    decodes its clips here, cached on disk, and ships to workers as a table)."""
    t0 = time.perf_counter()
    if config.channel.kind == "direct":
        channel: AdviceChannel = DirectChannel()
    elif config.channel.kind == "voice":
        from dronecoach.channels.voice import build_voice_channel

        channel = build_voice_channel(config.channel, base_dir or Path.cwd(), progress)
    else:
        raise ValueError(f"unknown channel kind {config.channel.kind!r}")
    return BuiltChannel(channel, time.perf_counter() - t0)


def pick_trainer(results: list[AgentResult]) -> AgentResult:
    """Best autonomous agent: highest mean episode return, ties to the lowest spread."""
    keys = trainer_keys(results)
    return results[min(range(len(results)), key=keys.__getitem__)]


def trainer_keys(agents: Sequence[AgentResult]) -> list[tuple]:
    """pick_trainer's order of each agent: (-mean_return, std_return, agent)."""
    means, stds = return_moments(agents)
    return [(-m, s, a.agent) for m, s, a in zip(means, stds, agents, strict=True)]


@lru_cache(maxsize=64)
def _file_q(path: str, scenario: str, rewards: EnvRewards) -> np.ndarray:
    return load_q(Path(path), transition_table(scenario, rewards))


def check_inputs(config: ExperimentConfig) -> None:
    """Read and check every file the config names, now: each scenario's map and measured
    transition file, and the trainer files (made for the same map). A command calls this
    before it creates or writes any folder, so a wrong file is a UserError that leaves
    nothing behind."""
    for scenario in config.scenarios:
        transition_table(scenario, config.rewards, config.world)
        if config.trainer.source == "files" and any(c.advised for c in config.conditions):
            _file_q(str(config.trainer.files[scenario]), scenario, config.rewards)


def trainer_q(
    config: ExperimentConfig, scenario: str, pool: list[AgentResult] | None
) -> np.ndarray:
    """Phase 2: the trainer's Q-table for one scenario, from its file or the best pool agent."""
    if config.trainer.source == "files":
        return _file_q(str(config.trainer.files[scenario]), scenario, config.rewards)
    if not pool:
        raise ValueError(f"no trainer pool for scenario {scenario!r}")
    return pick_trainer(pool).q


def make_trainer(config: ExperimentConfig, q: np.ndarray) -> Trainer:
    """The trainer the config describes, advising from Q-table q."""
    t = config.trainer
    return Trainer(q, t.judge, t.availability, t.accuracy, t.wrong_evaluation)


def _drop_q(agents: list[AgentResult]) -> None:
    for a in agents:
        a.q = _NO_Q


_NO_Q = np.zeros((0, 0))


def _trainer_key(r: AgentResult) -> tuple:
    return trainer_keys([r])[0]  # pick_trainer's order


def _best_per_scenario(agents: list[AgentResult], pool: str) -> dict[str, AgentResult]:
    """Per scenario the pool agent (with a Q-table) that pick_trainer would choose."""
    by: dict[str, list[AgentResult]] = {}
    for r in agents:
        if r.condition == pool and r.q.size:
            by.setdefault(r.scenario, []).append(r)
    return {label: pick_trainer(group) for label, group in by.items()}


def _run_chunk(
    pack: Callable[[list[AgentResult]], list[AgentResult]] | None,
    keep_q: bool,
    pool: str | None,
    tasks: list[AgentTask],
) -> list[AgentResult]:
    """A worker chunk: train (run_tasks), then `pack` it (a run folder formats its journal
    lines here), then, unless `keep_q`, drop the Q-tables nothing will ask for before they
    travel back: all of them, or with a trainer `pool` condition all but the chunk's best
    pool agent per scenario (the trainer is the best of the chunks' best)."""
    results = run_tasks(tasks)
    if pack is not None:
        results = pack(results)
    if not keep_q:
        best = _best_per_scenario(results, pool) if pool is not None else {}
        _drop_q([r for r in results if best.get(r.scenario) is not r])
    return results


def run_experiment(
    config: ExperimentConfig,
    executor: Executor | None = None,
    on_agent: Callable[[AgentResult], None] | None = None,
    base_dir: Path | None = None,
    channel: BuiltChannel | None = None,
    channel_progress: Progress | None = None,
    done: Mapping[tuple[str, str, int], AgentResult] | None = None,
    on_trainer: Callable[[str, np.ndarray], None] | None = None,
    on_batch: Callable[[list[AgentResult]], None] | None = None,
    keep_q: bool = True,
    pack: Callable[[list[AgentResult]], list[AgentResult]] | None = None,
) -> ExperimentResult:
    """Run every phase of the experiment; `on_agent` is called as each agent finishes.

    `channel` is one already built (else it is built here); `channel_progress(description,
    done, total)` reports a cold voice channel's corpus synthesis and decoding. `done` holds
    agents already trained, by (scenario label, condition, agent): they are reused, not run
    (a resumed run). `on_trainer(label, q)` is called as each scenario's trainer is chosen.
    `on_batch(agents)` is called with each chunk of agents as it comes back from a worker
    (after `on_agent` for each of them). `keep_q=False` drops each agent's Q-table once
    nothing in the protocol needs it (after the callbacks, or with a `pack` after the pack;
    the pool's as soon as a better pool agent comes back, the best after the trainer choice):
    the result then holds episodes only, which is what bounds a large run's memory. With a
    `pack` the tables are dropped on the workers already (all but each chunk's best pool
    agent per scenario), so they never travel back. `pack(chunk)` runs on the worker after training (it
    must be picklable and return the chunk's agents, e.g. a run folder's `packer`): what
    `on_batch` then receives.
    """
    done = done or {}
    executor = executor or SerialExecutor()
    if config.backend == "grid" and (executor.workers == 1 or executor.forks):
        kernel.warm_up()  # forked workers inherit it (loading it costs each about a second)
    built = channel or build_channel(config, base_dir, channel_progress)
    t0 = time.perf_counter()
    channel_table = built.channel.table()
    if channel_table is None and executor.workers > 1:
        raise ValueError("a channel without a table can only run with the serial executor")
    rewards = config.rewards
    tables = {
        scenario_label(s): transition_table(s, rewards, config.world) for s in config.scenarios
    }

    best: dict[str, AgentResult] = {}  # the trainer pool's best so far, per scenario

    def execute(tasks: list[AgentTask], pool: str | None) -> list[AgentResult]:
        keys = [(scenario_label(t.scenario), t.condition.name, t.agent) for t in tasks]
        kept = [done[k] for k in keys if k in done]
        todo = [t for t, k in zip(tasks, keys, strict=True) if k not in done]

        def _keep_best(chunk: list[AgentResult]) -> None:
            # Only the best pool agent per scenario keeps its Q-table (pick_trainer's choice).
            for label, r in _best_per_scenario(chunk, pool).items():
                if label not in best or _trainer_key(r) < _trainer_key(best[label]):
                    if label in best:
                        _drop_q([best[label]])
                    best[label] = r
            _drop_q([r for r in chunk if best.get(r.scenario) is not r])

        if not keep_q and pool is not None:
            _keep_best(kept)

        def on_done(i: int, chunk: list[AgentResult]) -> None:
            for r in chunk:
                if on_agent:
                    on_agent(r)
            if on_batch:
                on_batch(chunk)
            if not keep_q:
                if pool is None:
                    _drop_q(chunk)
                else:
                    _keep_best(chunk)

        n_chunks = max(executor.workers * 4, -(-len(todo) // CHUNK_AGENTS))
        # Without a pack the callbacks here may still need the tables: drop them after those.
        work = partial(_run_chunk, pack, keep_q or pack is None, pool)
        ran = executor.run(work, chunked(todo, n_chunks), on_done)
        return kept + [r for chunk in ran for r in chunk]

    plain = [c for c in config.conditions if not c.advised]
    advised = [c for c in config.conditions if c.advised]
    # The pool the trainer is picked from (its agents' Q-tables are needed until then).
    pool = plain[0].name if plain and advised and config.trainer.source != "files" else None
    results = execute(make_tasks(config, plain), pool)  # phase 1

    trainers: dict[str, Trainer] = {}
    trainer_tables: dict[str, np.ndarray] = {}
    if advised:
        for scenario in config.scenarios:  # phase 2
            label = scenario_label(scenario)
            pool = [r for r in results if r.scenario == label and r.condition == plain[0].name]
            trainer_tables[label] = trainer_q(config, scenario, pool if plain else None)
            trainers[scenario] = make_trainer(config, trainer_tables[label])
            if on_trainer:
                on_trainer(label, trainer_tables[label])
        if not keep_q:
            _drop_q(results)  # the pool's tables: the trainers are chosen
        results += execute(make_tasks(config, advised, trainers, channel_table), None)  # phase 3
    order = {c.name: i for i, c in enumerate(config.conditions)}
    scen = {scenario_label(s): i for i, s in enumerate(config.scenarios)}
    results.sort(key=lambda r: (scen[r.scenario], order[r.condition], r.agent))
    return ExperimentResult(
        config,
        results,
        trainer_tables,
        tables,
        channel_table,
        time.perf_counter() - t0,
        built.channel.name,
        built.seconds,
    )
