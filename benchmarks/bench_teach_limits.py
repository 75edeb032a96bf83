"""The teach server under issue 16's probes, on 127.0.0.1: what a hostile audio body costs
now, what the largest accepted one costs (the per-request bound of docs/teach.md), and 3
clients saving for N seconds while the learner flies at 1000 steps/s.

    python benchmarks/bench_teach_limits.py [--save-seconds 30] [--repeat 20]

Times are wall-clock medians; RSS is the server process's resident set (it serves in a
thread of this process) read from /proc before and after, and its peak (ru_maxrss).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from teach_helpers import TOKEN, serve

from dronecoach.speech.dictionary import load_dictionary
from dronecoach.teach.listen import Listener
from dronecoach.teach.server import allowed_hosts, create_app
from dronecoach.teach.session import open_session

AUTH = {"X-Dronecoach-Token": TOKEN}


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def wav(rate: int, channels: int, data: bytes, bits: int = 16) -> bytes:
    block = channels * bits // 8
    fmt = struct.pack("<HHIIHH", 1, channels, rate, rate * block, block, bits)
    chunks = b"fmt " + struct.pack("<I", 16) + fmt + b"data" + struct.pack("<I", len(data)) + data
    return b"RIFF" + struct.pack("<I", 4 + len(chunks)) + b"WAVE" + chunks


def timed_posts(base: str, body: bytes, repeat: int) -> tuple[list[int], list[float]]:
    statuses, times = [], []
    with httpx.Client(base_url=base, headers={**AUTH, "Content-Type": "audio/wav"}) as c:
        for _ in range(repeat):
            t0 = time.perf_counter()
            statuses.append(c.post("/api/speech", content=body, timeout=120).status_code)
            times.append(time.perf_counter() - t0)
    return statuses, times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--save-seconds", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    listener = Listener(load_dictionary(), recognizer="pocketsphinx")
    listener.warm_up("en")
    with tempfile.TemporaryDirectory() as tmp:
        session = open_session("pillars", "grid", Path(tmp) / "s", "en", seed=0, speed=1000)
        session.start()

        def app(port):
            return create_app(
                session,
                listener,
                load_dictionary(),
                "en",
                TOKEN,
                allowed_hosts("127.0.0.1", port),
                Path(tmp) / "r",
            )

        with serve(app) as port:
            base = f"http://127.0.0.1:{port}"
            noise = (rng.standard_normal(16000) * 300).astype("<i2").tobytes()
            baseline = wav(16000, 1, noise)  # a valid 1 s clip, decoded and recognised
            hostile = wav(3_000_017, 1, rng.integers(-3000, 3000, 151_500).astype("<i2").tobytes())
            biggest = wav(
                47_999,
                2,
                (rng.standard_normal(47_999 * 2 * 10) * 3000).astype("<i2").tobytes(),
            )
            print(
                f"bodies: baseline {len(baseline)} B, hostile {len(hostile)} B at 3,000,017 Hz, "
                f"largest accepted {len(biggest)} B (10 s, 47,999 Hz stereo)"
            )
            timed_posts(base, baseline, 3)  # warm
            tiny = wav(3_000_017, 1, b"")  # the same refusal without a body to read
            st, tt = timed_posts(base, tiny, args.repeat)
            print(
                f"44-byte WAV header at 3 MHz: statuses {sorted(set(st))}, median "
                f"{1000 * statistics.median(tt):.1f} ms (the request's own cost)"
            )
            before, peak0 = rss_mb(), peak_mb()
            st, t = timed_posts(base, hostile, args.repeat)
            after, peak1 = rss_mb(), peak_mb()
            print(
                f"3 MHz WAV: statuses {sorted(set(st))}, median {1000 * statistics.median(t):.1f} ms, "
                f"max {1000 * max(t):.1f} ms; RSS {before:.0f} -> {after:.0f} MB, "
                f"peak {peak0:.0f} -> {peak1:.0f} MB"
            )
            st, tb = timed_posts(base, baseline, args.repeat)
            print(
                f"1 s 16 kHz WAV (same run): statuses {sorted(set(st))}, median "
                f"{1000 * statistics.median(tb):.1f} ms; hostile/baseline = "
                f"{statistics.median(t) / statistics.median(tb):.2f}"
            )
            before, peak0 = rss_mb(), peak_mb()
            st, tw = timed_posts(base, biggest, 3)
            print(
                f"largest accepted WAV: statuses {sorted(set(st))}, median "
                f"{1000 * statistics.median(tw):.0f} ms; RSS {before:.0f} -> {rss_mb():.0f} MB, "
                f"peak {peak0:.0f} -> {peak_mb():.0f} MB"
            )

            # 3 clients save for N s while the learner flies at 1000 steps/s
            httpx.post(f"{base}/api/control", json={"action": "resume"}, headers=AUTH)
            statuses: list[int] = []

            def hammer():
                with httpx.Client(base_url=base, headers=AUTH, timeout=60) as c:
                    t0 = time.monotonic()
                    while time.monotonic() - t0 < args.save_seconds:
                        statuses.append(c.post("/api/save").status_code)

            first = session.snapshot()["episode"]
            threads = [threading.Thread(target=hammer) for _ in range(3)]
            for th in threads:
                th.start()
            for th in threads:
                th.join()
            s = httpx.get(f"{base}/api/state", headers=AUTH).json()
            errors = sum(x != 200 for x in statuses)
            print(
                f"saves: {len(statuses)} in {args.save_seconds:g} s by 3 clients, {errors} errors; "
                f"episodes {first} -> {s['episode']}, learner error {s['error']!r}, "
                f"paused {s['paused']}"
            )
        session.close()


if __name__ == "__main__":
    main()
