"""dronecoach: interactive reinforcement learning of drone control, advised by voice.

Importing the package is cheap; `import dronecoach.envs` registers the Gymnasium environments.
"""

__version__ = "0.1.0"
