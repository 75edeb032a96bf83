"""UAVPhysics-v0 as a Gymnasium env: spaces, info, check_env, seeding, the reference loop."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dronecoach.backends import ENV_IDS
from dronecoach.core.actions import OUTCOME_NAMES, Action
from dronecoach.envs import PHYSICS_ID, make_env
from dronecoach.envs.uav_grid import UAVGridEnv
from dronecoach.envs.uav_physics import UAVPhysicsEnv
from dronecoach.learning.qlearning import QLearningConfig, run_episode
from dronecoach.physics.gl import renderer_error

RENDER_ERROR = renderer_error()


def test_import_dronecoach_does_not_import_mujoco():
    code = "import sys, dronecoach; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_registered_as_the_physics_backend():
    assert ENV_IDS["physics"] == PHYSICS_ID
    env = make_env("physics", "pillars", max_steps=7)
    assert isinstance(env, UAVPhysicsEnv) and env.max_steps == 7


@pytest.mark.parametrize("scenario", ["open", "pillars"])
def test_same_spaces_and_info_keys_as_grid(scenario):
    grid, phys = UAVGridEnv(scenario), UAVPhysicsEnv(scenario)
    assert phys.observation_space == grid.observation_space
    assert phys.action_space == grid.action_space
    (s_g, i_g), (s_p, i_p) = grid.reset(seed=1), phys.reset(seed=1)
    assert s_g == s_p
    assert set(i_g) <= set(i_p)
    assert {"pose", "settled", "sim_steps"} <= set(i_p)
    for a in (Action.FORWARD, Action.TURN_RIGHT, Action.LEFT, Action.UP, Action.STOP):
        out_g, out_p = grid.step(a), phys.step(a)
        assert out_p[:4] == out_g[:4]
        for k in ("x", "y", "heading", "collided", "outcome", "steps"):
            assert out_p[4][k] == out_g[4][k], k
        assert out_p[4]["altitude"] == pytest.approx(out_g[4]["altitude"], abs=0.05)
        assert set(out_p[4]["sensors"]) == set(out_g[4]["sensors"])


def test_check_env_passes():
    check_env(UAVPhysicsEnv("pillars"), skip_render_check=True)


@pytest.mark.skipif(RENDER_ERROR is not None, reason=RENDER_ERROR or "")
def test_check_env_with_rendering_and_frames_show_the_drone():
    env = gym.make(PHYSICS_ID, scenario="open", render_mode="rgb_array", render_size=(120, 160))
    check_env(env.unwrapped)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8 and first.std() > 5
    for _ in range(3):
        env.step(Action.FORWARD)
    assert not np.array_equal(env.render(), first)  # the drone moved
    env.close()


def _fly(seed, actions, **kwargs):
    env = UAVPhysicsEnv("pillars", **kwargs)
    env.reset(seed=seed)
    trace = []
    for a in actions:
        s, r, *_, info = env.step(a)
        trace.append((s, r, info["pose"], env.flyer.data.qpos.tobytes()))
    return trace


ACTIONS = [Action.RIGHT, Action.FORWARD, Action.TURN_LEFT, Action.BACK, Action.UP, Action.STOP]


def test_same_seed_same_trajectory_bit_for_bit():
    assert _fly(5, ACTIONS) == _fly(5, ACTIONS)


def test_other_seed_other_trajectory_but_same_cells():
    a, b = _fly(5, ACTIONS), _fly(6, ACTIONS)
    assert [t[3] for t in a] != [t[3] for t in b]
    assert [t[:2] for t in a] == [t[:2] for t in b]


def test_unseeded_env_repeats_exactly():
    def run():
        env = UAVPhysicsEnv("open")
        env.reset()
        return [env.step(a)[4]["pose"] for a in ACTIONS]

    assert run() == run()


def test_without_noise_the_seed_does_not_matter():
    quiet = {"wind": 0.0, "start_jitter": 0.0}
    assert _fly(1, ACTIONS, **quiet) == _fly(2, ACTIONS, **quiet)


class _Recorder(gym.Wrapper):
    """Records (state, action, next state, outcome) of every step."""

    def __init__(self, env):
        super().__init__(env)
        self.steps = []

    def reset(self, **kwargs):
        self.s, info = self.env.reset(**kwargs)
        return self.s, info

    def step(self, action):
        out = self.env.step(action)
        self.steps.append((self.s, int(action), out[0], out[4]["outcome"], out[1]))
        self.s = out[0]
        return out


@pytest.mark.parametrize("scenario", ["open", "pillars"])
def test_reference_loop_runs_and_agrees_with_table(scenario):
    env = _Recorder(UAVPhysicsEnv(scenario, max_steps=80))
    table = env.unwrapped.table
    q = np.zeros((table.n_states, table.n_actions))
    rng = np.random.default_rng(11)
    for _ in range(2):
        stats = run_episode(env, q, rng, 80, QLearningConfig(epsilon=0.3))
        assert 0 < stats.steps <= 80
    assert len(env.steps) > 80
    assert np.any(q != 0)
    for s, a, s2, outcome, r in env.steps:
        assert s2 == table.next_state[s, a], (s, a)
        assert outcome == OUTCOME_NAMES[table.outcome[s, a]], (s, a)
        assert r == table.reward[s, a]


def test_long_random_flight_in_wind_never_loses_the_drone():
    # Stiff gains once made the rotors saturate and the drone tumble after some actions.
    env = UAVPhysicsEnv("pillars", max_steps=10**6, wind=0.05)
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    for _ in range(300):
        *_, terminated, _, info = env.step(int(rng.integers(9)))
        assert not info["contact"], env.flyer.last_contact
        assert info["settled"] or info["blocked"]
        pose = info["pose"]
        assert abs(pose["position"][2] - (0.5, 1.5, 2.5)[env.flyer.level]) < 0.05
        if terminated:
            env.reset()


def test_stepping_at_the_exit_mirrors_the_table():
    env = UAVPhysicsEnv("open")
    env.reset(seed=0)
    target = env.table.state_index(*env.grid.target, 0)
    env.flyer.place(*env.grid.target, 0, 1)
    env.state = target
    s, r, terminated, truncated, info = env.step(Action.FORWARD)
    assert (s, r, terminated, truncated) == (target, 0.0, True, False)
    assert info["outcome"] == "target" and info["sim_steps"] == 0
