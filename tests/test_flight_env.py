"""UAVFlight-v0: Gymnasium's checker, spaces, reward classes, termination, seeded repeats."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.core.actions import Action
from dronecoach.core.grid import GridMap
from dronecoach.core.transitions import build_table
from dronecoach.envs import FLIGHT_ID
from dronecoach.envs.uav_flight import UAVFlightEnv, discrete_command, nearest_command

TINY = GridMap.from_text("..T\n...\nS..", name="tiny")


@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_env_checker_passes(mode):
    env = gym.make(FLIGHT_ID, scenario="pillars", action_mode=mode).unwrapped
    check_env(env, skip_render_check=True)


def test_registered_and_spaces():
    env = gym.make(FLIGHT_ID).unwrapped
    assert isinstance(env, UAVFlightEnv)
    assert env.action_space == gym.spaces.Discrete(9)
    obs, info = env.reset(seed=0)
    assert obs.shape == (14,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert info["state"] == env.table.start_state and info["outcome"] == "further"


def test_forward_flies_one_move_length_per_step_north():
    env = UAVFlightEnv("open", start_jitter=0.0)
    env.reset(seed=0)
    for _ in range(10):
        _obs, r, term, trunc, info = env.step(Action.FORWARD)
        assert not term and not trunc
    x, y, z = info["position"]
    # Heading north; held at 1 m/s for 10 x 0.2 s: about 2 m from y = 0.5.
    assert 2.3 < y < 2.6 and abs(x - 0.5) < 0.05 and abs(z - 1.5) < 0.05
    assert info["outcome"] == "closer" and r > 0


def test_collision_terminates_or_puts_back():
    env = UAVFlightEnv("open")
    env.reset(seed=0)
    for _ in range(10):  # left of north is west: the wall at x = 0
        _obs, r, term, _trunc, info = env.step(Action.LEFT)
        if term:
            break
    assert term and info["outcome"] == "collision" and r == -20.0 and info["collided"]
    env = UAVFlightEnv("open", terminate_on_collision=False)
    env.reset(seed=0)
    seen = False
    for _ in range(10):
        _obs, r, term, _trunc, info = env.step(Action.LEFT)
        seen |= info["outcome"] == "collision"
        assert not term
    assert seen and info["position"][0] > 0.05


def test_target_terminates_with_the_target_reward():
    env = UAVFlightEnv(scenario=None, table=build_table(TINY))
    env.reset(seed=0)
    total, info = 0.0, {}
    for a in [Action.FORWARD] * 10 + [Action.RIGHT] * 12:
        _obs, r, term, _trunc, info = env.step(a)
        total += r
        if term:
            break
    assert term and info["outcome"] == "target" and r == 1000.0
    assert (info["x"], info["y"]) == TINY.target


def test_truncation_at_the_time_limit():
    env = UAVFlightEnv("open", time_limit=1.0)
    env.reset(seed=0)
    out = [env.step(Action.STOP) for _ in range(5)]
    assert [o[3] for o in out] == [False] * 4 + [True]
    assert all(abs(o[1]) < 0.05 for o in out)  # a hover earns about nothing


@pytest.mark.parametrize("wind", ["calm", "gusty"])
def test_seeded_runs_repeat_exactly(wind):
    def run(seed):
        env = UAVFlightEnv("pillars", wind=wind, terminate_on_collision=False)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(5)
        out = [obs]
        for _ in range(30):
            obs, r, *_ = env.step(int(rng.integers(9)))
            out.append(obs)
            out.append(np.float32(r))
        return np.concatenate([np.atleast_1d(o) for o in out])

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize(("scenario", "wind"), [("pillars", "calm"), ("open", "gusty")])
def test_one_compiled_call_flies_the_python_loops_trajectory(scenario, wind):
    """physics.velocity.fly (mj_step called from compiled code) against the same physics
    steps from Python: the same observations, rewards and infos, bit for bit, collisions
    (put back and terminated) included."""

    def run(compiled, terminate):
        env = UAVFlightEnv(scenario, wind=wind, terminate_on_collision=terminate)
        assert env._ptrs is not None  # this MuJoCo build allows the compiled path
        if not compiled:
            env._ptrs = None
        rng = np.random.default_rng(11)
        out, outcomes = [env.reset(seed=2)[0]], set()
        for _ in range(400):
            obs, r, term, trunc, info = env.step(int(rng.integers(9)))
            out += [obs, np.float32(r), np.float32(info["sim_steps"])]
            outcomes.add(info["outcome"])
            if term or trunc:
                out.append(env.reset()[0])
        return np.concatenate([np.atleast_1d(o) for o in out]), outcomes

    for terminate in (True, False):
        (a, seen), (b, _) = run(True, terminate), run(False, terminate)
        assert np.array_equal(a, b)
        assert "collision" in seen


def test_continuous_command_is_the_discrete_one():
    d = UAVFlightEnv("open", start_jitter=0.0)
    c = UAVFlightEnv("open", start_jitter=0.0, action_mode="continuous")
    d.reset(seed=1)
    c.reset(seed=1)
    for a in [4, 4, 2, 6, 0, 8]:
        od, *_ = d.step(a)
        oc, *_ = c.step(discrete_command(a).astype(np.float32))
        assert np.array_equal(od, oc)
    assert all(nearest_command(discrete_command(a)) == a for a in range(9))


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="action_mode"):
        UAVFlightEnv(action_mode="joystick")
    with pytest.raises(ValueError, match="whole number"):
        UAVFlightEnv(control_step=0.015)
    env = UAVFlightEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not in"):
        env.step(9)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.integers(0, 8), min_size=1, max_size=12), st.integers(0, 2**31 - 1))
def test_observations_stay_in_the_space(actions, seed):
    env = _shared()
    obs, _ = env.reset(seed=seed)
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        assert env.observation_space.contains(obs)
        assert math.isfinite(r)
        assert info["state"] in range(env.table.n_states)
        if term or trunc:
            break


_ENV = []


def _shared():
    if not _ENV:
        _ENV.append(UAVFlightEnv("pillars", wind="breeze"))
    return _ENV[0]
