"""The world's engines ("backends"): each name, and the Gymnasium environment that is it.

One place for the names, so the config's schema, the command line and the environment
registry cannot disagree. Light on purpose: the command line reads it at start-up.
"""

from typing import Literal, get_args

Backend = Literal["grid", "physics"]
BACKEND_NAMES: tuple[str, ...] = get_args(Backend)
ENV_IDS: dict[str, str] = {"grid": "dronecoach/UAVGrid-v0", "physics": "dronecoach/UAVPhysics-v0"}
ENTRY_POINTS: dict[str, str] = {
    "grid": "dronecoach.envs.uav_grid:UAVGridEnv",
    "physics": "dronecoach.envs.uav_physics:UAVPhysicsEnv",  # mujoco loads when one is made
}
