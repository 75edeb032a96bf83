"""The teach server under a script, a big file or a stalled client (issue 16's probes), all on
127.0.0.1 with bounded loads: concurrent saves while flying fast, a learner that fails, audio
refused from its header, malformed bodies (hypothesis), Host names of a wildcard bind,
recordings that hold no speech, the take cap and the body deadline."""

from __future__ import annotations

import io
import os
import socket
import threading
import time
import tracemalloc

import httpx
import numpy as np
import pytest

pytest.importorskip("fastapi")
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from starlette.testclient import TestClient
from teach_helpers import TOKEN, serve, spoken, wav_bytes

from dronecoach.speech.dictionary import load_dictionary
from dronecoach.teach.limits import MAX_JSON_DEPTH, HTTPError, WorkPool, parse_json, wav_header
from dronecoach.teach.listen import Listener
from dronecoach.teach.report import write_report
from dronecoach.teach.server import allowed_hosts, create_app, host_names, urls
from dronecoach.teach.session import ERROR_FILE, open_session

PORT = 8765
AUTH = {"X-Dronecoach-Token": TOKEN}
FUZZ_EXAMPLES = int(os.environ.get("DRONECOACH_FUZZ_EXAMPLES", "150"))


@pytest.fixture(scope="module")
def listener():
    return Listener(load_dictionary(), recognizer="pocketsphinx")


def make_app(session, listener, record_dir, port=PORT, **kw):
    hosts = kw.pop("hosts", None) or allowed_hosts("127.0.0.1", port)
    return create_app(session, listener, load_dictionary(), "en", TOKEN, hosts, record_dir, **kw)


@pytest.fixture
def client(tmp_path, listener):
    session = open_session("pillars", "grid", tmp_path / "sessions", "en", seed=0)
    session.start()
    app = make_app(session, listener, tmp_path / "recordings", max_takes=2)
    with TestClient(app, base_url=f"http://127.0.0.1:{PORT}") as c:
        c.session_, c.record_dir = session, tmp_path / "recordings"
        yield c
    session.close()


