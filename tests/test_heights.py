"""Obstacles with height: flying over, under and into furniture, sensors by altitude, and the
house; property tests over random height maps (reachability, env against table)."""

import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.core.actions import Action as A
from dronecoach.core.actions import Heading, Outcome
from dronecoach.core.grid import KINDS, LEVELS, START_LEVEL, GridMap, MapError, load_scenario
from dronecoach.core.sensors import proximity
from dronecoach.core.transitions import build_table, with_noise
from dronecoach.envs.uav_grid import UAVGridEnv

E = Heading.E


def table_of(text: str):
    return build_table(GridMap.from_text(text))


def step(table, x, y, level, heading, action):
    """(x, y, level, outcome) after one action from a pose."""
    s = table.state_index(x, y, heading, level)
    n = int(table.next_state[s, action])
    nx, ny, _ = table.pose(n)
    return nx, ny, table.level(n), Outcome(table.outcome[s, action])


def test_low_furniture_is_flown_over_and_hit_low():
    t = table_of("S._.T\n")
    assert t.has_levels
    # At 1.5 m the drone flies over the table (0-1 m); at 0.5 m it hits it.
    assert step(t, 1, 0, 1, E, A.FORWARD) == (2, 0, 1, Outcome.CLOSER)
    assert step(t, 1, 0, 0, E, A.FORWARD) == (1, 0, 0, Outcome.COLLISION)
    # Descending onto the table is a collision; above it, climbing is free.
    assert step(t, 2, 0, 1, E, A.DOWN) == (2, 0, 1, Outcome.COLLISION)
    assert step(t, 2, 0, 1, E, A.UP) == (2, 0, 2, Outcome.FURTHER)
    # The table's own cell has no voxel at level 0.
    with pytest.raises(KeyError):
        t.state_index(2, 0, E, 0)


def test_low_hanging_cupboard_is_flown_under():
    t = table_of("S.~.T\n")
    assert step(t, 1, 0, 1, E, A.FORWARD) == (1, 0, 1, Outcome.COLLISION)
    assert step(t, 1, 0, 0, E, A.FORWARD) == (2, 0, 0, Outcome.CLOSER)
    assert step(t, 2, 0, 0, E, A.UP) == (2, 0, 0, Outcome.COLLISION)  # into the cupboard


def test_tall_furniture_only_over_and_lamp_only_under():
    tall = table_of("S=T\n")
    assert step(tall, 0, 0, 1, E, A.FORWARD)[3] == Outcome.COLLISION
    assert step(tall, 0, 0, 2, E, A.FORWARD) == (1, 0, 2, Outcome.CLOSER)
    lamp = table_of("S-T\n")
    assert step(lamp, 0, 0, 1, E, A.FORWARD) == (1, 0, 1, Outcome.CLOSER)
    assert step(lamp, 0, 0, 2, E, A.FORWARD)[3] == Outcome.COLLISION


def test_altitude_limits_are_not_executed_in_a_height_map():
    t = table_of("S_T\n")
    assert step(t, 0, 0, 2, E, A.UP) == (0, 0, 2, Outcome.FURTHER)
    assert step(t, 0, 0, 0, E, A.DOWN) == (0, 0, 0, Outcome.FURTHER)


def test_target_needs_a_climb_and_the_map_says_so():
    grid = GridMap.from_text("S=T\n")
    assert grid.has_heights
    t = build_table(grid)
    assert t.start_state == t.state_index(0, 0, Heading.N, START_LEVEL)
    with pytest.raises(MapError, match=r"<map>:1:4: .*cannot be reached.*altitude level"):
        GridMap.from_text("S_#T\n")
    with pytest.raises(MapError, match="cannot be reached"):
        GridMap.from_text("SWT\n")


def test_sensors_see_what_is_at_the_drones_altitude():
    grid = GridMap.from_text("._-\n.S~\n.=T\n")
    x, y = grid.start
    # Facing north: front (1,2) low table, right (2,1) cupboard 1-3 m, back (1,0) tall 0-2 m.
    low = proximity(grid, x, y, Heading.N, 0)
    mid = proximity(grid, x, y, Heading.N, 1)
    high = proximity(grid, x, y, Heading.N, 2)
    assert (low["front"], low["right"], low["back"]) == (0.6, math.inf, 0.6)
    assert (mid["front"], mid["right"], mid["back"]) == (math.inf, 0.6, 0.6)
    assert (high["front"], high["right"], high["back"]) == (math.inf, 0.6, math.inf)
    assert low["left"] == mid["left"] == math.inf


def test_walls_are_full_height_and_keep_the_flat_state():
    walls = GridMap.from_text("S.W\n..T\n")
    pillars = GridMap.from_text("S.#\n..T\n")
    assert not walls.has_heights
    tw, tp = build_table(walls), build_table(pillars)
    assert tw.cells.shape == (5, 2)
    np.testing.assert_array_equal(tw.next_state, tp.next_state)
    np.testing.assert_array_equal(tw.outcome, tp.outcome)
    assert proximity(walls, 1, 1, Heading.E)["front"] == 0.5  # a wall fills its cell
    assert proximity(pillars, 1, 1, Heading.E)["front"] == 0.6


def test_bad_characters_name_line_and_column():
    with pytest.raises(MapError, match=r"m.txt:3:2: unknown character 'x'.*'_' low furniture"):
        GridMap.from_text("# a comment\nS_.\n.xT\n", source="m.txt")


def test_paper_maps_keep_their_states_and_text():
    assert build_table(load_scenario("open")).n_states == 400
    assert build_table(load_scenario("pillars")).n_states == 356
    for name in ("open", "pillars"):
        grid = load_scenario(name)
        assert not grid.has_heights and not grid.obstacles
        assert GridMap.from_text(grid.to_text()) == GridMap.from_text(grid.to_text())


