"""Gymnasium environments of dronecoach, registered on `import dronecoach`."""

import gymnasium as gym

GRID_ID = "dronecoach/UAVGrid-v0"


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent)."""
    if GRID_ID not in gym.registry:
        gym.register(id=GRID_ID, entry_point="dronecoach.envs.uav_grid:UAVGridEnv")


register_envs()
