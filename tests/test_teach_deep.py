"""`dronecoach teach --agent dqn --backend flight`: a person advises a Double-DQN agent flying
UAVFlight-v0, on the same session, server and page as the tabular learner; end to end in
real headless Chromium (Debian's /usr/bin/chromium, driven by Playwright)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

pytest.importorskip("torch")

from dronecoach.cli import main
from dronecoach.deep.learner import MODEL_FILE, DeepLearner
from dronecoach.errors import UserError
from dronecoach.teach.session import check_agent, open_session

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def wait_for(pred, timeout=20.0):
    t0 = time.monotonic()
    while not (out := pred()):
        assert time.monotonic() - t0 < timeout
        time.sleep(0.02)
    return out


def test_a_person_advises_the_deep_agent_in_a_session(tmp_path):
    session = open_session("open", "flight", tmp_path, "en", seed=3, agent="dqn")
    assert isinstance(session.learner, DeepLearner) and session.physics
    session.start()
    try:
        start = session.snapshot()
        assert len(start["q"]) == 9 and start["position"] == pytest.approx([0.5, 0.5], abs=0.05)
        for _ in range(3):
            session.advise("forward", "button")  # north, 0.2 m per 0.2 s command
        session.control("step")
        wait_for(lambda: session.snapshot()["step"] == 1)
        session.advise("perfect", "key")  # the evaluation of the step just flown
        for _ in range(2):
            session.control("step")
        s = wait_for(lambda: (s := session.snapshot())["step"] == 3 and s)
        assert s["last_action"] == "forward" and s["heading"] == "N"
        assert 0.8 < s["position"][1] < 1.3 and abs(s["position"][0] - 0.5) < 0.1
        applied = sorted((e["step"], e["command"], e["status"]) for e in s["advice"])
        assert applied == [
            (0, "forward", "applied"),
            (0, "perfect", "applied"),
            (1, "forward", "applied"),
            (2, "forward", "applied"),
        ]
        # Steps 0 and 1 were learnt from; step 2 waits for its evaluation window to close.
        assert session.learner.agent.steps == 2
        session.control("reset")  # end the episode: it is saved with the network
        wait_for(lambda: session.snapshot()["episode"] == 1)
    finally:
        session.close()
        session.save()
    assert (session.folder / MODEL_FILE).exists() and (session.folder / "episodes.csv").exists()
    assert not (session.folder / "q.npz").exists()
    meta = (session.folder / "session.json").read_text()
    assert '"agent": "dqn"' in meta and '"n_step": 3' in meta


def test_own_action_uses_the_rows_exploration_slots(tmp_path):
    session = open_session("open", "flight", tmp_path, "en", seed=0, agent="dqn")
    lrn = session.learner
    lrn.begin_episode()
    row = np.full(14, 0.99)
    row[0] = 0.0  # explore (epsilon is 1 at step 0) ...
    row[1] = 0.5  # ... the middle one of the nine commands
    assert lrn.own_action(row) == 4
    row[0] = 1.0  # never below epsilon: greedy on the network
    assert lrn.own_action(row) == int(np.argmax(lrn.q_row()))


@pytest.mark.parametrize(
    ("agent", "backend", "message"),
    [
        ("dqn", "grid", "--agent dqn learns on --backend flight, not grid"),
        ("qlearning", "flight", "pass --agent dqn"),
        ("sac", "flight", "unknown --agent"),
    ],
)
def test_agent_and_backend_that_do_not_fit_are_refused(agent, backend, message):
    with pytest.raises(UserError, match=message):
        check_agent(agent, backend)


def test_cli_refuses_a_tabular_backend_for_dqn_before_anything_starts(tmp_path, capsys):
    out = tmp_path / "sessions"
    code = main(["teach", "--agent", "dqn", "--backend", "physics", "--out", str(out)])
    assert code != 0 and "learns on --backend flight" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed")
def test_buttons_and_keys_advise_the_flying_dqn_in_chromium(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    from teach_helpers import TOKEN, serve

    from dronecoach.speech.dictionary import load_dictionary
    from dronecoach.teach.listen import Listener
    from dronecoach.teach.server import allowed_hosts, create_app

    auth = {"X-Dronecoach-Token": TOKEN}
    session = open_session("pillars", "flight", tmp_path / "sessions", "en", seed=0, agent="dqn")
    d = load_dictionary()

    def app(port):
        return create_app(
            session, Listener(d), d, "en", TOKEN, allowed_hosts("127.0.0.1", port),
            tmp_path / "recordings", takes=1,
        )  # fmt: skip

    def state(base):
        return httpx.get(f"{base}/api/state", headers=auth).json()

    session.start()
    with serve(app) as port, sync_api.sync_playwright() as p:
        base = f"http://127.0.0.1:{port}"
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1000, "height": 1010})
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(f"{base}/?token={TOKEN}")
            sync_api.expect(page.locator("#connection")).to_have_text("live", timeout=5000)
            page.click("button[data-command=forward]")
            wait_for(lambda: state(base)["waiting"]["actions"] == ["forward"])
            page.click("#step")
            s = wait_for(lambda: (s := state(base))["step"] == 1 and s)
            assert s["last_action"] == "forward" and s["position"][1] > 0.6  # flown north
            page.keyboard.press("4")  # "perfect" for the step just flown
            wait_for(lambda: state(base)["waiting"]["evaluation"] == "perfect")
            page.keyboard.press("n")  # one step
            s = wait_for(lambda: (s := state(base))["step"] == 2 and s)
            applied = sorted(
                (e["source"], e["command"], e["status"], e["step"]) for e in s["advice"]
            )
            assert applied == [
                ("button", "forward", "applied", 0),
                ("key", "perfect", "applied", 0),
            ]
            sync_api.expect(page.locator("#s-step")).to_have_text("2")
            # Run on fast until an episode ends (the drone crashes or the time runs out).
            httpx.post(f"{base}/api/control", json={"speed": 1000}, headers=auth)
            page.keyboard.press(" ")
            wait_for(lambda: state(base)["episode"] >= 1, timeout=60)
            # Space toggles what the page shows: press it once the page knows it runs (its
            # state can lag the server's, and a stale "paused" would make it resume again).
            sync_api.expect(page.locator("#pause")).to_contain_text("Pause")
            page.keyboard.press(" ")
            wait_for(lambda: state(base)["paused"])
            sync_api.expect(page.locator("#pause")).to_contain_text("Resume")
            assert len(state(base)["curve"]) >= 1 and not errors
        finally:
            browser.close()
    session.close()
