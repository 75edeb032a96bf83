"""The live learner: same Algorithm 1 as the reference loop, advice in arrival order, pacing,
and a saved session that stays readable."""

from __future__ import annotations

import json
import time
from dataclasses import fields

import numpy as np
import pytest

from dronecoach.channels import DirectChannel
from dronecoach.core import draws
from dronecoach.core.actions import ACTION_NAMES, EVALUATION_NAMES, Action, Evaluation
from dronecoach.core.rewards import ShapingRewards
from dronecoach.envs import make_env
from dronecoach.errors import UserError
from dronecoach.experiment.results import EPISODE_COLUMNS
from dronecoach.learning.qlearning import Learner, QLearningConfig, run_episode
from dronecoach.learning.trainer import Advice, load_q
from dronecoach.teach.session import HumanAdvisor, make_event, open_session


class ScriptedTrainer:
    """A trainer for the reference loop that says given advice at given steps."""

    def __init__(self, actions: dict[int, int], evaluations: dict[int, int]):
        self.actions, self.evaluations, self.t = actions, evaluations, 0

    def advise_action(self, s, u, policy_shaping, channel):
        a = self.actions.get(self.t)
        return (
            None
            if a is None
            else Advice(a, channel.deliver_action(a, u[draws.POLICY + draws.CHANNEL]))
        )

    def advise_evaluation(self, s, a, outcome, u, reward_shaping, channel):
        e, self.t = self.evaluations.get(self.t), self.t + 1
        return (
            None
            if e is None
            else Advice(e, channel.deliver_evaluation(e, u[draws.REWARD + draws.CHANNEL]))
        )


def assert_same_stats(a, b) -> None:
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert np.array_equal(x, y), f.name


@pytest.mark.parametrize("advised", [False, True])
def test_learner_is_the_reference_loop_step_by_step(advised):
    """Same draws, same advice at the same steps: the same Q-table and episode statistics."""
    actions = {0: Action.FORWARD, 3: Action.RIGHT, 4: Action.RIGHT, 9: Action.TURN_LEFT}
    evals = {1: Evaluation.PERFECT, 2: Evaluation.VERY_BAD, 7: Evaluation.WELL}
    if not advised:
        actions, evals = {}, {}
    config = QLearningConfig(epsilon=0.3)
    env = make_env("grid", "pillars", max_steps=60)
    q_ref = np.zeros((env.observation_space.n, env.action_space.n))
    ref = [
        run_episode(
            env,
            q_ref,
            rng,
            60,
            config,
            ScriptedTrainer(actions, evals),
            DirectChannel(),
            1.0,
            1.0,
            ShapingRewards(),
        )
        for rng in [np.random.default_rng(7)]
        for _ in range(3)
    ]

    advisor = HumanAdvisor()
    learner = Learner(
        make_env("grid", "pillars", max_steps=60),
        config,
        np.random.default_rng(7),
        advisor,
        DirectChannel(),
    )
    got, next_id = [], 1
    for _ in range(3):
        learner.begin_episode()
        while not learner.done:
            t = learner.t
            if t in actions:
                advisor.offer(make_event(next_id, ACTION_NAMES[actions[t]], "api"), False)
            learner.act()
            if t in evals:
                advisor.offer(make_event(next_id, EVALUATION_NAMES[evals[t]], "api"), True)
            learner.learn()
        got.append(learner.episode_stats())
    assert np.array_equal(learner.q, q_ref)
    for a, b in zip(got, ref, strict=True):
        assert_same_stats(a, b)
    if advised:
        assert ref[0].action_advice_delivered == len(actions) and ref[
            0
        ].reward_advice_delivered == len(evals)


def test_advisor_keeps_arrival_order_and_refuses_what_it_cannot_use():
    adv = HumanAdvisor()
    ev = [make_event(i, c, "button") for i, c in enumerate(["left", "right", "forward"], 1)]
    for e in ev:
        adv.offer(e, step_held=False)
    u = np.zeros(draws.N_DRAWS)
    got = [adv.advise_action(0, u, 1.0, DirectChannel()).delivered for _ in range(3)]
    assert got == [Action.LEFT, Action.RIGHT, Action.FORWARD]
    assert adv.advise_action(0, u, 1.0, DirectChannel()) is None
    early = make_event(9, "well", "key")
    adv.offer(early, step_held=False)
    assert early.status == "rejected" and "no step" in early.reason
    first, second = make_event(10, "bad", "key"), make_event(11, "perfect", "voice")
    adv.offer(first, True)
    adv.offer(second, True)
    assert first.status == "replaced"
    assert adv.advise_evaluation(0, 0, 0, u, 1.0, DirectChannel()).delivered == Evaluation.PERFECT
    for i in range(5):
        adv.offer(make_event(20 + i, "stop", "api"), False)
    assert [e.status for e in adv.actions] == ["queued"] * 4
    with pytest.raises(UserError, match="unknown command"):
        make_event(1, "fly", "api")


