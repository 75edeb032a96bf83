"""The HTTP API of `dronecoach teach`: what it applies, and every bad input it refuses."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("fastapi")
from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from teach_helpers import OUT_OF_DOMAIN, TOKEN, spoken, wav_bytes

from dronecoach.speech.dictionary import load_dictionary
from dronecoach.teach.listen import Listener
from dronecoach.teach.server import MAX_AUDIO_BYTES, allowed_hosts, create_app
from dronecoach.teach.session import open_session

PORT = 8765
BASE = f"http://127.0.0.1:{PORT}"
AUTH = {"X-Dronecoach-Token": TOKEN}


@pytest.fixture(scope="module")
def listener():
    return Listener(load_dictionary(), recognizer="pocketsphinx")


@pytest.fixture
def app(tmp_path, listener):
    session = open_session("pillars", "grid", tmp_path / "sessions", "en", seed=0)
    session.start()
    d = load_dictionary()
    asgi = create_app(
        session, listener, d, "en", TOKEN, allowed_hosts("127.0.0.1", PORT), tmp_path / "recordings"
    )
    with TestClient(asgi, base_url=BASE) as client:
        client.session_ = session
        client.record_dir = tmp_path / "recordings"
        yield client
    session.close()


def wait_step(client, n, timeout=5.0):
    t0 = time.monotonic()
    while client.get("/api/state", headers=AUTH).json()["step"] < n:
        assert time.monotonic() - t0 < timeout
        time.sleep(0.01)


def test_state_has_the_issue_fields_and_advice_is_applied(app):
    state = app.get("/api/state", headers=AUTH).json()
    for key in ("episode", "step", "x", "y", "heading", "return", "paused"):
        assert key in state
    assert state["arena"]["width"] == 10 and len(state["arena"]["pillars"]) == 11
    r = app.post("/api/advice", json={"command": "turn_left", "source": "button"}, headers=AUTH)
    assert r.status_code == 200 and r.json()["applied"] and r.json()["status"] == "queued"
    assert app.post("/api/control", json={"action": "step"}, headers=AUTH).status_code == 200
    wait_step(app, 1)
    state = app.get("/api/state", headers=AUTH).json()
    assert state["last_action"] == "turn_left" and state["heading"] == "W"
    assert state["advice"][-1]["status"] == "applied" and state["advice"][-1]["source"] == "button"


def test_two_clients_share_the_session_in_arrival_order(app):
    other = TestClient(app.app, base_url=BASE)
    for i, command in enumerate(["right", "forward", "left"]):
        (app if i % 2 == 0 else other).post("/api/advice", json={"command": command}, headers=AUTH)
    for n in (1, 2, 3):
        app.post("/api/control", json={"action": "step"}, headers=AUTH)
        wait_step(other, n)
    rows = [e for e in other.get("/api/state", headers=AUTH).json()["advice"] if e["command"]]
    assert [(e["command"], e["step"]) for e in rows] == [("right", 0), ("forward", 1), ("left", 2)]


@pytest.mark.parametrize(
    "headers, status, message",
    [
        ({}, 403, "token"),
        ({"X-Dronecoach-Token": "wrong"}, 403, "token"),
        ({**AUTH, "Origin": "http://evil.example"}, 403, "cross-origin"),
        ({**AUTH, "Origin": "http://localhost:9999"}, 403, "cross-origin"),
        ({**AUTH, "Host": "evil.example"}, 403, "host"),
        ({**AUTH, "Host": f"attacker.example:{PORT}"}, 403, "host"),
    ],
)
def test_state_changing_requests_need_token_origin_and_host(app, headers, status, message):
    for path, body in [("/api/advice", {"command": "up"}), ("/api/control", {"action": "resume"})]:
        r = app.post(path, json=body, headers=headers)
        assert r.status_code == status and message in r.json()["detail"]
    r = app.post("/api/speech", content=b"RIFF", headers={**headers, "Content-Type": "audio/wav"})
    assert r.status_code == status
    assert app.get("/api/state", headers={**headers}).status_code == status
    snap = app.session_.snapshot()
    assert snap["paused"] and snap["advice"] == []  # nothing reached the learner


def test_same_origin_and_scripts_are_accepted(app):
    for headers in (AUTH, {**AUTH, "Origin": BASE}, {**AUTH, "Origin": f"http://localhost:{PORT}"}):
        assert app.post("/api/advice", json={"command": "up"}, headers=headers).status_code == 200


@pytest.mark.parametrize(
    "body, content_type, status, message",
    [
        (b'{"command": "fly"}', "application/json", 400, "unknown command"),
        (b'{"command": 3}', "application/json", 400, "unknown command"),
        (b'{"command": "up", "source": "telepathy"}', "application/json", 400, "source"),
        (b"{nope", "application/json", 400, "not valid JSON"),
        (b'["up"]', "application/json", 400, "JSON object"),
        (b"command=up", "application/x-www-form-urlencoded", 415, "application/json"),
        (b'{"command": "' + b"x" * 5000 + b'"}', "application/json", 413, "over"),
    ],
)
def test_bad_advice_is_refused_with_a_message(app, body, content_type, status, message):
    r = app.post("/api/advice", content=body, headers={**AUTH, "Content-Type": content_type})
    assert r.status_code == status and message in r.json()["detail"]


@pytest.mark.parametrize(
    "body, status, message",
    [
        ({"action": "fly"}, 400, "unknown control"),
        ({"speed": 0}, 400, "speed"),
        ({"speed": "fast"}, 400, "speed"),
        ({"speed": True}, 400, "speed"),
        ({}, 400, "action"),
    ],
)
def test_bad_control_is_refused(app, body, status, message):
    r = app.post("/api/control", json=body, headers=AUTH)
    assert r.status_code == status and message in r.json()["detail"]


def speech(app, body, content_type="audio/wav", lang="en"):
    return app.post(
        f"/api/speech?lang={lang}", content=body, headers={**AUTH, "Content-Type": content_type}
    )


def test_spoken_command_becomes_advice(app):
    clip, _ = spoken("turn right", tail_seconds=0.3)
    r = speech(app, wav_bytes(clip))
    assert r.status_code == 200
    body = r.json()
    assert body["command"] == "turn_right" and body["applied"] and body["text"] == "turn right"
    assert body["confidence"] > 0.5
    row = app.session_.snapshot()["advice"][-1]
    assert (row["source"], row["command"], row["heard"]) == ("voice", "turn_right", "turn right")


def test_spanish_speech_with_lang_es(app):
    clip, _ = spoken("gira a la izquierda", "es", tail_seconds=0.3)
    r = speech(app, wav_bytes(clip), lang="es")
    assert r.status_code == 200 and r.json()["command"] == "turn_left"


def test_speech_resampled_from_48k_stereo(app):
    from scipy.signal import resample_poly

    clip, _ = spoken("go forward", tail_seconds=0.3)
    x = resample_poly(clip.astype(np.float64), 3, 1) / 32768
    r = speech(app, wav_bytes(np.stack([x, x], axis=1), rate=48000, subtype="FLOAT"))
    assert r.status_code == 200 and r.json()["command"] == "forward"


def test_silence_and_noise_give_no_advice(app):
    silence = speech(app, wav_bytes(np.zeros(16000, np.int16)))
    assert silence.status_code == 200 and silence.json()["command"] is None
    assert not silence.json()["applied"]
    hum = (3000 * np.sin(np.arange(16000) * 2 * np.pi * 50 / 16000)).astype(np.int16)
    hiss = (8000 * np.random.default_rng(0).standard_normal(24000)).astype(np.int16)
    for garbage in (hum, hiss):
        r = speech(app, wav_bytes(garbage))
        assert r.status_code == 200 and r.json()["command"] is None
    assert all(e["status"] == "rejected" for e in app.session_.snapshot()["advice"])


def test_out_of_domain_speech_is_rejected(app):
    clip, _ = spoken(OUT_OF_DOMAIN, tail_seconds=0.3)
    r = speech(app, wav_bytes(clip))
    assert r.status_code == 200
    assert r.json()["command"] is None and not r.json()["applied"]


@pytest.mark.parametrize(
    "make, content_type, status, message",
    [
        (lambda: b"", "audio/wav", 400, "empty"),
        (lambda: b"this is not audio at all" * 10, "audio/wav", 400, "not a WAV"),
        (lambda: wav_bytes(np.zeros(16000 * 11, np.int16)), "audio/wav", 400, "at most 10"),
        (lambda: wav_bytes(np.zeros(100, np.int16)), "audio/wav", 400, "at least"),
        (lambda: b"\0" * (MAX_AUDIO_BYTES + 1), "audio/wav", 413, "over"),
        (lambda: wav_bytes(np.zeros(16000, np.int16)), "text/plain", 415, "audio/wav"),
    ],
)
def test_bad_audio_is_refused_with_a_message(app, make, content_type, status, message):
    r = speech(app, make(), content_type)
    assert r.status_code == status and message in r.json()["detail"]


def test_bad_language_is_refused(app):
    r = speech(app, wav_bytes(np.zeros(16000, np.int16)), lang="xx")
    assert r.status_code == 400 and "unknown language" in r.json()["detail"]


def test_recording_saves_numbered_takes_and_never_a_request_path(app, tmp_path):
    clip, _ = spoken("stop", tail_seconds=0.2)
    for expected in ("en/stop/01.wav", "en/stop/02.wav"):
        r = app.post(
            "/api/record?lang=en&command=stop",
            content=wav_bytes(clip),
            headers={**AUTH, "Content-Type": "audio/wav"},
        )
        assert r.status_code == 200 and r.json()["saved"] == expected
    assert (app.record_dir / "en" / "stop" / "02.wav").is_file()
    for query in ("lang=../../x&command=stop", "lang=en&command=../../../etc", "lang=en&command="):
        r = app.post(
            f"/api/record?{query}",
            content=wav_bytes(clip),
            headers={**AUTH, "Content-Type": "audio/wav"},
        )
        assert r.status_code == 400
    found = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.wav"))
    assert found == ["recordings/en/stop/01.wav", "recordings/en/stop/02.wav"]
    counts = app.get("/api/dictionary", headers=AUTH).json()["recorded"]
    assert counts["en"] == {"stop": 2}


def test_static_files_come_from_a_fixed_table(app):
    assert app.get("/").status_code == 200
    assert "script-src 'self'" in app.get("/").headers["content-security-policy"]
    assert app.get("/static/app.js").status_code == 200
    for path in ("/static/..%2F..%2Fserver.py", "/static/index.html", "/static/../session.py"):
        assert app.get(path).status_code == 404


def test_websocket_pushes_state_and_refuses_strangers(app):
    ws_base = f"ws://127.0.0.1:{PORT}"
    with app.websocket_connect(f"{ws_base}/api/live?token={TOKEN}") as ws:
        first = ws.receive_json()
        app.post("/api/control", json={"action": "step"}, headers=AUTH)
        while (state := ws.receive_json())["step"] < 1:
            pass
        assert state["version"] > first["version"]
    strangers = [
        (f"{ws_base}/api/live", {}),
        (f"{ws_base}/api/live?token={TOKEN}", {"Origin": "http://evil.example"}),
        (f"ws://evil.example:{PORT}/api/live?token={TOKEN}", {}),
    ]
    for url, headers in strangers:
        with pytest.raises(WebSocketDisconnect), app.websocket_connect(url, headers=headers) as ws:
            ws.receive_json()


def test_a_recorded_clip_set_is_a_voice_channel_corpus(app, tmp_path):
    """Every command recorded once through the API: `[channel] corpus = DIR` builds from it."""
    from dronecoach.channels.voice import build_voice_channel
    from dronecoach.speech.config import VoiceChannelConfig
    from dronecoach.speech.dictionary import COMMANDS

    d = load_dictionary()
    for command in COMMANDS:
        clip, _ = spoken(d.phrases["en"][command][0], tail_seconds=0.2)
        r = app.post(
            f"/api/record?lang=en&command={command}",
            content=wav_bytes(clip),
            headers={**AUTH, "Content-Type": "audio/wav"},
        )
        assert r.status_code == 200
    cfg = VoiceChannelConfig(
        corpus=app.record_dir, language="en", cache_dir=tmp_path / "cache",
        recognizer="pocketsphinx",
    )  # fmt: skip
    channel = build_voice_channel(cfg, tmp_path)
    actions, evaluations = channel.table().confusion()
    assert actions.shape == (9, 10) and evaluations.shape == (4, 5)
    assert np.trace(actions) + np.trace(evaluations) >= 9  # most of the 13 clips understood
