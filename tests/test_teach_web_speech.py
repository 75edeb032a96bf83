"""The browser route (the paper's): a Web Speech hypothesis -> POST /api/hypothesis -> the
domain matcher -> advice. API checks with the test client; end to end in real headless
Chromium with a stubbed `SpeechRecognition` that emits a hypothesis."""

from __future__ import annotations

import shutil
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

pytest.importorskip("fastapi")
from starlette.testclient import TestClient
from teach_helpers import TOKEN, serve

from dronecoach.speech.dictionary import load_dictionary
from dronecoach.teach.listen import Listener
from dronecoach.teach.server import allowed_hosts, create_app
from dronecoach.teach.session import open_session

PORT = 8765
BASE = f"http://127.0.0.1:{PORT}"
AUTH = {"X-Dronecoach-Token": TOKEN}


@pytest.fixture
def app(tmp_path):
    session = open_session("pillars", "grid", tmp_path / "sessions", "en", seed=0)
    session.start()
    d = load_dictionary()
    asgi = create_app(
        session,
        Listener(d, recognizer="pocketsphinx"),
        d,
        "en",
        TOKEN,
        allowed_hosts("127.0.0.1", PORT),
        tmp_path / "rec",
    )
    with TestClient(asgi, base_url=BASE) as client:
        client.session_ = session
        yield client
    session.close()


@pytest.mark.parametrize(
    "text, lang, command",
    [("go left", "en", "left"), ("Turn right.", "en", "turn_right"), ("a la izquierda", "es", "left"),
     ("muy bien", "es", "well"), ("gira a la derecha", "es", "turn_right")],
)  # fmt: skip
def test_a_browser_hypothesis_becomes_advice(app, text, lang, command):
    r = app.post("/api/hypothesis", json={"text": text, "lang": lang}, headers=AUTH)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["command"] == command and body["route"] == "browser"
    assert body["applied"] or body["kind"] == "evaluation"  # nothing to evaluate before a step
    assert app.session_.snapshot()["advice"][-1]["heard"] == text


@pytest.mark.parametrize("text", ["what time is it", "open the door please", ""])
def test_out_of_domain_words_are_rejected_with_a_reason(app, text):
    r = app.post("/api/hypothesis", json={"text": text, "lang": "en"}, headers=AUTH)
    assert r.status_code == 200 and r.json()["command"] is None and r.json()["reason"]
    assert not [e for e in app.session_.snapshot()["advice"] if e["status"] != "rejected"]


@pytest.mark.parametrize(
    "headers, body, status, message",
    [
        ({}, {"text": "up"}, 403, "token"),
        ({**AUTH, "Origin": "http://evil.example"}, {"text": "up"}, 403, "cross-origin"),
        ({**AUTH, "Host": "evil.example"}, {"text": "up"}, 403, "host"),
        (AUTH, {"text": 3}, 400, "text"),
        (AUTH, {"text": "x" * 201}, 400, "text"),
        (AUTH, {"text": "up", "lang": "fr"}, 400, "language"),
    ],
)
def test_the_hypothesis_endpoint_checks_like_the_others(app, headers, body, status, message):
    r = app.post("/api/hypothesis", json=body, headers=headers)
    assert r.status_code == status and message in r.json()["detail"]
    assert app.session_.snapshot()["advice"] == []


CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
STUB = """
window.SpeechRecognition = class {
  start() {
    window.__started = (window.__started || 0) + 1;
    setTimeout(() => this.onresult({ results: [[{ transcript: window.__say, confidence: 0.9 }]] }), 50);
  }
};
"""


@contextmanager
def page_of_a_session(tmp_path, init_script: str):
    """(Chromium page on a live teach server, its session, the page's script errors), with
    `init_script` run before the page's own scripts."""
    sync_api = pytest.importorskip("playwright.sync_api")
    session = open_session("pillars", "grid", tmp_path / "sessions", "en", seed=0)
    d = load_dictionary()

    def build(port):
        hosts = allowed_hosts("127.0.0.1", port)
        return create_app(
            session, Listener(d, recognizer="pocketsphinx"), d, "en", TOKEN, hosts, tmp_path / "rec"
        )

    session.start()
    try:
        with serve(build) as port, sync_api.sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM, headless=True, args=["--no-sandbox"]
            )
            page = browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.add_init_script(init_script)
            page.goto(f"http://127.0.0.1:{port}/?token={TOKEN}")
            yield page, session, errors
            browser.close()
    finally:
        session.close()


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed")
def test_web_speech_route_in_chromium(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    say = STUB + "window.__say = 'turn left';"
    with page_of_a_session(tmp_path, say) as (page, session, errors):
        sync_api.expect(page.locator("#browser-speech")).to_be_visible(timeout=5000)
        sync_api.expect(page.locator("#bsr-note")).to_contain_text("browser vendor")
        page.click("#bsr")
        sync_api.expect(page.locator("#heard")).to_contain_text("turn left", timeout=5000)
        sync_api.expect(page.locator("#heard")).to_contain_text("→ turn left")
        page.evaluate("window.__say = 'open the door please'")
        page.keyboard.press("b")
        sync_api.expect(page.locator("#heard")).to_contain_text("rejected", timeout=5000)
        t0 = time.monotonic()
        while len(session.snapshot()["advice"]) < 2 and time.monotonic() - t0 < 5:
            time.sleep(0.02)
        advice = session.snapshot()["advice"]
        assert (advice[0]["command"], advice[0]["status"]) == ("turn_left", "queued")
        assert advice[1]["status"] == "rejected"
        assert errors == []


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed")
def test_without_speech_recognition_the_route_is_hidden(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    hide = "delete window.SpeechRecognition; delete window.webkitSpeechRecognition;"
    with page_of_a_session(tmp_path, hide) as (page, _, _errors):
        sync_api.expect(page.locator("#connection")).to_have_text("live", timeout=5000)
        assert page.locator("#browser-speech").is_hidden()
