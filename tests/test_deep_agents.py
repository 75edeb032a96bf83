"""The deep agents: Double DQN and SAC learn to fly out of a tiny map (not timed); seeded runs
repeat; the default start-up and `--help` do not import the framework (the deep experiment
through `dronecoach run`: test_deep_cli.py)."""

import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dronecoach.core.grid import GridMap  # noqa: E402
from dronecoach.core.transitions import build_table  # noqa: E402
from dronecoach.deep import dqn  # noqa: E402
from dronecoach.envs.uav_flight import UAVFlightEnv  # noqa: E402

TINY = GridMap.from_text("..T\n...\nS..", name="tiny")


def tiny_env():
    return UAVFlightEnv(table=build_table(TINY), time_limit=10.0)


def test_dqn_learns_to_reach_the_exit_of_a_tiny_map():
    cfg = dqn.Config(total_steps=3000, learning_starts=500, seed=0)
    torch.manual_seed(cfg.seed)  # the network train starts from, whatever ran before
    before = dqn.evaluate(tiny_env(), dqn.greedy_policy(dqn.QNetwork(14, 9, cfg.hidden)), 5)
    res = dqn.train(tiny_env(), cfg, eval_env=tiny_env(), eval_every=500, eval_episodes=5)
    best = max(ev["success"] for ev in res.evaluations)
    assert before["success"] == 0.0
    assert best >= 0.8, res.evaluations
    late = [e["reached"] for e in res.episodes[-20:]]
    early = [e["reached"] for e in res.episodes[:20]]
    assert np.mean(late) > np.mean(early)


def test_seeded_dqn_runs_repeat_exactly():
    def run():
        cfg = dqn.Config(total_steps=400, learning_starts=100, batch_size=32, seed=3)
        res = dqn.train(tiny_env(), cfg)
        return [p.detach().numpy().copy() for p in res.q.parameters()], res.episodes

    (w1, e1), (w2, e2) = run(), run()
    assert e1 == e2
    assert all(np.array_equal(a, b) for a, b in zip(w1, w2, strict=True))


def test_keep_best_returns_the_best_evaluations_network_and_tests_it_on_other_seeds():
    cfg = dqn.Config(total_steps=1200, learning_starts=200, batch_size=32, seed=1, tau=0.05,
                     target_network_frequency=4, end_learning_rate=1e-4, max_grad_norm=10.0)  # fmt: skip
    res = dqn.train(tiny_env(), cfg, eval_env=tiny_env(), eval_every=300, eval_episodes=3,
                    keep_best=True, test_episodes=3)  # fmt: skip
    curve = [ev["success"] for ev in res.evaluations]
    best = max(curve)
    assert res.best_at == 300 * (len(curve) - curve[::-1].index(best))  # the latest best
    again = dqn.evaluate(tiny_env(), dqn.greedy_policy(res.q), 3)  # seeds 10000-10002
    assert again["success"] == best
    tested = dqn.evaluate(tiny_env(), dqn.greedy_policy(res.q), 3, seed=dqn.TEST_SEED)
    assert res.test == tested


def test_config_refuses_a_target_step_outside_0_1():
    with pytest.raises(ValueError, match="tau"):
        dqn.Config(tau=0.0)


def test_sac_trains_on_continuous_commands_and_repeats():
    from dronecoach.deep import sac

    def run():
        env = UAVFlightEnv(table=build_table(TINY), time_limit=10.0, action_mode="continuous")
        cfg = sac.Config(total_steps=300, learning_starts=100, batch_size=32, seed=1)
        res = sac.train(env, cfg, eval_env=env, eval_every=300, eval_episodes=1)
        return [p.detach().numpy().copy() for p in res.q.parameters()], res

    (w1, r1), (w2, _r2) = run(), run()
    assert r1.env_steps == 300 and len(r1.evaluations) == 1
    assert all(np.array_equal(a, b) for a, b in zip(w1, w2, strict=True))


def test_sac_learns_to_reach_the_exit_of_a_tiny_map():
    from dronecoach.deep import sac

    def env():
        return UAVFlightEnv(table=build_table(TINY), time_limit=10.0, action_mode="continuous")

    cfg = sac.Config(total_steps=6000, learning_starts=500, seed=0)
    res = sac.train(env(), cfg, eval_env=env(), eval_every=1000, eval_episodes=5)
    assert res.evaluations[0]["success"] == 0.0  # 1,000 steps: not yet (probe: 0 until 4,000)
    assert max(ev["success"] for ev in res.evaluations) >= 0.8, res.evaluations
    late = [e["reached"] for e in res.episodes[-20:]]
    early = [e["reached"] for e in res.episodes[:20]]
    assert np.mean(late) > np.mean(early)


def test_import_and_help_do_not_import_the_framework():
    code = """
import contextlib, io, sys
import dronecoach, dronecoach.deep, dronecoach.deep.advice, dronecoach.deep.config
from dronecoach.cli import main
for argv in (["--help"], ["run", "--help"]):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
        main(argv)
print("torch" in sys.modules, "jax" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
