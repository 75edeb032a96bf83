"""Map files: parsing, layout, and clear errors naming line and column."""

import pytest

from dronecoach.core.grid import GridMap, MapError, load_scenario


def test_pillars_layout_blocks_shortest_paths_but_keeps_target_reachable():
    grid = load_scenario("pillars")
    assert grid.start == (0, 0) and grid.target == (9, 9)
    assert len(grid.reachable_cells()) == 89
    # At least one pillar lies inside the start-target rectangle of the 18-move shortest paths.
    assert any(0 < x < 9 and 0 < y < 9 for x, y in grid.pillars)


def test_round_trip_text():
    grid = load_scenario("pillars")
    assert GridMap.from_text(grid.to_text()) == GridMap.from_text(grid.to_text(), name="custom")
    assert GridMap.from_text(grid.to_text()).pillars == grid.pillars


def test_load_map_file(tmp_path):
    path = tmp_path / "corridor.txt"
    path.write_text("# a corridor\n.#T\nS..\n")
    grid = load_scenario(path)
    assert grid.name == "corridor"
    assert (grid.width, grid.height, grid.start, grid.target) == (3, 2, (0, 0), (2, 1))
    assert grid.pillars == {(1, 1)}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("S.X\n..T\n", r":1:3: unknown character 'X'"),
        ("...\n..T\n", "no start cell"),
        ("S..\n...\n", "no target cell"),
        ("S..\n..\n..T\n", ":2: row has 2 cells but the first row has 3"),
        ("S#T\n##.\n", ":1:3: the target cannot be reached"),
        ("SS.\n..T\n", ":1:2: a second start"),
    ],
)
def test_map_errors_name_line_and_column(text, expected):
    with pytest.raises(MapError, match=expected):
        GridMap.from_text(text, source="m.txt")


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(MapError, match="open, pillars"):
        load_scenario("moon")


def test_missing_map_file(tmp_path):
    with pytest.raises(MapError, match="does not exist"):
        load_scenario(tmp_path / "nope.txt")