def wait_until(pred, timeout=5.0):
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise AssertionError("condition not reached in time")
        time.sleep(0.01)


@pytest.fixture
def session(tmp_path):
    s = open_session("pillars", "grid", tmp_path, "en", seed=3)
    s.start()
    yield s
    s.close()


def test_paused_session_steps_once_per_step_and_applies_advice_there(session):
    assert session.snapshot()["paused"] and session.snapshot()["step"] == 0
    time.sleep(0.1)
    assert session.snapshot()["step"] == 0  # paused: nothing moves
    session.advise("turn_right", "button")
    session.control("step")
    wait_until(lambda: session.snapshot()["step"] == 1)
    snap = session.snapshot()
    assert snap["last_action"] == "turn_right" and snap["heading"] == "E"
    assert snap["evaluating"]  # step 0 is held for the person's judgement
    received = snap["received_return"]
    session.advise("perfect", "key")  # replaces the reward of step 0 (a turn: -1)
    session.control("step")
    wait_until(lambda: session.snapshot()["step"] == 2)
    assert session.snapshot()["received_return"] == received + ShapingRewards().perfect
    log = [e for e in session.snapshot()["advice"] if e["status"] == "applied"]
    assert [(e["command"], e["step"]) for e in log] == [("turn_right", 0), ("perfect", 0)]


def test_speed_reset_and_saved_files(session, tmp_path):
    session.control("resume", speed=500)
    wait_until(lambda: session.snapshot()["step"] > 20)
    session.control("pause")
    time.sleep(0.05)
    paused_at = session.snapshot()["step"]
    time.sleep(0.1)
    assert session.snapshot()["step"] == paused_at
    session.control("reset")
    wait_until(lambda: session.snapshot()["episode"] == 1)
    assert session.snapshot()["step"] == 0
    with pytest.raises(UserError, match="speed"):
        session.control(speed=0)
    with pytest.raises(UserError, match="unknown control"):
        session.control("jump")
    session.advise("stop", "api")  # still waiting when the session ends
    session.close()
    folder = session.folder
    lines = (folder / "episodes.csv").read_text().splitlines()
    assert lines[0].split(",") == list(EPISODE_COLUMNS)
    assert len(lines) == 2 and lines[1].split(",")[6] == str(paused_at)
    q = load_q(folder / "q.npz", session.table)
    assert q.shape == (session.table.n_states, 9) and np.any(q != 0)
    log = [json.loads(x) for x in (folder / "advice.jsonl").read_text().splitlines()]
    assert log[-1]["command"] == "stop" and log[-1]["status"] == "dropped"
    assert json.loads((folder / "session.json").read_text())["scenario_label"] == "pillars"


def test_physics_session_shows_the_flown_position(tmp_path):
    s = open_session("open", "physics", tmp_path, "en", seed=1)
    s.start()
    try:
        s.advise("forward", "api")
        s.control("step")
        wait_until(lambda: s.snapshot()["step"] == 1, timeout=30)
        snap = s.snapshot()
        assert snap["physics"] and snap["last_action"] == "forward"
        x, y = snap["position"]
        assert (snap["x"], snap["y"]) == (0, 1)
        assert abs(y - 1.5) < 0.15 and (x, y) != (0.5, 1.5)  # measured, not the cell centre
    finally:
        s.close()


class BlockingEnv:
    """The grid env whose step waits for a signal: stands in for a long physics flight."""

    def __init__(self):
        import threading

        self.inner = make_env("grid", "open", max_steps=50)
        self.table, self.go, self.stepping = self.inner.table, threading.Event(), threading.Event()
        self.observation_space, self.action_space = (
            self.inner.observation_space,
            self.inner.action_space,
        )

    def reset(self, **kw):
        return self.inner.reset(**kw)

    def step(self, a):
        self.stepping.set()
        assert self.go.wait(5)
        return self.inner.step(a)


def test_page_and_advice_do_not_wait_for_a_step_in_flight(tmp_path):
    from dronecoach.teach.session import TeachSession

    env = BlockingEnv()
    s = TeachSession(env, tmp_path / "s", {"scenario_label": "open"})
    s.start()
    try:
        s.control("step")
        assert env.stepping.wait(5)  # the worker is inside env.step
        t0 = time.monotonic()
        assert s.snapshot()["step"] == 0
        event = s.advise("perfect", "voice")  # judges the step being flown
        assert time.monotonic() - t0 < 0.5 and event.status == "queued"
        env.go.set()
        s.control("step")
        wait_until(lambda: s.snapshot()["step"] == 2)
        assert (event.status, event.step) == ("applied", 0)
        assert s.snapshot()["received_return"] >= ShapingRewards().perfect - 1
    finally:
        env.go.set()
        s.close()
