"""The experiment runner on the physics backend gives the grid backend's results exactly."""

import tomllib

import pytest

from dronecoach.experiment.config import ConfigError, parse_config
from dronecoach.experiment.protocol import run_experiment
from dronecoach.parallel.local import SerialExecutor


def _episodes(backend: str):
    config = parse_config(
        {
            "name": "tiny",
            "seed": 3,
            "scenarios": ["pillars"],
            "agents": 2,
            "episodes": 2,
            "max_steps": 60,
            "backend": backend,
        }
    )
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


def test_physics_task_results_do_not_depend_on_earlier_tasks_in_the_worker():
    """The physics env is reused within a process; its noise (wind, start jitter) is reseeded
    from each task, so a task's flights are the same whatever ran before it."""
    from dronecoach.experiment import tasks as experiment
    from dronecoach.experiment.tasks import make_tasks, run_tasks

    config = parse_config(
        {
            "scenarios": ["open"],
            "agents": 2,
            "episodes": 1,
            "max_steps": 8,
            "backend": "physics",
            "conditions": [{"name": "autonomous"}],
        }
    )
    first, second = make_tasks(config, config.conditions)
    env = experiment._env("physics", "open", 8, second.rewards, "calm")  # the env run_task uses

    def noise_state_after(tasks):
        result = run_tasks(tasks)[-1]
        return result, env.np_random.bit_generator.state["state"], env.flyer.data.qpos.tobytes()

    alone, state_alone, pose_alone = noise_state_after([second])
    after, state_after, pose_after = noise_state_after([first, second])
    assert state_alone == state_after and pose_alone == pose_after
    assert alone.q.tobytes() == after.q.tobytes()
    assert [e.env_return for e in alone.episodes] == [e.env_return for e in after.episodes]


def test_physics_wind_from_the_config_reaches_the_env():
    from dronecoach.experiment import tasks as experiment

    data = {"scenarios": ["open"], "agents": 1, "episodes": 1, "max_steps": 12,
            "backend": "physics", "physics": {"wind": "gusty"},
            "conditions": [{"name": "autonomous"}]}  # fmt: skip
    config = parse_config(data)
    (task,) = experiment.make_tasks(config, config.conditions)
    assert task.wind == "gusty"
    experiment.run_tasks([task])
    env = experiment._env("physics", "open", 12, task.rewards, "gusty")
    assert env.disturbance.name == "gusty" and env.flyer.sim_steps > 0
    assert parse_config(tomllib.loads(config.to_toml())).physics.wind == "gusty"


def test_calm_physics_table_is_left_out_of_resolved_configs():
    """Store keys and resolved files of runs without wind are what they were before."""
    config = parse_config({"backend": "physics", "physics": {"wind": "calm"}})
    assert "physics" not in config.model_dump() and "[physics]" not in config.to_toml()


def test_wind_on_the_grid_backend_is_refused_with_the_way_to_do_it():
    with pytest.raises(ConfigError, match="dronecoach calibrate --wind breeze"):
        parse_config({"physics": {"wind": "breeze"}})
