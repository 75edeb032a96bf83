"""Gymnasium environments of dronecoach, registered when this package is imported.

Each *backend* (`dronecoach.backends`) is an environment id with the same observation and
action spaces and `info` keys; experiments pick one by name (`backend = "grid"` in the
config). `import dronecoach` alone does not import Gymnasium; `import dronecoach.envs` does, or
let Gymnasium import it: `gym.make("dronecoach.envs:dronecoach/UAVGrid-v0")`.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from dronecoach.backends import ENTRY_POINTS, ENV_IDS

GRID_ID = ENV_IDS["grid"]
PHYSICS_ID = ENV_IDS["physics"]
# Not a backend of the tabular protocol (its state is continuous): the deep agents' world.
FLIGHT_ID = "dronecoach/UAVFlight-v0"
FLIGHT_ENTRY_POINT = "dronecoach.envs.uav_flight:UAVFlightEnv"


def register_envs() -> None:
    """Register every backend's environment with Gymnasium (idempotent)."""
    for name, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINTS[name])
    if FLIGHT_ID not in gym.registry:
        gym.register(id=FLIGHT_ID, entry_point=FLIGHT_ENTRY_POINT)


def make_env(backend: str, scenario: str | Path, **kwargs) -> gym.Env:
    """The unwrapped environment of a backend for a scenario (kwargs: max_steps, rewards, ...)."""
    if backend not in ENV_IDS:
        raise ValueError(f"unknown backend {backend!r}; known: {', '.join(ENV_IDS)}")
    return gym.make(ENV_IDS[backend], scenario=scenario, **kwargs).unwrapped


register_envs()
