"""The experiment runner on the physics backend gives the grid backend's results exactly."""

from dronecoach.config import parse_config
from dronecoach.executors import SerialExecutor
from dronecoach.experiment import run_experiment


def _episodes(backend: str):
    config = parse_config(
        {"name": "tiny", "seed": 3, "scenarios": ["pillars"], "agents": 2, "episodes": 2,
         "max_steps": 60, "backend": backend}
    )  # fmt: skip
    result = run_experiment(config, SerialExecutor())
    return {
        (a.scenario, a.condition, a.agent): [
            (e.steps, e.env_return, e.received_return, e.collisions, e.reached) for e in a.episodes
        ]
        for a in result.agents
    }


def test_physics_backend_reproduces_grid_results_through_the_runner():
    grid, physics = _episodes("grid"), _episodes("physics")
    assert len(grid) == 8  # 4 paper conditions x 2 agents
    assert physics == grid
    assert sum(steps for eps in physics.values() for steps, *_ in eps) > 100