# -- saves while flying fast, and a learner that fails ---------------------------------------------
def test_concurrent_saves_while_flying_at_speed_1000(tmp_path, listener):
    """The issue's probe, shortened (3 clients x 4 s instead of 30 s): before the fix 7-16 of
    20 saves answered 500 and the learner died; now every save succeeds and it keeps flying."""
    session = open_session("pillars", "grid", tmp_path / "s", "en", seed=0, speed=1000)
    session.start()
    statuses: list[int] = []
    with serve(lambda port: make_app(session, listener, tmp_path / "r", port)) as port:
        base = f"http://127.0.0.1:{port}"
        httpx.post(f"{base}/api/control", json={"action": "resume"}, headers=AUTH)

        def hammer():
            with httpx.Client(base_url=base, headers=AUTH, timeout=30) as c:
                t0 = time.monotonic()
                while time.monotonic() - t0 < 4.0:
                    statuses.append(c.post("/api/save").status_code)

        first = session.snapshot()["episode"]
        threads = [threading.Thread(target=hammer) for _ in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        time.sleep(0.3)
        state = httpx.get(f"{base}/api/state", headers=AUTH).json()
        advice = httpx.post(f"{base}/api/advice", json={"command": "left"}, headers=AUTH)
    session.close()
    assert len(statuses) >= 3 and set(statuses) == {200}, statuses
    assert state["error"] is None and state["episode"] > first and not state["paused"]
    assert advice.status_code == 200
    assert not list(session.folder.glob("*.tmp")) and not list(session.folder.glob(".*tmp*"))
    rows = (session.folder / "episodes.csv").read_text().splitlines()
    assert len(rows) - 1 >= first


def test_a_failing_learner_stops_the_session_visibly(tmp_path, listener):
    session = open_session("pillars", "grid", tmp_path / "s", "en", seed=0, speed=1000)
    real_learn, calls = session.learner.learn, [0]

    def failing_learn():
        calls[0] += 1
        if calls[0] > 300:
            raise RuntimeError("simulated fault in the learner")
        return real_learn()

    session.learner.learn = failing_learn
    session.start()
    app = make_app(session, listener, tmp_path / "r")
    with TestClient(app, base_url=f"http://127.0.0.1:{PORT}") as c:
        c.post("/api/control", json={"action": "resume"}, headers=AUTH)
        t0 = time.monotonic()
        while (state := c.get("/api/state", headers=AUTH).json())["error"] is None:
            assert time.monotonic() - t0 < 20
            time.sleep(0.02)
        assert "simulated fault" in state["error"] and state["paused"]
        r = c.post("/api/advice", json={"command": "left"}, headers=AUTH)
        assert r.status_code == 409 and "learner stopped" in r.json()["detail"]
        assert "simulated fault" in r.json()["detail"]
        r = c.post("/api/control", json={"action": "resume"}, headers=AUTH)
        assert r.status_code == 409
        assert c.post("/api/save", headers=AUTH).status_code == 200
    session.close()
    episodes = state["episode"]
    assert episodes >= 1
    rows = (session.folder / "episodes.csv").read_text().splitlines()
    assert len(rows) == episodes + 1  # every complete episode up to the failure
    assert (session.folder / "q.npz").is_file()
    assert "simulated fault" in (session.folder / ERROR_FILE).read_text()
    report = write_report(session).read_text()
    assert "The learner stopped with an error" in report


# -- audio: the header decides, the pool bounds --------------------------------------------------
def fake_rate_wav(rate: int, seconds_of_bytes: int = 303_000) -> bytes:
    """A WAV whose header says `rate` Hz (mono 16-bit), with `seconds_of_bytes` bytes of data."""
    buf = io.BytesIO()
    import soundfile as sf

    sf.write(buf, np.zeros(1000, np.int16), 16000, subtype="PCM_16", format="WAV")
    data = bytearray(buf.getvalue())
    data[24:28] = rate.to_bytes(4, "little")
    data[28:32] = (rate * 2).to_bytes(4, "little")
    payload = (np.random.default_rng(0).integers(-3000, 3000, seconds_of_bytes // 2)).astype("<i2")
    data[40:44] = (payload.nbytes).to_bytes(4, "little")
    return bytes(data[:44]) + payload.tobytes()


def test_a_3_mhz_wav_is_refused_from_its_header_without_decoding(client):
    body = fake_rate_wav(3_000_017)
    assert 300_000 < len(body) < 310_000
    tracemalloc.start()
    r = client.post("/api/speech", content=body, headers={**AUTH, "Content-Type": "audio/wav"})
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert r.status_code == 400 and "3000017 Hz" in r.json()["detail"]
    assert "8000-48000" in r.json()["detail"]
    assert peak < 20 * len(body)  # the body and its copies, never a resampling filter (GBs)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: fake_rate_wav(4000), "4000 Hz"),
        (lambda: fake_rate_wav(96000), "96000 Hz"),
        (lambda: wav_bytes(np.zeros((16000, 3), np.int16)), "3 channels"),
        (lambda: wav_bytes(np.zeros(16000 * 11, np.int16), rate=16000), "at most 10"),
    ],
)
def test_audio_headers_out_of_bounds_are_refused(client, make, message):
    r = client.post("/api/speech", content=make(), headers={**AUTH, "Content-Type": "audio/wav"})
    assert r.status_code == 400 and message in r.json()["detail"]


def test_flac_sent_as_wav_is_refused(client):
    import soundfile as sf

    buf = io.BytesIO()
    sf.write(buf, np.zeros(16000, np.int16), 16000, format="FLAC")
    r = client.post(
        "/api/speech", content=buf.getvalue(), headers={**AUTH, "Content-Type": "audio/wav"}
    )
    assert r.status_code == 400 and "not a WAV" in r.json()["detail"]


def test_wav_header_reads_extensible_and_streamed_headers():
    import soundfile as sf

    buf = io.BytesIO()
    sf.write(buf, np.zeros((8000, 2), np.float32), 44100, subtype="FLOAT", format="WAV")
    info = wav_header(buf.getvalue(), 10.0)
    assert (info.rate, info.channels, info.bits) == (44100, 2, 32)
    streamed = bytearray(wav_bytes(np.zeros(16000, np.int16)))
    streamed[40:44] = b"\xff\xff\xff\xff"  # a streaming recorder's "unknown length"
    assert wav_header(bytes(streamed), 10.0).seconds == pytest.approx(1.0)


def test_the_pool_runs_at_most_two_and_answers_503_when_full():
    import asyncio

    pool = WorkPool(workers=2, queue=1)
    running, most, gate = [0], [0], threading.Event()

    def job():
        running[0] += 1
        most[0] = max(most[0], running[0])
        gate.wait(5)
        running[0] -= 1
        return 1

    async def main():
        tasks = [asyncio.ensure_future(pool.run(job)) for _ in range(3)]
        await asyncio.sleep(0.2)
        with pytest.raises(HTTPError) as refused:
            await pool.run(job)
        gate.set()
        return refused.value, await asyncio.gather(*tasks)

    refused, done = asyncio.run(main())
    pool.close()
    assert refused.status == 503 and refused.headers["Retry-After"] == "1"
    assert done == [1, 1, 1] and most[0] == 2


def test_a_full_pool_answers_503_with_retry_after(tmp_path, listener):
    session = open_session("pillars", "grid", tmp_path / "s", "en", seed=0)
    pool = WorkPool(workers=1, queue=0)
    pool.active = 1  # as if one recording were being decoded
    app = make_app(session, listener, tmp_path / "r", pool=pool)
    with TestClient(app, base_url=f"http://127.0.0.1:{PORT}") as c:
        r = c.post(
            "/api/speech",
            content=wav_bytes(np.zeros(16000, np.int16)),
            headers={**AUTH, "Content-Type": "audio/wav"},
        )
    session.close()
    assert r.status_code == 503 and r.headers["retry-after"] == "1"


# -- malformed bodies: 400 with a reason, never 5xx ---------------------------------------------
@pytest.mark.parametrize(
    "body, message",
    [
        (b"[" * 4000, "nested deeper"),
        (b'{"speed": 1' + b"0" * 400 + b"}", "out of range"),
        (b'{"speed": 1e400}', "out of range"),
        (b'{"speed": NaN}', "not a JSON number"),
        (b"\xff\xfe", "UTF-8"),
        (b'{"speed": ', "not valid JSON"),
    ],
)
def test_malformed_json_is_400_with_a_reason(client, body, message):
    r = client.post(
        "/api/control", content=body, headers={**AUTH, "Content-Type": "application/json"}
    )
    assert r.status_code == 400 and message in r.json()["detail"]


def test_json_depth_limit_allows_ordinary_nesting():
    assert parse_json(b'{"a": ' * (MAX_JSON_DEPTH - 1) + b"1" + b"}" * (MAX_JSON_DEPTH - 1))
    assert parse_json(b'{"text": "[[[[[[[[[[[[[[[[[[[[[["}')  # brackets inside strings


def wav_like(tag: int, channels: int, rate: int, bits: int, n: int) -> bytes:
    """A RIFF/WAVE body with any header fields and n bytes of noise as its data."""
    import struct

    block = max(1, channels * bits // 8)
    fmt = struct.pack("<HHIIHH", tag, channels, rate, (rate * block) % 2**32, block % 2**16, bits)
    data = np.random.default_rng(n).integers(0, 256, n, dtype=np.uint8).tobytes()
    chunks = b"fmt " + struct.pack("<I", 16) + fmt + b"data" + struct.pack("<I", n) + data
    return b"RIFF" + struct.pack("<I", 4 + len(chunks)) + b"WAVE" + chunks


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=False)
    | st.text(max_size=20)
    | st.sampled_from(["left", "up", "pause", "resume", "step", "reset", "well", "api"]),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)