def test_house_needs_up_or_down():
    grid = load_scenario("house")
    assert grid.has_heights
    # At one level only (1.5 m) the window cannot be reached; with climbs it can.
    seen, queue = {grid.start}, deque([grid.start])
    while queue:
        x, y = queue.popleft()
        for dx, dy in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            n = (x + dx, y + dy)
            if n not in seen and grid.is_free(*n, START_LEVEL):
                seen.add(n)
                queue.append(n)
    assert grid.target not in seen
    table = build_table(grid)
    assert table.n_states == 1124
    kinds = {c for c in grid.obstacles.values()}
    assert kinds == set(KINDS) - {"#"}
    assert GridMap.from_text(grid.to_text(), name="house") == grid


def test_house_env_reports_altitude_from_the_state():
    env = UAVGridEnv("house")
    _, info = env.reset(seed=0)
    assert info["altitude"] == LEVELS[START_LEVEL]
    s, r, *_, info = env.step(A.DOWN)
    assert info["altitude"] == 0.5 and env.table.level(s) == 0 and r == -1
    s, r, *_, info = env.step(A.DOWN)
    assert info["altitude"] == 0.5 and r == -1  # the floor level: not executed


# -- property tests over random height maps ------------------------------------------------

CHARS = [".", ".", ".", "#", "W", "_", "=", "-", "~"]


@st.composite
def height_maps(draw):
    w = draw(st.integers(2, 6))
    h = draw(st.integers(1, 5))
    rows = [[draw(st.sampled_from(CHARS)) for _ in range(w)] for _ in range(h)]
    cells = [(x, y) for y in range(h) for x in range(w)]
    s, t = draw(st.lists(st.sampled_from(cells), min_size=2, max_size=2, unique=True))
    rows[s[1]][s[0]], rows[t[1]][t[0]] = "S", "T"
    return "\n".join("".join(r) for r in rows) + "\n"


def voxel_path_exists(grid: GridMap) -> bool:
    """Independent BFS over (x, y, level): 4 moves and climbs, through free voxels."""
    start = (*grid.start, START_LEVEL)
    seen, queue = {start}, deque([start])
    while queue:
        x, y, z = queue.popleft()
        if (x, y) == grid.target:
            return True
        for dx, dy, dz in ((0, 1, 0), (1, 0, 0), (0, -1, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1)):
            n = (x + dx, y + dy, z + dz)
            if n in seen or not (0 <= n[0] < grid.width and 0 <= n[1] < grid.height):
                continue
            if not 0 <= n[2] < 3:
                continue
            kind = grid.kind_at(n[0], n[1])
            if kind is None or not (kind.bottom < LEVELS[n[2]] < kind.top):
                seen.add(n)
                queue.append(n)
    return False


def raw_grid(text: str) -> GridMap:
    """The map of `text` without the parser's checks."""
    rows = text.splitlines()
    cells = {(x, len(rows) - 1 - r): c for r, line in enumerate(rows) for x, c in enumerate(line)}
    start = next(k for k, c in cells.items() if c == "S")
    target = next(k for k, c in cells.items() if c == "T")
    obstacles = {k: c for k, c in cells.items() if c in KINDS and c != "#"}
    pillars = frozenset(k for k, c in cells.items() if c == "#")
    return GridMap(len(rows[0]), len(rows), start, target, pillars, "raw", obstacles)


@settings(max_examples=120, deadline=None)
@given(height_maps())
def test_a_map_loads_exactly_when_its_target_is_reachable(text):
    reachable = voxel_path_exists(raw_grid(text))
    try:
        grid = GridMap.from_text(text)
    except MapError as exc:
        assert "cannot be reached" in str(exc)
        assert not reachable
        return
    assert reachable
    table = build_table(grid)
    assert table.has_levels == grid.has_heights
    seen, queue = {table.start_state}, deque([table.start_state])
    while queue:  # the table itself leads from the start to the target
        for n in table.next_state[queue.popleft()]:
            if int(n) not in seen:
                seen.add(int(n))
                queue.append(int(n))
    assert any(table.terminal[s] for s in seen)


@settings(max_examples=60, deadline=None)
@given(height_maps(), st.lists(st.integers(0, 8), max_size=60), st.floats(0, 0.3))
def test_env_agrees_with_the_table_on_random_height_maps(text, actions, slip):
    try:
        grid = GridMap.from_text(text)
    except MapError:
        return
    table = with_noise(build_table(grid), slip=slip, stall=0.1)
    env = UAVGridEnv(table=table, max_steps=10_000)
    _, info = env.reset(seed=1)
    rng = np.random.default_rng(1)  # the same stream as the env's np_random
    for a in actions:
        s = env.state
        k = table.sample(s, a, rng.random()) if table.stochastic else 0
        s2, r, terminated, _, info = env.step(a)
        assert s2 == table.next_states[s, a, k] and r == table.rewards_k[s, a, k]
        x, y, h = table.pose(s2)
        level = table.level(s2)
        if table.has_levels:
            assert info["altitude"] == LEVELS[level]
            assert grid.is_free(x, y, level)
            assert info["sensors"] == proximity(grid, x, y, h, level)
        else:
            assert grid.is_free(x, y)
        if terminated:
            assert (x, y) == grid.target
            break


def test_house_env_passes_gymnasium_checks():
    from gymnasium.utils.env_checker import check_env

    env = UAVGridEnv("house", render_mode="rgb_array")
    check_env(env, skip_render_check=False)
    env.reset(seed=0)
    assert env.render().shape == (10 * 24, 12 * 24, 3)
    text = UAVGridEnv("house", render_mode="ansi")
    text.reset(seed=0)
    assert "=" in text.render() and "~" in text.render()
