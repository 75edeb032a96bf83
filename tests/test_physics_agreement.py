"""The physics backend flies every (state, action) to the table's cell, heading and outcome.

Full table, both scenarios, at the start altitude (1.5 m): about 6700 flights, some 20 s of
CPU. Up/down at the altitude limits (0.5 m and 2.5 m) are checked on a seeded subset; the
full sweep at every altitude is `benchmarks/bench_physics.py --sweep`.
"""

import math

import pytest

from dronecoach.core.actions import Action, Heading
from dronecoach.core.grid import load_scenario
from dronecoach.core.transitions import build_table
from dronecoach.physics import executor as executor_mod
from dronecoach.physics.agreement import all_pairs, measure, sample_pairs
from dronecoach.physics.executor import ActionFlyer

MIN_RATE = 0.99  # the floor; docs/physics.md lists every mismatch (none so far)


@pytest.fixture(scope="module", params=["open", "pillars"])
def table(request):
    return build_table(load_scenario(request.param))


def test_full_table_agrees_at_start_altitude(table):
    result = measure(table, all_pairs(table), level=1)
    report = "\n".join(str(m) for m in result.mismatches)
    assert result.checked == (table.n_states - 4) * 9
    assert result.rate >= MIN_RATE, report
    assert not result.mismatches, f"{len(result.mismatches)} mismatches:\n{report}"
    assert result.unsettled == 0


@pytest.mark.parametrize("level", [0, 2])
def test_seeded_subset_agrees_at_altitude_limits(table, level):
    pairs = sample_pairs(table, 300, seed=level)
    pairs += [(s, a) for s in range(0, 40, 4) for a in (Action.UP, Action.DOWN)]
    result = measure(table, pairs, level=level)
    assert not result.mismatches, "\n".join(str(m) for m in result.mismatches)


def test_altitude_limit_is_not_executed():
    ex = ActionFlyer(load_scenario("open"))
    ex.place(3, 3, Heading.E, 2)
    flight = ex.execute(Action.UP)
    assert flight.level == 2 and not flight.collided
    assert ex.pose()["position"][2] == pytest.approx(2.5, abs=0.05)
    flight = ex.execute(Action.DOWN)
    assert flight.level == 1 and ex.pose()["position"][2] == pytest.approx(1.5, abs=0.05)


def test_blocked_move_is_not_flown():
    ex = ActionFlyer(load_scenario("pillars"))
    ex.place(4, 4, Heading.N, 1)  # pillar (4, 5) straight ahead
    before = ex.pose()
    flight = ex.execute(Action.FORWARD)
    assert flight.blocked and flight.collided and flight.sim_steps == 0
    assert ex.pose() == before


@pytest.mark.parametrize(
    ("cell", "heading", "obstacle"),
    [((0, 9), Heading.N, "wall_north"), ((4, 4), Heading.N, "pillar_4_5")],
)
def test_real_contact_counts_as_collision_and_returns_to_cell(monkeypatch, cell, heading, obstacle):
    # With the sensors' veto switched off the drone flies into the obstacle.
    monkeypatch.setattr(executor_mod, "BLOCK_DISTANCE", -1.0)
    ex = ActionFlyer(load_scenario("pillars"))
    ex.place(*cell, heading, 1)
    flight = ex.execute(Action.FORWARD)
    assert flight.contact and flight.collided and not flight.blocked
    assert flight.sim_steps > 0
    assert any(name.startswith(obstacle) for name in ex.last_contact)
    assert (flight.cell, flight.heading) == (cell, heading)
    x, y, _ = ex.pose()["position"]
    assert (x, y) == pytest.approx((cell[0] + 0.5, cell[1] + 0.5))
    assert math.hypot(*ex.pose()["velocity"]) == 0.0
