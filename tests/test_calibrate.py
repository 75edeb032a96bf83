"""Wind levels and calibration: calm is today's backend, the calibrated distribution matches
fresh physics rollouts, and `dronecoach calibrate` writes a file the grid side can load."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from dronecoach.cli import main
from dronecoach.core.actions import Action, Outcome
from dronecoach.core.grid import GridMap
from dronecoach.core.transition_file import load_distribution, read_distribution
from dronecoach.core.transitions import build_table
from dronecoach.envs.uav_physics import UAVPhysicsEnv
from dronecoach.errors import UserError
from dronecoach.physics import WIND_LEVELS
from dronecoach.physics.agreement import all_pairs
from dronecoach.physics.calibrate import calibrate
from dronecoach.physics.disturbance import LEVEL_NAMES
from dronecoach.physics.executor import ALTITUDES

SMALL = GridMap.from_text("S..\n...\n..T\n", name="small")


@pytest.fixture(scope="module")
def small_table():
    return build_table(SMALL)


def test_cli_names_the_levels_of_the_disturbance_model():
    assert WIND_LEVELS == LEVEL_NAMES == ("calm", "breeze", "gusty")


def test_unknown_level_is_a_user_error():
    with pytest.raises(UserError, match="unknown wind level 'storm'; use one of calm, breeze"):
        UAVPhysicsEnv("open", wind="storm")


def test_calm_level_is_the_default_env_bit_for_bit():
    traces = []
    for env in (UAVPhysicsEnv("pillars"), UAVPhysicsEnv("pillars", wind="calm")):
        env.reset(seed=5)
        rng = np.random.default_rng(0)
        trace = [env.step(int(rng.integers(9)))[0] for _ in range(15)]
        traces.append((trace, env.flyer.data.qpos.tobytes()))
    assert traces[0] == traces[1]


def test_calm_calibration_reproduces_the_table_exactly(small_table, tmp_path):
    cal = calibrate(SMALL, "calm", rollouts=2, seed=0)
    assert cal.prob.shape == (small_table.n_states, small_table.n_actions, 1)
    assert np.array_equal(cal.next_state[:, :, 0], small_table.next_state)
    assert np.array_equal(cal.outcome[:, :, 0], small_table.outcome)
    assert (cal.prob == 1.0).all()
    live = ~small_table.terminal
    assert (cal.samples[live] == 2).all() and (cal.samples[~live] == 0).all()
    path = cal.save(tmp_path / "calm.npz")
    f = read_distribution(path, small_table)
    assert f.source == "physics:calm seed=0 rollouts=2"
    for got, want in zip(
        load_distribution(path, small_table), (cal.next_state, cal.outcome, cal.prob), strict=True
    ):
        assert np.array_equal(got, want)


def test_calibration_does_not_depend_on_chunking(small_table):
    pairs = all_pairs(small_table)[:40:7]
    a = calibrate(SMALL, "gusty", rollouts=4, seed=3, pairs=pairs, chunks_per_worker=1)
    b = calibrate(SMALL, "gusty", rollouts=4, seed=3, pairs=pairs, chunks_per_worker=6)
    for x, y in zip(
        (a.next_state, a.outcome, a.prob), (b.next_state, b.outcome, b.prob), strict=True
    ):
        assert np.array_equal(x, y)
    c = calibrate(SMALL, "gusty", rollouts=4, seed=4, pairs=pairs)
    assert not np.array_equal(a.prob, c.prob)


def test_gusty_env_is_seeded_and_leaves_the_table():
    def run(seed):
        env = UAVPhysicsEnv("open", wind="gusty")
        env.reset(seed=seed)
        rng = np.random.default_rng(1)
        steps, off_table = [], 0
        for _ in range(40):
            s, a = env.state, int(rng.integers(9))
            s2 = env.step(a)[0]
            off_table += s2 != env.table.next_state[s, a]
            steps.append(s2)
        return steps, off_table, env.flyer.data.qpos.tobytes()

    first, again = run(2), run(2)
    assert first == again
    assert first[1] > 0  # the wind moved the drone somewhere the deterministic table does not


def test_gusty_random_flight_never_loses_the_drone():
    """Contacts with walls and pillars are collisions a gust may cause; touching the floor
    means attitude control was lost (as without yaw-priority desaturation in a descent)."""
    env = UAVPhysicsEnv("pillars", wind="gusty")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    floor = 0
    for _ in range(250):
        env.flyer.last_contact = None
        _, _, terminated, _, info = env.step(int(rng.integers(9)))
        floor += "floor" in (env.flyer.last_contact or ())
        z = info["pose"]["position"][2]
        assert min(abs(z - a) for a in ALTITUDES) < 0.3
        if terminated:
            env.reset(seed=int(rng.integers(1000)))
    assert floor == 0


def _env_frequencies(state: int, action: int, rollouts: int, seed: int) -> Counter:
    """Fresh rollouts through UAVPhysicsEnv.step from the pair's state, placed as calibration
    does (where a settled action leaves the drone, at a random altitude level)."""
    env = UAVPhysicsEnv(table=build_table(SMALL), wind="gusty")
    env.reset(seed=seed)
    x, y, h = env.table.pose(state)
    counts: Counter = Counter()
    for _ in range(rollouts):
        altitude = int(env.np_random.integers(len(ALTITUDES)))
        env.flyer.place_settled(x, y, h, altitude, env.np_random)
        env.state = state
        s2, _, _, _, info = env.step(action)
        counts[(s2, int(Outcome[info["outcome"].upper()]))] += 1
    return counts


@pytest.mark.slow
def test_gusty_calibration_matches_fresh_physics_rollouts(small_table):
    """Total-variation distance <= 0.05 per pair between the calibrated distribution (seed 0)
    and the physics env's frequencies on other seeds. With 700 samples a side, two samples of
    one distribution with this spread differ by about 0.02-0.03 on average."""
    e = small_table.state_index(0, 1, 1)  # west edge, facing east
    pairs = [(e, int(Action.FORWARD)), (small_table.state_index(1, 1, 0), int(Action.TURN_LEFT))]
    n = 700
    cal = calibrate(SMALL, "gusty", rollouts=n, seed=0, pairs=pairs)
    for s, a in pairs:
        fresh = _env_frequencies(s, a, n, seed=12345 + s)
        calibrated = {
            (int(ns), int(oc)): p
            for ns, oc, p in zip(
                cal.next_state[s, a], cal.outcome[s, a], cal.prob[s, a], strict=True
            )
            if p > 0
        }
        keys = set(calibrated) | set(fresh)
        tv = 0.5 * sum(abs(calibrated.get(k, 0.0) - fresh[k] / n) for k in keys)
        assert tv <= 0.05, (s, a, tv, calibrated, fresh)
        assert len(keys) >= 3  # the move and the turn really are stochastic under gusts
    # A 1 m move in gusts: mostly the intended cell, sometimes a stall, overshoot or slip.
    row = {int(ns): p for ns, p in zip(cal.next_state[e, 4], cal.prob[e, 4], strict=True) if p}
    intended = small_table.state_index(1, 1, 1)
    assert 0.6 < row[intended] < 0.97
    assert row.get(e, 0) > 0  # stalled
    assert row.get(small_table.state_index(2, 1, 1), 0) > 0  # overshot
    assert (
        row.get(small_table.state_index(1, 0, 1), 0) + row.get(small_table.state_index(1, 2, 1), 0)
        > 0
    )  # slipped sideways


def test_calibrate_command_writes_a_loadable_file(tmp_path, capsys):
    map_file = tmp_path / "small.txt"
    map_file.write_text(SMALL.to_text())
    out = tmp_path / "cal.npz"
    argv = ["calibrate", "--wind", "calm", "--scenario", str(map_file), "--rollouts", "1"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    table = build_table(GridMap.load(map_file))
    next_state = load_distribution(out, table)[0]
    assert np.array_equal(next_state[:, :, 0], table.next_state)
    assert "wrote" in capsys.readouterr().out
    assert not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rollouts", "0"], "--rollouts must be >= 1"),
        (["--workers", "0"], "--workers must be >= 1"),
        (["--out", "cal.txt"], "--out must name a .npz file"),
        (["--out", "missing/cal.npz"], "folder missing does not exist"),
        (["--scenario", "nowhere"], "unknown scenario 'nowhere'"),
    ],
)
def test_calibrate_bad_input_is_one_clear_error(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    argv = ["calibrate", "--wind", "gusty", "--out", "cal.npz", *args]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_unknown_wind_level_is_refused_by_the_parser(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", "--wind", "storm", "--out", "x.npz"])
    assert exc.value.code == 2
    assert "invalid choice: 'storm'" in capsys.readouterr().err


def test_counts_become_rows_most_likely_first_padded_with_zero(small_table):
    from dronecoach.physics.calibrate import to_distribution

    s = small_table.start_state
    stay, ahead = s, int(small_table.next_state[s, Action.BACK])
    counts = {
        (s, int(Action.BACK)): Counter({(stay, 1): 1, (ahead, 2): 3}),
        (s, int(Action.STOP)): Counter({(stay, 1): 5}),
    }
    next_state, outcome, prob, samples = to_distribution(small_table, counts)
    assert prob.shape[2] == 2
    assert list(next_state[s, Action.BACK]) == [ahead, stay]
    assert list(outcome[s, Action.BACK]) == [2, 1]
    assert list(prob[s, Action.BACK]) == [0.75, 0.25]
    assert list(prob[s, Action.STOP]) == [1.0, 0.0] and next_state[s, Action.STOP, 1] == stay
    assert samples[s, Action.BACK] == 4 and samples[s, Action.UP] == 0
    # pairs without counts keep the table's entry
    assert next_state[s, Action.UP, 0] == small_table.next_state[s, Action.UP]


def test_calm_calibrated_file_as_world_gives_the_plain_grid_results(tmp_path):
    """End to end: `[world] transitions` = a calm calibration of the map runs the grid engine
    on the measured table, and calm physics measures the deterministic table, so every
    episode is the one the plain grid gives (which the physics backend also gives at calm)."""
    from dronecoach.experiment.config import parse_config
    from dronecoach.experiment.protocol import run_experiment

    map_file = tmp_path / "small.txt"
    map_file.write_text(SMALL.to_text())
    path = calibrate(GridMap.load(map_file), "calm", rollouts=1).save(tmp_path / "calm.npz")
    base = {"scenarios": [str(map_file)], "agents": 3, "episodes": 4, "max_steps": 60,
            "conditions": [{"name": "autonomous"}]}  # fmt: skip

    def episodes(config):
        result = run_experiment(parse_config(config))
        return [[(e.steps, e.env_return) for e in a.episodes] for a in result.agents]

    plain = episodes(base)
    assert episodes({**base, "world": {"transitions": str(path)}}) == plain
    # Gusty rows for the start state's actions (the rest stays measured-calm): a new world.
    table = build_table(GridMap.load(map_file))
    pairs = [(table.start_state, a) for a in range(table.n_actions)]
    gusty = calibrate(table.grid, "gusty", rollouts=20, pairs=pairs)
    assert gusty.prob[table.start_state, :, 0].min() < 1.0
    gusty_path = gusty.save(tmp_path / "gusty.npz")
    assert episodes({**base, "world": {"transitions": str(gusty_path)}}) != plain
