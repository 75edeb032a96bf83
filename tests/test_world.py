"""The world's semantics, action by action, and its invariants."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import dronecoach.envs  # noqa: F401  (registers the environments)
from dronecoach.core import Action, Heading, Outcome
from dronecoach.core.grid import GridMap, load_scenario
from dronecoach.envs.uav_grid import UAVGridEnv

A = Action


def env_at(scenario: str, x: int, y: int, heading: Heading) -> UAVGridEnv:
    env = UAVGridEnv(scenario)
    env.reset(seed=0)
    env.state = env.table.state_index(x, y, heading)
    return env


def test_state_counts(open_table, pillars_table):
    assert open_table.n_states == 400
    assert pillars_table.n_states == 356
    assert len(load_scenario("pillars").pillars) == 11
    assert open_table.n_actions == 9


def test_state_index_round_trips(pillars_table):
    for s in range(pillars_table.n_states):
        x, y, h = pillars_table.pose(s)
        assert pillars_table.state_index(x, y, h) == s
        assert (x, y) not in pillars_table.grid.pillars


@pytest.mark.parametrize(
    ("heading", "action", "delta"),
    [
        (Heading.N, A.FORWARD, (0, 1)),
        (Heading.N, A.RIGHT, (1, 0)),
        (Heading.N, A.BACK, (0, -1)),
        (Heading.N, A.LEFT, (-1, 0)),
        (Heading.E, A.FORWARD, (1, 0)),
        (Heading.E, A.RIGHT, (0, -1)),
        (Heading.E, A.LEFT, (0, 1)),
        (Heading.S, A.FORWARD, (0, -1)),
        (Heading.S, A.RIGHT, (-1, 0)),
        (Heading.W, A.FORWARD, (-1, 0)),
        (Heading.W, A.RIGHT, (0, 1)),
        (Heading.W, A.BACK, (1, 0)),
    ],
)
def test_moves_are_relative_to_heading(heading, action, delta):
    env = env_at("open", 5, 5, heading)
    _, _, _, _, info = env.step(action)
    assert (info["x"], info["y"]) == (5 + delta[0], 5 + delta[1])
    assert info["heading"] == heading.name
    assert not info["collided"]


def test_turns_change_heading_only():
    env = env_at("open", 3, 3, Heading.N)
    _, r, _, _, info = env.step(A.TURN_RIGHT)
    assert (info["x"], info["y"], info["heading"]) == (3, 3, "E")
    assert r == -1 and info["outcome"] == "further"
    env.step(A.TURN_LEFT)
    _, _, _, _, info = env.step(A.TURN_LEFT)
    assert info["heading"] == "W"


def test_wall_blocks_move_with_collision():
    env = env_at("open", 0, 0, Heading.N)
    _, r, terminated, _, info = env.step(A.LEFT)
    assert (info["x"], info["y"]) == (0, 0)
    assert r == -20 and info["collided"] and info["outcome"] == "collision"
    assert not terminated
    _, r, _, _, info = env.step(A.BACK)
    assert r == -20 and (info["x"], info["y"]) == (0, 0)


def test_pillar_blocks_move():
    # Pillar at (4, 5): from (4, 4) facing north, forward is blocked.
    env = env_at("pillars", 4, 4, Heading.N)
    assert env._info()["sensors"]["front"] == pytest.approx(0.6)
    _, r, _, _, info = env.step(A.FORWARD)
    assert (info["x"], info["y"]) == (4, 4) and r == -20 and info["collided"]


def test_closer_and_further_rewards():
    env = env_at("open", 2, 2, Heading.N)
    _, r, _, _, info = env.step(A.FORWARD)
    assert r == 1.5 and info["outcome"] == "closer"
    _, r, _, _, info = env.step(A.BACK)
    assert r == -1 and info["outcome"] == "further"


@pytest.mark.parametrize("action", [A.STOP, A.UP, A.DOWN])
def test_stop_and_altitude_changes_score_further(action):
    env = env_at("open", 2, 2, Heading.E)
    _, r, _, _, info = env.step(action)
    assert r == -1 and info["outcome"] == "further" and (info["x"], info["y"]) == (2, 2)


def test_altitude_is_clamped_between_limits():
    env = UAVGridEnv("open")
    _, info = env.reset(seed=0)
    assert info["altitude"] == 1.5
    altitudes = [env.step(A.UP)[4]["altitude"] for _ in range(3)]
    assert altitudes == [2.5, 2.5, 2.5]
    altitudes = [env.step(A.DOWN)[4]["altitude"] for _ in range(4)]
    assert altitudes == [1.5, 0.5, 0.5, 0.5]


def test_target_terminates_with_reward():
    env = env_at("open", 9, 8, Heading.N)
    _, r, terminated, truncated, info = env.step(A.FORWARD)
    assert r == 1000 and terminated and not truncated and info["outcome"] == "target"


def test_truncation_at_step_limit():
    env = UAVGridEnv("open", max_steps=5)
    env.reset(seed=0)
    flags = [env.step(A.STOP)[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def test_sensors_are_body_fixed():
    env = env_at("open", 0, 0, Heading.E)
    s = env._info()["sensors"]
    assert s == {"front": math.inf, "right": 0.5, "back": 0.5, "left": math.inf}


def test_reset_info_keys():
    env = gym.make("dronecoach/UAVGrid-v0", scenario="pillars")
    obs, info = env.reset(seed=1)
    assert obs == env.unwrapped.table.start_state
    assert {"x", "y", "heading", "altitude", "sensors", "collided", "outcome"} <= set(info)
    assert (info["x"], info["y"], info["heading"]) == (0, 0, "N")
    assert info["outcome"] is None and not info["collided"]  # no step yet
    env.step(0)
    _, info = env.reset(seed=1)
    assert info["outcome"] is None  # not the last episode's last outcome


@pytest.mark.parametrize("scenario", ["open", "pillars"])
def test_check_env(scenario):
    check_env(
        gym.make("dronecoach/UAVGrid-v0", scenario=scenario).unwrapped, skip_render_check=False
    )


def test_renders():
    env = gym.make("dronecoach/UAVGrid-v0", scenario="pillars", render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    rows = text.splitlines()[:10]
    assert rows[-1].startswith("^") and rows[0].endswith("T")
    assert sum(r.count("#") for r in rows) == 11
    rgb = gym.make("dronecoach/UAVGrid-v0", render_mode="rgb_array")
    rgb.reset(seed=0)
    img = rgb.render()
    assert img.shape == (240, 240, 3) and img.dtype == np.uint8
    # The drone (red) is drawn in the bottom-left cell and nowhere else.
    red = (img[..., 0] > 150) & (img[..., 1] < 80)
    ys, xs = np.nonzero(red)
    assert ys.min() >= 216 and xs.max() < 24


@settings(max_examples=60, deadline=None)
@given(
    scenario=st.sampled_from(["open", "pillars"]), actions=st.lists(st.integers(0, 8), max_size=200)
)
def test_random_actions_stay_inside_and_off_pillars(scenario, actions):
    env = UAVGridEnv(scenario, max_steps=10_000)
    _, info = env.reset(seed=0)
    grid = env.grid
    for a in actions:
        _, r, terminated, _, info = env.step(a)
        assert 0 <= info["x"] < grid.width and 0 <= info["y"] < grid.height
        assert (info["x"], info["y"]) not in grid.pillars
        assert 0.5 <= info["altitude"] <= 2.5
        assert r in (-20, -1, 1.5, 1000)
        if terminated:
            assert (info["x"], info["y"]) == grid.target
            break


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_table_agrees_with_move_rules_on_random_maps(data):
    """Any valid random map: every transition is a legal 1-cell move or a blocked stay."""
    w = data.draw(st.integers(2, 6))
    h = data.draw(st.integers(2, 6))
    cells = [(x, y) for x in range(w) for y in range(h)]
    pillars = data.draw(st.sets(st.sampled_from(cells[1:-1]), max_size=len(cells) // 3))
    grid = GridMap(w, h, (0, 0), (w - 1, h - 1), frozenset(pillars))
    if grid.target not in grid.reachable_cells():
        return
    from dronecoach.core.transitions import build_table

    table = build_table(grid)
    for s in range(table.n_states):
        if table.terminal[s]:
            continue
        x, y, _ = table.pose(s)
        for a in range(9):
            nx, ny, _ = table.pose(int(table.next_state[s, a]))
            if table.outcome[s, a] == Outcome.COLLISION:
                assert (nx, ny) == (x, y)
            else:
                assert abs(nx - x) + abs(ny - y) <= 1
                assert grid.is_free(nx, ny)
