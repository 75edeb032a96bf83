"""The stochastic world: noise frequencies, one table for env and kernel, reproducibility, a
transition file read by the grid, and schedules that deliver their advice rate."""

import numpy as np
import pytest

from dronecoach.core import draws
from dronecoach.core.transition_file import save_distribution
from dronecoach.core.transitions import with_noise
from dronecoach.envs.uav_grid import UAVGridEnv
from dronecoach.experiment.config import parse_config
from dronecoach.experiment.protocol import run_experiment
from dronecoach.learning import kernel as engine
from dronecoach.learning.qlearning import QLearningConfig, run_episode
from dronecoach.learning.schedule import advice_rate
from dronecoach.learning.trainer import Trainer

SLIP, STALL, OVERSHOOT = 0.2, 0.1, 0.15


def within_binomial(count: int, n: int, p: float, z: float = 4.5) -> bool:
    return abs(count - n * p) <= z * np.sqrt(n * p * (1 - p)) + 1


def test_noise_frequencies_match_their_probabilities(open_table):
    """From (4, 4) facing north, 'forward' ends north (intended), west/east (slip), in place
    (stall) or two cells north (overshoot) as often as the probabilities say."""
    table = with_noise(open_table, SLIP, STALL, OVERSHOOT)
    env = UAVGridEnv(table=table)
    env.reset(seed=11)
    s = table.state_index(4, 4, 0)
    ends = {(4, 5): 0, (3, 4): 0, (5, 4): 0, (4, 4): 0, (4, 6): 0}
    n = 20000
    for _ in range(n):
        env.state = s
        env.step(4)
        x, y, _ = table.pose(env.state)
        ends[(x, y)] += 1
    expected = {
        (4, 5): 1 - SLIP - STALL - OVERSHOOT,
        (3, 4): SLIP / 2,
        (5, 4): SLIP / 2,
        (4, 4): STALL,
        (4, 6): OVERSHOOT,
    }
    for cell, p in expected.items():
        assert within_binomial(ends[cell], n, p), (cell, ends[cell], n * p)


def test_noise_rules_at_walls_and_turns(open_table):
    table = with_noise(open_table, SLIP, STALL, OVERSHOOT)
    start = table.start_state  # (0, 0) facing north
    probs = table.probs[start]
    # Forward: slip west hits the wall (collision), slip east is a move.
    forward = {
        (int(n), int(o)): p
        for n, o, p in zip(
            table.next_states[start, 4], table.outcomes[start, 4], probs[4], strict=True
        )
        if p
    }
    assert forward[(start, 0)] == pytest.approx(SLIP / 2)
    assert sum(forward.values()) == pytest.approx(1.0)
    # Turns and stop are exact; terminal rows stay put.
    for a in (6, 7, 8):
        assert probs[a, 0] == 1.0
    terminal = int(np.flatnonzero(table.terminal)[0])
    assert (table.next_states[terminal] == terminal).all() and (
        table.probs[terminal, :, 0] == 1
    ).all()
    assert with_noise(open_table) is open_table


@pytest.mark.parametrize("schedule", [0.3, {"start": 0.6, "end": 0.0, "steps": 300}])
def test_kernel_and_reference_loop_agree_step_by_step_on_a_stochastic_world(open_table, schedule):
    from dronecoach.channels import DirectChannel
    from dronecoach.experiment.config import RampSchedule

    table = with_noise(open_table, SLIP, STALL, OVERSHOOT)
    trainer_q = engine.run_agent(open_table, np.random.default_rng(5), 20, 500, QLearningConfig()).q
    trainer = Trainer(trainer_q)
    sched = RampSchedule(**schedule) if isinstance(schedule, dict) else schedule
    rate = advice_rate(sched, 6)
    seq = np.random.SeedSequence(3, spawn_key=(1, 2, 3))
    cfg = QLearningConfig()
    fast = engine.run_agent(
        table,
        np.random.default_rng(seq),
        6,
        400,
        cfg,
        trainer,
        DirectChannel().table(),
        rate,
        rate,
        world_rng=draws.world_rng(seq),
    )
    env = UAVGridEnv(table=table, max_steps=400)
    env.reset(seed=draws.world_seed(seq))
    rng = np.random.default_rng(seq)
    q = np.zeros((table.n_states, table.n_actions))
    slow, steps = [], 0
    for e in range(6):
        stats = run_episode(
            env,
            q,
            rng,
            400,
            cfg,
            trainer,
            DirectChannel(),
            rate,
            rate,
            episode=e,
            steps_before=steps,
        )
        steps += stats.steps
        slow.append(stats)
    np.testing.assert_array_equal(fast.q, q)
    for a, b in zip(fast.episodes, slow, strict=True):
        assert (
            a.env_return,
            a.steps,
            a.collisions,
            a.action_advice_intended,
            a.reward_advice_intended,
        ) == (
            b.env_return,
            b.steps,
            b.collisions,
            b.action_advice_intended,
            b.reward_advice_intended,
        )
    assert sum(e.collisions for e in slow) > 0


