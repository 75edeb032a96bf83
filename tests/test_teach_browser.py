"""End to end in real headless Chromium (Debian's /usr/bin/chromium, driven by Playwright):
buttons, keys and the microphone (Chromium's fake capture device playing a WAV) reach the
learner; the recording tab writes a clip set that loads as a corpus.

Set DRONECOACH_UPDATE_SCREENSHOT=1 to refresh docs/teach.png from the page test.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import httpx
import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
if not Path(CHROMIUM).exists():
    pytest.skip(
        "Debian's chromium is not installed (apt-get install chromium)", allow_module_level=True
    )
sync_api = pytest.importorskip("playwright.sync_api")

from teach_helpers import OUT_OF_DOMAIN, TOKEN, serve, spoken, write_clip  # noqa: E402

from dronecoach.speech.corpus import load_clip_set  # noqa: E402
from dronecoach.speech.dictionary import load_dictionary  # noqa: E402
from dronecoach.teach.listen import Listener  # noqa: E402
from dronecoach.teach.server import allowed_hosts, create_app  # noqa: E402
from dronecoach.teach.session import open_session  # noqa: E402

expect = sync_api.expect
AUTH = {"X-Dronecoach-Token": TOKEN}
DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def playwright():
    with sync_api.sync_playwright() as p:
        yield p


@pytest.fixture(scope="module")
def listener():
    lst = Listener(load_dictionary(), recognizer="pocketsphinx")
    lst.warm_up("en")
    return lst


@pytest.fixture
def server(tmp_path, listener):
    """A teaching session served on 127.0.0.1; yields (base URL, session, recordings folder)."""
    session = open_session("pillars", "grid", tmp_path / "sessions", "en", seed=0)
    record_dir = tmp_path / "recordings"
    d = load_dictionary()

    def app(port):
        return create_app(
            session, listener, d, "en", TOKEN, allowed_hosts("127.0.0.1", port), record_dir, takes=1
        )

    session.start()
    with serve(app) as port:
        yield f"http://127.0.0.1:{port}", session, record_dir
    session.close()


def open_page(playwright, base, clip: Path | None = None):
    args = ["--no-sandbox"]
    if clip is not None:
        args += [
            "--use-fake-ui-for-media-stream",
            "--use-fake-device-for-media-stream",
            f"--use-file-for-fake-audio-capture={clip}",
        ]
    browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=args)
    page = browser.new_page(viewport={"width": 1000, "height": 1010})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{base}/?token={TOKEN}")
    expect(page.locator("#connection")).to_have_text("live", timeout=5000)
    return browser, page, errors


def state(base):
    return httpx.get(f"{base}/api/state", headers=AUTH).json()


def wait_state(base, pred, timeout=5.0):
    t0 = time.monotonic()
    while not pred(s := state(base)):
        assert time.monotonic() - t0 < timeout, s
        time.sleep(0.02)
    return s


def test_buttons_and_keys_advise_the_drone(playwright, server):
    base, session, _ = server
    browser, page, errors = open_page(playwright, base)
    try:
        other = browser.new_page()  # a second tab on the same session
        other.goto(f"{base}/?token={TOKEN}")
        expect(other.locator("#connection")).to_have_text("live", timeout=5000)
        page.click("button[data-command=turn_right]")
        expect(other.locator("#log")).to_contain_text("button: turn right — queued")
        other.close()  # a closed tab: the session and the first tab go on
        wait_state(base, lambda s: s["waiting"]["actions"] == ["turn_right"])
        page.click("#step")
        s = wait_state(base, lambda s: s["step"] == 1)
        assert s["last_action"] == "turn_right" and s["heading"] == "E"
        page.keyboard.press("w")  # forward, for the next step
        page.keyboard.press("4")  # "perfect" for the step just taken
        wait_state(
            base, lambda s: s["waiting"] == {"actions": ["forward"], "evaluation": "perfect"}
        )
        page.keyboard.press("n")  # one step
        s = wait_state(base, lambda s: s["step"] == 2)
        assert s["last_action"] == "forward" and (s["x"], s["y"]) == (1, 0)
        applied = [(e["source"], e["command"], e["status"], e["step"]) for e in s["advice"]]
        assert applied == [  # in arrival order, each with the step it was applied to
            ("button", "turn_right", "applied", 0),
            ("key", "forward", "applied", 1),
            ("key", "perfect", "applied", 0),
        ]
        expect(page.locator("#s-step")).to_have_text("2")
        expect(page.locator("#log")).to_contain_text("key: forward — applied at episode 0 step 1")
        if os.environ.get("DRONECOACH_UPDATE_SCREENSHOT"):  # the page with its comparison
            from dronecoach.teach.report import baseline_curves, simulated_baseline

            session.baseline = baseline_curves(simulated_baseline("pillars", agents=20))
        # Run on (space resumes) until an episode ends, for the curve and the screenshot.
        httpx.post(f"{base}/api/control", json={"speed": 1000}, headers=AUTH)
        page.keyboard.press(" ")
        wait_state(base, lambda s: s["episode"] >= 3 and s["step"] > 12, timeout=20)
        # Space toggles what the page shows: press it once the page knows it runs (its state
        # can lag the server's, and a stale "paused" would make it resume again).
        expect(page.locator("#pause")).to_contain_text("Pause")
        page.keyboard.press(" ")
        s = wait_state(base, lambda s: s["paused"])
        expect(page.locator("#pause")).to_contain_text("Resume")
        shot = page.screenshot()
        if os.environ.get("DRONECOACH_UPDATE_SCREENSHOT"):
            (DOCS / "teach.png").write_bytes(shot)
        assert not errors
    finally:
        browser.close()


def speak(page, seconds: float) -> None:
    """Hold the talk key for `seconds` (the fake microphone restarts its file on each press)."""
    page.keyboard.down("t")
    time.sleep(seconds)
    page.keyboard.up("t")


def test_spoken_command_through_the_microphone(playwright, server, tmp_path):
    base, _, _ = server
    samples, speech_seconds = spoken("turn left")
    clip = write_clip(tmp_path / "turn-left.wav", samples)
    browser, page, errors = open_page(playwright, base, clip)
    try:
        speak(page, speech_seconds + 0.3)
        expect(page.locator("#heard")).to_contain_text("turn left", timeout=5000)
        s = wait_state(base, lambda s: s["advice"])
        row = s["advice"][-1]
        assert (row["source"], row["command"], row["heard"]) == ("voice", "turn_left", "turn left")
        assert row["status"] == "queued" and s["waiting"]["actions"] == ["turn_left"]
        httpx.post(f"{base}/api/control", json={"action": "step"}, headers=AUTH)
        s = wait_state(base, lambda s: s["step"] == 1)
        assert s["last_action"] == "turn_left" and s["heading"] == "W"
        assert not errors
    finally:
        browser.close()


def test_out_of_domain_speech_through_the_microphone_is_rejected(playwright, server, tmp_path):
    base, _, _ = server
    samples, speech_seconds = spoken(OUT_OF_DOMAIN)
    clip = write_clip(tmp_path / "ood.wav", samples)
    browser, page, _ = open_page(playwright, base, clip)
    try:
        speak(page, speech_seconds + 0.3)
        expect(page.locator("#heard")).to_contain_text("heard", timeout=5000)
        s = wait_state(base, lambda s: s["advice"])
        assert s["advice"][-1]["status"] == "rejected" and s["advice"][-1]["command"] is None
        expect(page.locator("#heard")).to_contain_text("rejected")
        assert s["waiting"] == {"actions": [], "evaluation": None}
    finally:
        browser.close()


@pytest.mark.slow  # four push-to-talk takes through the fake microphone: about 6-8 s
def test_recording_tab_writes_a_clip_set_that_loads_as_a_corpus(playwright, server, tmp_path):
    base, _, record_dir = server
    samples, speech_seconds = spoken("stop", tail_seconds=0.8)
    clip = write_clip(tmp_path / "stop.wav", samples)
    browser, page, errors = open_page(playwright, base, clip)
    try:
        page.click("#tab-record")
        expect(page.locator("#rec-takes")).to_have_value("1")  # the server's --takes
        page.fill("#rec-takes", "2")
        page.fill("#rec-commands", "stop, forward")
        page.click("#rec-start")
        prompts = []
        for i in range(4):
            expect(page.locator("#rec-prompt")).to_contain_text(f"{i + 1} of 4")
            prompts.append(page.inner_text("#rec-prompt"))
            speak(page, speech_seconds + 0.4)  # slack for a loaded machine's capture lag
            expect(page.locator("#rec-log li")).to_have_count(i + 1, timeout=5000)
        expect(page.locator("#rec-prompt")).to_contain_text("Done")
        assert "(forward)" in prompts[0] and "(stop)" in prompts[1]
        assert not errors
    finally:
        browser.close()
    clips = load_clip_set(record_dir, load_dictionary(), ["en"], on_error="error").clips
    assert sorted((c.command, c.path.name) for c in clips) == [
        ("forward", "01.wav"),
        ("forward", "02.wav"),
        ("stop", "01.wav"),
        ("stop", "02.wav"),
    ]
    assert all(0.3 < len(c.samples) / 16000 < speech_seconds + 1 for c in clips)
    heard = Listener(load_dictionary(), recognizer="pocketsphinx").hear(
        (record_dir / "en/stop/01.wav").read_bytes(), "en"
    )
    # What the microphone heard is what was saved: the recogniser's words, whatever its
    # confidence in a clip cut by the page's timing (accuracy is the voice protocol's to judge).
    assert heard["text"] == "stop"


def test_a_failed_learner_shows_on_the_page_and_advice_is_refused(playwright, server):
    base, session, _ = server

    def broken_learn():
        raise RuntimeError("simulated fault in the learner")

    session.learner.learn = broken_learn  # the next step's update fails
    browser, page, errors = open_page(playwright, base)
    try:
        expect(page.locator("#error")).to_be_hidden()
        page.click("#step")  # takes step 0; its update waits for the next tick
        page.click("#step")
        expect(page.locator("#error")).to_be_visible(timeout=5000)
        expect(page.locator("#error")).to_contain_text("The learner stopped")
        expect(page.locator("#error")).to_contain_text("simulated fault in the learner")
        page.click("button[data-command=turn_right]")
        expect(page.locator("#heard")).to_contain_text("error: the learner stopped")
        r = httpx.post(f"{base}/api/advice", json={"command": "left"}, headers=AUTH)
        assert r.status_code == 409 and "simulated fault" in r.json()["detail"]
        assert not errors
    finally:
        browser.close()


def test_a_session_that_takes_evaluations_shows_only_their_buttons(playwright, server):
    base, session, _ = server
    session.advice_taken = "evaluations"  # as `teach --advice evaluations` opens it
    browser, page, errors = open_page(playwright, base)
    try:
        expect(page.locator("#actions")).to_be_hidden()
        expect(page.locator("#evaluations")).to_be_visible()
        expect(page.locator("h2", has_text="Advise an action")).to_be_hidden()
        page.keyboard.press("w")  # an action's key still reaches the server, which refuses it
        expect(page.locator("#log")).to_contain_text("takes evaluations only")
        assert state(base)["waiting"]["actions"] == []
        assert not errors
    finally:
        browser.close()
