"""Helpers of the live-teaching tests: synthetic spoken clips and a server on 127.0.0.1."""

from __future__ import annotations

import io
import socket
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from dronecoach.speech.corpus import (
    SAMPLE_RATE,
    SPEAKERS,
    noise,
    round_int16,
    synthesize_clip,
    write_wav,
)

TOKEN = "test-token-0123456789"
AUTH = {"X-Dronecoach-Token": TOKEN}  # the session token header every request needs
OUT_OF_DOMAIN = "what a lovely morning for a picnic"


def spoken(phrase: str, lang: str = "en", tail_seconds: float = 2.0) -> tuple[np.ndarray, float]:
    """An espeak-ng clip of `phrase` (40 dB noise floor) followed by `tail_seconds` of the same
    noise, and how long the speech part lasts. The tail keeps a looping fake microphone from
    starting the phrase again while the button is still held."""
    x = synthesize_clip(phrase, SPEAKERS[lang][0], 0, 40.0, 0, lang)
    floor = float(np.std(x[:3000].astype(np.float64)))
    tail = round_int16(noise(int(SAMPLE_RATE * tail_seconds), np.random.default_rng(1)) * floor)
    return np.concatenate([x, tail]), len(x) / SAMPLE_RATE


def wav_bytes(samples: np.ndarray, rate: int = SAMPLE_RATE, subtype: str = "PCM_16") -> bytes:
    import soundfile as sf

    buf = io.BytesIO()
    sf.write(buf, samples, rate, subtype=subtype, format="WAV")
    return buf.getvalue()


def write_clip(path: Path, samples: np.ndarray) -> Path:
    write_wav(path, samples)
    return path


@contextmanager
def serve(app):
    """Run an ASGI app with uvicorn on a free 127.0.0.1 port in a thread; yields the port's
    socket number. `app_factory(port)` style apps are built by the caller before this."""
    import uvicorn

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(16)
    port = sock.getsockname()[1]
    built = app(port)
    server = uvicorn.Server(
        uvicorn.Config(built, log_level="warning", lifespan="off", timeout_graceful_shutdown=1)
    )
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    t0 = time.monotonic()
    while not server.started and time.monotonic() - t0 < 10:
        time.sleep(0.01)
    try:
        yield port
    finally:
        server.should_exit = True
        thread.join(5)
        sock.close()
