"""Push-to-talk latency of `teach` in real headless Chromium, per recogniser: from the release
of the talk key to the advice in the session (the server's state lists it), over N takes.

    python benchmarks/bench_teach_voice.py [--takes 20] [--recognizer pocketsphinx whisper]
    python benchmarks/bench_teach_voice.py --lang es --recognizer whisper [--clip FILE]

The page records from Chromium's fake microphone (a WAV of "turn left" by the project's first
English speaker, or "gira a la izquierda" by the first Spanish one with `--lang es`, then
noise; `--clip FILE`: that sound file instead, any rate, then 2 s of quiet noise), posts the
take on release, the server decodes it and queues the
advice. Latency = wall time from `keyup` to the advice row in /api/state (polled every 5 ms),
so it includes the browser's encoding and upload, the decode and the queueing (the learner is
paused: after 4 waiting actions the session refuses further advice as "too many actions
waiting", which is the same path and cost). Prints the
median and the 95th percentile per recogniser; pocketsphinx is the same-run baseline. Wall
times: give the machine's load (`uptime`) with the numbers.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from teach_helpers import TOKEN, serve, spoken, write_clip

from dronecoach.speech.audio import decode_audio
from dronecoach.speech.corpus import SAMPLE_RATE, noise, round_int16
from dronecoach.speech.dictionary import load_dictionary
from dronecoach.teach.listen import Listener
from dronecoach.teach.server import allowed_hosts, create_app
from dronecoach.teach.session import open_session

AUTH = {"X-Dronecoach-Token": TOKEN}


def last(state: dict) -> float | None:
    """The time of the newest advice row (the state lists only the last 12 rows)."""
    return state["advice"][-1]["time"] if state["advice"] else None


PHRASE = {"en": "turn left", "es": "gira a la izquierda"}


def takes(recognizer: str, n: int, tmp: Path, clip: Path, hold: float, lang: str) -> list[float]:
    from playwright.sync_api import sync_playwright

    listener = Listener(load_dictionary(), recognizer=recognizer)
    listener.warm_up(lang)
    session = open_session("pillars", "grid", tmp / f"s-{recognizer}", lang, seed=0)
    d = load_dictionary()

    def app(port):
        return create_app(session, listener, d, lang, TOKEN, allowed_hosts("127.0.0.1", port),
                          tmp / f"rec-{recognizer}", takes=1)  # fmt: skip

    session.start()
    out: list[float] = []
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    args = ["--no-sandbox", "--use-fake-ui-for-media-stream",
            "--use-fake-device-for-media-stream", f"--use-file-for-fake-audio-capture={clip}"]  # fmt: skip
    with serve(app) as port, sync_playwright() as p:
        base = f"http://127.0.0.1:{port}"
        browser = p.chromium.launch(executable_path=chromium, headless=True, args=args)
        page = browser.new_page()
        page.goto(f"{base}/?token={TOKEN}")
        page.wait_for_selector("#connection:has-text('live')", timeout=10000)
        for i in range(n + 1):  # the first take warms the page's audio path: not counted
            before = last(httpx.get(f"{base}/api/state", headers=AUTH, timeout=30).json())
            page.keyboard.down("t")
            time.sleep(hold)
            page.keyboard.up("t")
            t0 = time.perf_counter()
            while True:
                s = httpx.get(f"{base}/api/state", headers=AUTH, timeout=30).json()
                if last(s) != before:
                    break
                if time.perf_counter() - t0 > 30:
                    raise SystemExit(f"{recognizer}: no advice 30 s after take {i}")
                time.sleep(0.005)
            dt = time.perf_counter() - t0
            row = s["advice"][-1]
            if i:
                out.append(dt)
            print(f"  {recognizer} take {i}: {dt * 1000:.0f} ms -> {row['status']} "
                  f"{row['command']} ({row.get('heard')!r})", flush=True)  # fmt: skip
            time.sleep(0.3)  # the advice stays queued (the learner is paused): no step needed
        browser.close()
    session.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--takes", type=int, default=20)
    ap.add_argument("--recognizer", nargs="+", default=["pocketsphinx", "whisper"])
    ap.add_argument("--lang", choices=sorted(PHRASE), default="en")
    ap.add_argument("--clip", type=Path, default=None, help="a sound file to say instead")
    args = ap.parse_args()
    if args.clip is None:
        samples, speech = spoken(PHRASE[args.lang], args.lang)
    else:
        x = decode_audio(args.clip)
        tail = noise(2 * SAMPLE_RATE, np.random.default_rng(1)) * 1e-3
        samples = round_int16(32767 * np.concatenate([x, tail]))  # decode_audio: [-1, 1]
        speech = len(x) / SAMPLE_RATE
    print(f"saying {str(args.clip) if args.clip else PHRASE[args.lang]!r} ({speech:.2f} s), "
          f"{args.lang}, load average {os.getloadavg()[0]:.1f}", flush=True)  # fmt: skip
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        clip = write_clip(tmp / "take.wav", samples)
        for rec in args.recognizer:
            ts = takes(rec, args.takes, tmp, clip, speech + 0.3, args.lang)
            p95 = float(np.percentile(ts, 95))
            print(f"{rec}: release -> advice in the session over {len(ts)} takes: median "
                  f"{statistics.median(ts) * 1000:.0f} ms, p95 {p95 * 1000:.0f} ms, max "
                  f"{max(ts) * 1000:.0f} ms", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
