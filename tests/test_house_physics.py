"""The MuJoCo house: furniture boxes at their heights fly as the table says (over, under,
into), and the rangefinders see only what is at the drone's altitude.

A seeded subset: every action from every furniture cell (heading north), plus 200 random
pairs. The full table (10,080 flights, 100 % agreement) is `measure(table, all_pairs(table))`
(docs/world.md)."""

import math

import pytest

pytest.importorskip("mujoco")

from dronecoach.core.actions import Action, Heading
from dronecoach.core.grid import GridMap, load_scenario
from dronecoach.core.transitions import build_table
from dronecoach.physics.agreement import measure, sample_pairs
from dronecoach.physics.executor import ActionFlyer


@pytest.fixture(scope="module")
def house():
    return build_table(load_scenario("house"))


def test_furniture_cells_agree_with_the_table(house):
    grid = house.grid
    pairs = []
    for s in range(house.n_states):
        x, y, h = house.pose(s)
        if h == Heading.N and (x, y) in grid.obstacles and not house.terminal[s]:
            pairs += [(s, a) for a in range(9)]
    pairs += sample_pairs(house, 200, seed=18)
    result = measure(house, pairs)
    assert result.checked == len(pairs) > 300
    assert not result.mismatches, "\n".join(str(m) for m in result.mismatches)


def test_rangefinders_see_by_altitude():
    grid = GridMap.from_text("...\nS_T\n")
    ex = ActionFlyer(grid)
    ex.place(0, 0, Heading.E, 0)
    assert ex.sensors()["front"] == pytest.approx(0.6, abs=0.02)  # the table, at 0.5 m
    ex.place(0, 0, Heading.E, 1)
    assert ex.sensors()["front"] == math.inf  # flying over it at 1.5 m
    flight = ex.execute(Action.FORWARD)
    assert flight.cell == (1, 0) and not flight.collided
    flight = ex.execute(Action.DOWN)  # onto the table: a contact, put back
    assert flight.collided and flight.contact and flight.level == 1


def test_calm_calibration_of_a_height_map_reproduces_its_table(tmp_path):
    """`dronecoach calibrate` flies each state at its own level where the state has one."""
    import numpy as np

    from dronecoach.core.transition_file import read_distribution
    from dronecoach.physics.calibrate import calibrate

    grid = GridMap.from_text("S~T\n", name="hatch")
    table = build_table(grid)
    cal = calibrate(grid, "calm", rollouts=1, seed=0)
    assert np.array_equal(cal.next_state[:, :, 0], table.next_state)
    assert np.array_equal(cal.outcome[:, :, 0], table.outcome)
    assert read_distribution(cal.save(tmp_path / "hatch.npz"), table).source.startswith("physics")
