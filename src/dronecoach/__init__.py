"""dronecoach: interactive reinforcement learning of drone control, advised by voice."""

from dronecoach import envs as _envs  # noqa: F401  (registers the Gymnasium environments)

__version__ = "0.1.0"
