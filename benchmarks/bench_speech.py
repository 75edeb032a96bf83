"""Benchmark of the voice pipeline: the issue-10 protocol, decoding cost, channel cold/warm.

    python benchmarks/bench_speech.py [--quick] [--fit] [--free] [--cache DIR]

Every figure is printed beside a baseline measured in the same run on the same clips:
- accuracy: the grammar alone (no confidence, no rejection: what `listen` did before issue
  10) against the pipeline (grammar + phone loop + phoneme matching + confidence);
- CPU per clip: the grammar search alone against grammar + phone loop.
The protocol (`dronecoach.speech.protocol`): tuning = the project corpus (seed 0) at 40 and
20 dB + the tuning rejection set; held-out = flite / festival / unused espeak-ng voices;
conditions = held-out voices in a room, through a phone-band mic, pitch-shifted; rejection =
held-out out-of-domain speech, noise, hum, clicks, near-silence. `--fit` refits the
confidence weights and the threshold on the tuning sets (and prints them; nothing else is
fitted). `--cache DIR` keeps decodings between runs (default: a fresh temporary folder).
Targets (issue 10): held-out >= 95 % per language; rejection >= 90 % with <= 5 % false
rejection; tuning >= 93 % at 40 dB; <= 60 ms CPU per clip; channel cold <= 60 s, warm <= 2 s.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from dronecoach.channels.voice import build_voice_channel
from dronecoach.speech import protocol
from dronecoach.speech.config import VoiceChannelConfig
from dronecoach.speech.dictionary import load_dictionary
from dronecoach.speech.recognizer import Recognizer, _run, trim


def decode_cost(clips, d) -> tuple[float, float]:
    """(grammar search alone, full `Recognizer.decode`: grammar + phone loop) CPU ms per clip
    on the same clips."""
    from dronecoach.speech.dictionary import kind_of

    recs = {lang: Recognizer(d, lang) for lang in {c.lang for c in clips}}
    g = both = 0.0
    for c in clips:
        r = recs[c.lang]
        dec = r._decoder
        x = trim(c.samples, *r.trim_params).tobytes()
        t0 = time.process_time()
        dec.activate_search(kind_of(c.command))
        _run(dec, x)
        dec.hyp()
        t1 = time.process_time()
        r.decode(c.samples, kind_of(c.command))
        t2 = time.process_time()
        g += t1 - t0
        both += t2 - t1
    n = max(1, len(clips))
    return 1000 * g / n, 1000 * both / n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="40 dB tuning set only")
    ap.add_argument("--fit", action="store_true", help="refit confidence weights (tuning sets)")
    ap.add_argument("--cache", default=None, help="decoding cache folder (default: fresh)")
    args = ap.parse_args()
    d = load_dictionary()
    cache = Path(args.cache or tempfile.mkdtemp(prefix="bench-speech-"))
    snrs = (40.0,) if args.quick else (40.0, 20.0)
    t0 = time.perf_counter()
    sets, skipped = protocol.build_sets(d, ["en", "es"], cache, snrs)
    print(f"sets built and decoded in {time.perf_counter() - t0:.0f} s ({cache})")
    if skipped:
        print(f"held-out voices skipped (engine missing): {', '.join(skipped)}")
    if args.fit:
        print("\n## Fitted on the tuning sets (put into speech/confidence.py)")
        print("weights:", protocol.fit_weights(sets, d))
    print("\n## Protocol at the default threshold 0.5 (baseline: grammar alone, never rejects)")
    print("| language | set | clips | baseline correct % | correct % | accuracy on accepted % "
          "| false rejection % | false acceptance % (baseline) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for s in sets:
        base = protocol.metrics(s, protocol.judge(s, d, 0.0), 0.0)
        u = protocol.judge(s, d)
        m = protocol.metrics(s, u, 0.5)
        if s.in_domain:
            print(f"| {s.lang} | {s.name} | {m['clips']} | {base['correct']:.1f} | "
                  f"{m['correct']:.1f} | {m['accuracy_on_accepted']:.1f} | "
                  f"{m['false_rejection']:.1f} | - |")  # fmt: skip
        else:
            print(f"| {s.lang} | {s.name} | {m['clips']} | - | - | - | - | "
                  f"{m['false_acceptance']:.1f} ({base['false_acceptance']:.1f}) |")  # fmt: skip
    for lang in ("en", "es"):
        print(f"- threshold chosen on the tuning sets ({lang}): "
              f"{protocol.choose_threshold(sets, d, lang):g}")  # fmt: skip
    print("\n## CPU per clip (tuning 40 dB clips, every 4th)")
    clips = [c for s in sets if s.name == "tuning 40 dB" for c in s.clips[::4]]
    g, both = decode_cost(clips, d)
    print(f"- grammar alone (baseline): {g:.1f} ms; grammar + phone loop: {both:.1f} ms "
          f"(ratio {both / g:.2f})")  # fmt: skip
    print("\n## Voice channel build (default synthesised corpus, grammar, language mix)")
    ccache = Path(tempfile.mkdtemp(prefix="bench-speech-cache-"))
    cfg = VoiceChannelConfig(language="mix", cache_dir=ccache)
    t0 = time.perf_counter()
    build_voice_channel(cfg, Path("."))
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    ch = build_voice_channel(cfg, Path("."))
    warm = time.perf_counter() - t0
    a, e = ch.table().confusion()
    print(f"- cold (empty cache: synthesise 2 x 234 clips + decode): {cold:.1f} s")
    print(f"- warm (cache hit): {warm:.2f} s  (ratio warm/cold {warm / cold:.3f})")
    print(f"- delivered correctly: actions {100 * np.trace(a[:, :9]) / 9:.1f} %, "
          f"evaluations {100 * np.trace(e[:, :4]) / 4:.1f} %; rejected: actions "
          f"{100 * a[:, 9].mean():.1f} %, evaluations {100 * e[:, 4].mean():.1f} %")  # fmt: skip


if __name__ == "__main__":
    main()
