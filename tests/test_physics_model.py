"""The generated MJCF: arena geometry from the map, quadrotor constants, sensors, mixing."""

import math

import mujoco
import numpy as np
import pytest

from dronecoach.core.grid import PILLAR_DIAMETER, GridMap, load_scenario
from dronecoach.core.sensors import proximity
from dronecoach.core.transitions import build_table
from dronecoach.physics.controller import mixing_matrix
from dronecoach.physics.executor import ActionFlyer, heading_yaw, yaw_heading
from dronecoach.physics.model import Quadrotor, build_mjcf, exit_side


@pytest.fixture(scope="module", params=["open", "pillars"])
def executor(request):
    return ActionFlyer(load_scenario(request.param))


def _ray(model, data, origin, direction):
    geomid = np.array([-1], dtype=np.int32)
    dist = mujoco.mj_ray(
        model, data, np.array(origin, float), np.array(direction, float), None, 1, -1, geomid
    )
    return dist, int(geomid[0])


def test_pillars_are_cylinders_of_the_map_cells(executor):
    m = executor.model
    names = [m.geom(i).name for i in range(m.ngeom) if m.geom(i).name.startswith("pillar_")]
    assert sorted(names) == sorted(f"pillar_{x}_{y}" for x, y in executor.grid.pillars)
    for x, y in executor.grid.pillars:
        g = m.geom(f"pillar_{x}_{y}")
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
        assert g.size[0] == pytest.approx(PILLAR_DIAMETER / 2)
        assert tuple(g.pos[:2]) == pytest.approx((x + 0.5, y + 0.5))


def test_exit_opening_only_beside_the_target(executor):
    m, d = executor.model, executor.data
    tx, ty = executor.grid.target
    assert exit_side(executor.grid) == "north"
    # From the target cell centre, north leads out of the arena; from its west neighbour, a wall.
    dist, _ = _ray(m, d, (tx + 0.5, ty + 0.5, 1.5), (0, 1, 0))
    assert dist == -1
    dist, gid = _ray(m, d, (tx - 0.5, ty + 0.5, 1.5), (0, 1, 0))
    assert dist == pytest.approx(0.5) and m.geom(gid).name.startswith("wall_north")
    # The east wall is closed beside the target.
    dist, _ = _ray(m, d, (tx + 0.5, ty + 0.5, 1.5), (1, 0, 0))
    assert dist == pytest.approx(0.5)


def test_inner_target_has_no_opening():
    grid = GridMap.from_text("S..\n.T.\n...\n")
    assert exit_side(grid) is None
    mujoco.MjModel.from_xml_string(build_mjcf(grid))  # compiles with four closed walls


def test_quadrotor_constants_reach_the_model():
    quad = Quadrotor()
    m = mujoco.MjModel.from_xml_string(build_mjcf(load_scenario("open"), quad))
    body = m.body("drone")
    assert body.mass[0] == pytest.approx(quad.mass)
    assert tuple(body.inertia) == pytest.approx(quad.inertia)
    assert m.nu == 4 and m.na == 4  # one motor-lag state per rotor
    for i in range(4):
        assert m.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_FILTER
        assert m.actuator_dynprm[i, 0] == pytest.approx(quad.motor_lag)
    # Hover needs a quarter of the weight per rotor, within the thrust range.
    assert quad.mass * 9.81 / 4 < quad.max_thrust


def test_mixing_matrix_yaw_and_roll_signs():
    a = mixing_matrix(Quadrotor())
    hover = np.linalg.solve(a, [6.0, 0, 0, 0])
    assert hover == pytest.approx(np.full(4, 1.5))
    yaw = np.linalg.solve(a, [6.0, 0, 0, 0.01])
    assert yaw[0] > 1.5 and yaw[2] > 1.5 and yaw[1] < 1.5 and yaw[3] < 1.5  # +z spinners


def test_rangefinders_match_grid_proximity_at_every_cell_centre(executor):
    table = build_table(executor.grid)
    for s in range(table.n_states):
        x, y, h = table.pose(s)
        if (x, y) == executor.grid.target:
            continue  # the physical exit opening reads "nothing" where the grid sees a wall
        executor.place(x, y, h, 1)
        got, want = executor.sensors(), proximity(executor.grid, x, y, h)
        for k in want:
            if math.isinf(want[k]):
                assert math.isinf(got[k]), (s, k, got)
            else:
                assert got[k] == pytest.approx(want[k], abs=1e-6), (s, k, got)


@pytest.mark.parametrize("heading", range(4))
def test_heading_yaw_round_trip(heading):
    for dyaw in (-0.6, 0.0, 0.6, 2 * math.pi):
        assert yaw_heading(heading_yaw(heading) + dyaw) == heading
