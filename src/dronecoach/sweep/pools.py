"""Trainer pools of a sweep: the stored autonomous agents each trainer is picked from."""

from __future__ import annotations

import numpy as np

from dronecoach.experiment.protocol import pick_trainer, trainer_q
from dronecoach.experiment.tasks import AgentResult, scenario_label
from dronecoach.sweep.spec import Plan, Pool
from dronecoach.sweep.store import Store


def pool_agents(pool: Pool, store: Store) -> list[AgentResult] | None:
    """A pool's stored agents, or None while any of them is missing or failed."""
    stored = store.get(pool.members)
    if any(m not in stored or not stored[m].ok for m in pool.members):
        return None
    label = scenario_label(pool.scenario)
    return [
        AgentResult(label, pool.condition.name, i, stored[m].episodes, [], stored[m].q)
        for i, m in enumerate(pool.members)
    ]


def pool_trainers(plan: Plan, store: Store) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Each pool's trainer Q-table (best autonomous agent), or why there is none."""
    trainers: dict[str, np.ndarray] = {}
    errors: dict[str, str] = {}
    for key, pool in plan.pools.items():
        agents = pool_agents(pool, store)
        if agents is None:
            stored = store.get(pool.members)
            bad = sum(m not in stored or not stored[m].ok for m in pool.members)
            errors[key] = f"trainer pool {key}: {bad} of {len(pool.members)} agents failed"
            continue
        trainers[key] = trainer_q(pool.config, pool.scenario, agents)
    return trainers, errors


def pool_choices(plan: Plan, store: Store) -> list[dict]:
    """One row per trainer pool: which agent became the trainer and how it did."""
    rows = []
    for key, pool in plan.pools.items():
        scenario = scenario_label(pool.scenario)
        agents = pool_agents(pool, store)
        if agents is None:
            rows.append({"pool": key, "scenario": scenario})
            continue
        best = pick_trainer(agents)
        rows.append(
            {
                "pool": key,
                "scenario": scenario,
                "episodes": pool.config.episodes,
                "agents": len(agents),
                "trainer_agent": best.agent,
                "trainer_mean_return": best.mean_return,
                "pool_mean_return": float(np.mean([a.mean_return for a in agents])),
            }
        )
    return rows