bodies = (
    st.binary(max_size=300)
    | st.dictionaries(
        st.sampled_from(["command", "source", "action", "speed", "x"]), json_values, max_size=4
    ).map(lambda d: __import__("json").dumps(d).encode())
    | st.integers(1, 5000).map(lambda n: b"[" * n)
    | st.integers(1, 500).map(lambda n: b'{"speed": 9' + b"9" * n + b"}")
    | st.builds(
        wav_like,
        st.sampled_from([1, 3, 0xFFFE, 2, 0]),
        st.integers(0, 6),
        st.one_of(st.integers(0, 2**32 - 1), st.sampled_from([8000, 16000, 48000, 47999])),
        st.sampled_from([0, 8, 16, 24, 32, 64, 7]),
        st.integers(0, 4000),
    )
)
ENDPOINTS = ["/api/advice", "/api/control", "/api/speech", "/api/record?lang=en&command=stop"]


@settings(
    max_examples=FUZZ_EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    body=bodies,
    endpoint=st.sampled_from(ENDPOINTS),
    ctype=st.sampled_from(["application/json", "audio/wav", "text/plain", ""]),
)
def test_no_request_body_gets_a_5xx(client, body, endpoint, ctype):
    """Random and hostile bodies on every POST endpoint: each answer is below 500 (the issue's
    probe runs 10,000: DRONECOACH_FUZZ_EXAMPLES=10000)."""
    headers = {**AUTH, **({"Content-Type": ctype} if ctype else {})}
    r = client.post(endpoint, content=body, headers=headers)
    assert r.status_code < 500, (r.status_code, r.text[:300])
    if r.status_code >= 400:
        assert r.json()["detail"]