TINY = {
    "name": "w",
    "seed": 4,
    "scenarios": ["open"],
    "agents": 3,
    "episodes": 4,
    "conditions": [{"name": "autonomous"}, {"name": "ps", "policy_shaping": 0.3}],
}


def fingerprint(result):
    return [(a.condition, a.agent, a.q.tobytes()) for a in result.agents]


def test_stochastic_runs_are_reproducible_and_differ_from_the_exact_world():
    noisy = parse_config({**TINY, "world": {"slip": 0.1, "stall": 0.05}})
    a, b = run_experiment(noisy), run_experiment(noisy)
    assert fingerprint(a) == fingerprint(b)
    assert fingerprint(a) != fingerprint(run_experiment(parse_config(TINY)))
    explicit_zero = parse_config({**TINY, "world": {"slip": 0.0}})
    assert fingerprint(run_experiment(explicit_zero)) == fingerprint(
        run_experiment(parse_config(TINY))
    )


def test_a_transition_file_drives_the_grid_like_the_noise_it_was_made_from(tmp_path, open_table):
    """A distribution written as a transition file and read back through `[world]
    transitions` gives the very runs of the noise model it holds."""
    noisy = with_noise(open_table, 0.1, 0.05, 0.05)
    save_distribution(
        tmp_path / "measured.npz",
        open_table,
        noisy.next_states,
        noisy.outcomes,
        noisy.probs,
        np.full(noisy.next_state.shape, 100),
        "test",
    )
    by_noise = run_experiment(
        parse_config({**TINY, "world": {"slip": 0.1, "stall": 0.05, "overshoot": 0.05}})
    )
    by_file = run_experiment(
        parse_config({**TINY, "world": {"transitions": "measured.npz"}}, base_dir=tmp_path)
    )
    assert fingerprint(by_noise) == fingerprint(by_file)


def test_bad_world_settings_are_clear_errors():
    from dronecoach.experiment.config import ConfigError

    with pytest.raises(ConfigError, match="must not exceed 1"):
        parse_config({**TINY, "world": {"slip": 0.6, "stall": 0.5}})
    with pytest.raises(ConfigError, match="not both"):
        parse_config({**TINY, "world": {"slip": 0.1, "transitions": "x.npz"}})


# --- schedules --------------------------------------------------------------------------


def advice_counts(schedule, episodes=10, agents=6, kind="policy_shaping"):
    cfg = parse_config(
        {
            "name": "s",
            "seed": 9,
            "scenarios": ["open"],
            "agents": agents,
            "episodes": episodes,
            "conditions": [{"name": "autonomous"}, {"name": "sched", kind: schedule}],
        }
    )
    result = run_experiment(cfg)
    return [a for a in result.agents if a.condition == "sched"]


def test_piecewise_schedule_delivers_its_rate_per_part():
    agents = advice_counts([{"episodes": [0, 3], "value": 0.5}, {"episodes": [6, 9], "value": 0.1}])
    for first, last, p in ((0, 3, 0.5), (4, 5, 0.0), (6, 9, 0.1)):
        n = sum(a.episodes[e].steps for a in agents for e in range(first, last + 1))
        k = sum(
            a.episodes[e].action_advice_intended for a in agents for e in range(first, last + 1)
        )
        assert within_binomial(k, n, p), (first, last, k, n)


@pytest.mark.parametrize(
    "schedule", [{"start": 0.6, "end": 0.0}, {"start": 0.0, "end": 0.8, "steps": 400}]
)
def test_ramp_schedules_deliver_the_scheduled_rate(schedule):
    """Advice given per episode against the ramp's expected count, step by step."""
    from dronecoach.experiment.config import RampSchedule

    agents = advice_counts(schedule, kind="reward_shaping")
    rate = advice_rate(RampSchedule(**schedule), 10)
    mean = var = 0.0
    count = 0
    for a in agents:
        t = 0
        for e, ep in enumerate(a.episodes):
            ps = np.array([rate.at(e, t + i) for i in range(ep.steps)])
            mean, var = mean + ps.sum(), var + (ps * (1 - ps)).sum()
            count += ep.reward_advice_intended
            t += ep.steps
    assert abs(count - mean) <= 4.5 * np.sqrt(var) + 1, (count, mean)
    assert count > 50
