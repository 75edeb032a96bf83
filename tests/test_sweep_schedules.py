"""Sweeps over advice schedules: whole schedules as axis values, or one field of a ramp."""

from dronecoach.experiment.config import RampSchedule
from dronecoach.sweep.spec import cell_label, parse_sweep

BASE = {
    "scenarios": ["open"],
    "agents": 2,
    "episodes": 4,
    "conditions": [
        {"name": "autonomous"},
        {"name": "early", "policy_shaping": {"start": 0.3, "end": 0.0}},
    ],
}


def test_whole_schedules_are_axis_values_with_readable_labels():
    plan = parse_sweep(
        {
            "seeds": 1,
            "base": BASE,
            "axes": {
                "policy_shaping": [0.15, {"start": 0.3, "end": 0.0}],
                "reward_shaping": [0.0, [{"episodes": [2, 3], "value": 0.2}]],
            },
        }
    )
    conds = [r.condition for r in plan.runs]
    assert conds[2].policy_shaping == RampSchedule(start=0.3, end=0.0)
    assert conds[1].reward_shaping[0].value == 0.2
    labels = [cell_label(r.cell) for r in plan.runs]
    assert labels[1]["reward_shaping"] == "0.2@2-3" and labels[2]["policy_shaping"] == "0.3→0"
    assert len({r.key for r in plan.runs}) == 4


def test_one_ramp_field_varies_and_constants_become_flat_ramps():
    plan = parse_sweep(
        {
            "seeds": 1,
            "base": BASE,
            "axes": {
                "condition": ["early"],
                "policy_shaping.end": [0.0, 0.1],
                "reward_shaping.start": [0.2],
            },
        }
    )
    ps = [r.condition.policy_shaping for r in plan.runs]
    assert ps == [RampSchedule(start=0.3, end=0.0), RampSchedule(start=0.3, end=0.1)]
    assert plan.runs[0].condition.reward_shaping == RampSchedule(start=0.2, end=0.0)


def test_a_bad_schedule_axis_names_the_value():
    import pytest

    from dronecoach.sweep.spec import SweepError

    with pytest.raises(SweepError, match=r"policy_shaping\.start = 1\.5"):
        parse_sweep(
            {
                "seeds": 1,
                "base": BASE,
                "axes": {"condition": ["early"], "policy_shaping.start": [0.1, 1.5]},
            }
        )
    with pytest.raises(SweepError, match="one field of its ramp"):
        parse_sweep({"seeds": 1, "base": BASE, "axes": {"policy_shaping.peak": [0.1]}})