# -- Host names of a wildcard bind ---------------------------------------------------------------
def test_a_wildcard_bind_allows_loopback_and_the_machines_names(tmp_path, listener):
    names = host_names("0.0.0.0", ["teach.example"])
    assert {"127.0.0.1", "localhost", socket.gethostname().lower(), "teach.example"} <= set(names)
    hosts = allowed_hosts("0.0.0.0", PORT, ["teach.example"])
    assert f"127.0.0.1:{PORT}" in hosts and f"localhost:{PORT}" in hosts
    assert f"0.0.0.0:{PORT}" not in hosts
    printed = urls("0.0.0.0", PORT, TOKEN)
    assert printed[0].startswith(f"http://127.0.0.1:{PORT}/?token=")
    session = open_session("pillars", "grid", tmp_path / "s", "en", seed=0)
    app = make_app(session, listener, tmp_path / "r", hosts=hosts)
    for host, status in [
        (f"127.0.0.1:{PORT}", 200),
        (f"localhost:{PORT}", 200),
        (f"{socket.gethostname()}:{PORT}", 200),
        (f"teach.example:{PORT}", 200),
        (f"evil.example:{PORT}", 403),
    ]:
        with TestClient(app, base_url=f"http://{host}") as c:
            assert c.get("/api/state", headers=AUTH).status_code == status, host
            if status == 200:  # the Origin and token checks stay
                assert c.get("/api/state").status_code == 403
                bad = c.post(
                    "/api/advice",
                    json={"command": "left"},
                    headers={**AUTH, "Origin": "http://evil.example"},
                )
                assert bad.status_code == 403
                ok = c.post(
                    "/api/advice",
                    json={"command": "left"},
                    headers={**AUTH, "Origin": f"http://{host}"},
                )
                assert ok.status_code == 200
    session.close()


def test_ipv6_wildcard_and_a_named_address():
    assert f"[::1]:{PORT}" in allowed_hosts("::", PORT)
    assert allowed_hosts("127.0.0.1", PORT) == {f"127.0.0.1:{PORT}", f"localhost:{PORT}"}


