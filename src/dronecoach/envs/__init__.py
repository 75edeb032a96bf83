"""Gymnasium environments of dronecoach, registered on `import dronecoach`.

Each *backend* is an environment id with the same observation and action spaces and `info`
keys; experiments pick one by name (`backend = "grid"` in the config).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

GRID_ID = "dronecoach/UAVGrid-v0"
PHYSICS_ID = "dronecoach/UAVPhysics-v0"

# backend name -> Gymnasium id; other backends add themselves here on import.
BACKENDS: dict[str, str] = {"grid": GRID_ID, "physics": PHYSICS_ID}


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent)."""
    if GRID_ID not in gym.registry:
        gym.register(id=GRID_ID, entry_point="dronecoach.envs.uav_grid:UAVGridEnv")
    if PHYSICS_ID not in gym.registry:
        # A string entry point: mujoco is imported only when a physics env is made.
        gym.register(id=PHYSICS_ID, entry_point="dronecoach.envs.uav_physics:UAVPhysicsEnv")


def make_env(backend: str, scenario: str | Path, **kwargs) -> gym.Env:
    """The unwrapped environment of a backend for a scenario (kwargs: max_steps, rewards, ...)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    return gym.make(BACKENDS[backend], scenario=scenario, **kwargs).unwrapped


register_envs()