# -- recordings: speech only, a cap per command --------------------------------------------------
def record(client, body, command="stop"):
    return client.post(
        f"/api/record?lang=en&command={command}",
        content=body,
        headers={**AUTH, "Content-Type": "audio/wav"},
    )


def test_recordings_without_speech_are_refused_with_the_reason(client):
    silence = record(client, wav_bytes(np.zeros(16000, np.int16)))
    assert silence.status_code == 422 and "no speech" in silence.json()["detail"]
    assert "silence" in silence.json()["detail"]
    t = np.arange(16000 * 2) / 16000
    tone = record(client, wav_bytes((20000 * np.sin(2 * np.pi * 1.0 * t)).astype(np.int16)))
    assert tone.status_code == 422 and "no speech" in tone.json()["detail"]
    hum = record(client, wav_bytes((8000 * np.sin(2 * np.pi * 50.0 * t)).astype(np.int16)))
    assert hum.status_code == 422
    assert not list(client.record_dir.rglob("*.wav"))


def test_takes_per_command_are_capped(client):
    clip, _ = spoken("stop", tail_seconds=0.2)
    assert [record(client, wav_bytes(clip)).status_code for _ in range(2)] == [200, 200]
    third = record(client, wav_bytes(clip))
    assert third.status_code == 409 and "--max-takes 2" in third.json()["detail"]
    assert len(list((client.record_dir / "en" / "stop").glob("*.wav"))) == 2


# -- a stalled body ------------------------------------------------------------------------------
def test_stalled_request_bodies_time_out(tmp_path, listener):
    """10 clients send headers and part of a body, then stall: each gets 408 after the deadline
    (1 s here) and its connection is closed; the server still answers others."""
    session = open_session("pillars", "grid", tmp_path / "s", "en", seed=0)
    with serve(
        lambda port: make_app(session, listener, tmp_path / "r", port, body_seconds=1.0)
    ) as port:
        socks = []
        for _ in range(10):
            s = socket.create_connection(("127.0.0.1", port), timeout=10)
            s.sendall(
                f"POST /api/speech HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                f"X-Dronecoach-Token: {TOKEN}\r\nContent-Type: audio/wav\r\n"
                "Content-Length: 100000\r\n\r\nRIFF".encode()
            )
            socks.append(s)
        t0 = time.monotonic()
        replies = []
        for s in socks:
            data = b""
            while chunk := s.recv(4096):
                data += chunk
            replies.append(data)
            s.close()
        waited = time.monotonic() - t0
        ok = httpx.get(f"http://127.0.0.1:{port}/api/state", headers=AUTH)
    session.close()
    assert all(r.startswith(b"HTTP/1.1 408") for r in replies), replies[0][:200]
    assert b"did not arrive within 1 s" in replies[0]
    assert waited < 8 and ok.status_code == 200


def test_resampling_is_exact_for_usual_rates_and_bounded_for_odd_ones():
    from fractions import Fraction

    from dronecoach.teach.listen import MAX_RATIO_TERM, resample_bounded

    for rate in (8000, 11025, 22050, 24000, 32000, 44100, 48000):
        assert Fraction(16000, rate).denominator <= MAX_RATIO_TERM  # exact: no approximation
        assert len(resample_bounded(np.zeros(rate), rate)) == 16000
    for rate in (47999, 8001, 8004, 15984, 16001, 33333):
        y = resample_bounded(np.zeros(rate), rate)
        assert abs(len(y) - 16000) <= 16000 * 5e-4 + 1


def test_the_printed_urls_cover_every_allowed_name():
    printed = urls("127.0.0.1", PORT, TOKEN, ["teach.example"])
    assert printed == [
        f"http://127.0.0.1:{PORT}/?token={TOKEN}",
        f"http://localhost:{PORT}/?token={TOKEN}",
        f"http://teach.example:{PORT}/?token={TOKEN}",
    ]
    assert {u.split("/")[2] for u in printed} == allowed_hosts("127.0.0.1", PORT, ["teach.example"])
