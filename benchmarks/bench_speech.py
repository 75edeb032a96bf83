"""Benchmark of the voice pipeline: accuracy, decoding and matching cost, channel cold/warm.

    python benchmarks/bench_speech.py [--quick] [--free-speakers N]

Every figure is printed beside a baseline measured in the same run on the same clips: the
NOTES starting point (pocketsphinx defaults: topn 4, no trimming, no n-best rescue).
Targets (issue 3): accuracy >= 93 % per language at >= 20 dB; free-form + phoneme matching
beats free-form + text matching; grammar decoding <= 50 ms CPU per clip; matching <= 0.2 ms
per hypothesis; channel cold <= 60 s, warm <= 2 s.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from dronecoach.channels.voice import build_voice_channel
from dronecoach.speech import phonemes
from dronecoach.speech.config import VoiceChannelConfig
from dronecoach.speech.corpus import build_corpus, load_clip_set
from dronecoach.speech.dictionary import kind_of, load_dictionary
from dronecoach.speech.matcher import PhonemeMatcher, TextMatcher
from dronecoach.speech.recognizer import Recognizer


def run(clips, rec: Recognizer, matchers, use_rescue: bool = True):
    """(accuracy per matcher, CPU ms per clip)."""
    import dronecoach.speech.recognizer as r

    saved = r.NBEST_RESCUE
    r.NBEST_RESCUE = saved if use_rescue else 0
    ok = dict.fromkeys(matchers, 0)
    t0 = time.process_time()
    hyps = [rec.decode(c.samples, kind_of(c.command)) for c in clips]
    cpu = (time.process_time() - t0) / max(1, len(clips)) * 1000
    r.NBEST_RESCUE = saved
    for c, h in zip(clips, hyps, strict=True):
        for name, m in matchers.items():
            ok[name] += m.match(h.text, kind_of(c.command), h.text_lang).command == c.command
    return {k: 100.0 * v / max(1, len(clips)) for k, v in ok.items()}, cpu, hyps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="40 and 20 dB only, 2 speakers")
    ap.add_argument("--free-speakers", type=int, default=2, help="speakers for free-form runs")
    args = ap.parse_args()
    d = load_dictionary()
    tmp = Path(tempfile.mkdtemp(prefix="bench-speech-"))
    snrs = (40.0, 20.0) if args.quick else (40.0, 20.0, 10.0)
    t0 = time.perf_counter()
    build_corpus(tmp / "corpus", d, None, snrs, 0, None, 2 if args.quick else None)
    print(f"corpus synthesis: {time.perf_counter() - t0:.1f} s ({tmp / 'corpus'})")
    print("\n## Grammar decoding: command accuracy % (phoneme matching), CPU ms per clip")
    print("| language | SNR dB | clips | baseline acc | acc | ratio | baseline ms | ms | ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    for snr in snrs:
        for lang in ("en", "es"):
            clips = load_clip_set(tmp / "corpus" / f"snr{snr:g}", d, [lang]).clips
            pm = {"phoneme": PhonemeMatcher(d, lang)}
            base, base_ms, _ = run(clips, Recognizer(d, lang, trim=False, options={}), pm, False)
            ours, ms, _ = run(clips, Recognizer(d, lang), pm)
            print(f"| {lang} | {snr:g} | {len(clips)} | {base['phoneme']:.1f} | "
                  f"{ours['phoneme']:.1f} | {ours['phoneme'] / max(base['phoneme'], 1e-9):.2f} | "
                  f"{base_ms:.1f} | {ms:.1f} | {ms / base_ms:.2f} |")  # fmt: skip
    print(f"\n## Free-form decoding ({args.free_speakers} speakers): text vs phoneme matching %")
    print("(threshold 0.5 as in the channel; in brackets threshold 0: never reject)")
    print("| language | SNR dB | clips | text matching | phoneme matching | ratio | CPU ms/clip |")
    print("|---|---|---|---|---|---|---|")
    all_hyps = []
    for snr in snrs[:2]:
        for lang in ("en", "es"):
            clips = load_clip_set(tmp / "corpus" / f"snr{snr:g}", d, [lang]).clips
            clips = [c for c in clips if int(c.speaker[len(lang) :]) <= args.free_speakers]
            ms_ = {"text": TextMatcher(d, lang), "phoneme": PhonemeMatcher(d, lang),
                   "text0": TextMatcher(d, lang, 0.0), "phoneme0": PhonemeMatcher(d, lang, 0.0)}  # fmt: skip
            acc, ms, hyps = run(clips, Recognizer(d, lang, "free"), ms_)
            all_hyps += [(lang, h) for h in hyps]
            ratio = f"{acc['phoneme'] / acc['text']:.2f}" if acc["text"] else "inf"
            print(f"| {lang} | {snr:g} | {len(clips)} | {acc['text']:.1f} ({acc['text0']:.1f}) | "
                  f"{acc['phoneme']:.1f} ({acc['phoneme0']:.1f}) | {ratio} | {ms:.0f} |")  # fmt: skip
    print("\n## Matching cost per hypothesis (free-form hypotheses, distinct texts)")
    for name, cls in (("text", TextMatcher), ("phoneme", PhonemeMatcher)):
        ms = {lang: cls(d, lang) for lang in ("en", "es")}
        phonemes.broad.cache_clear()
        phonemes.arpabet.cache_clear()
        t0 = time.perf_counter()
        for lang, h in all_hyps:
            ms[lang].match(h.text, None, h.text_lang)
        cold = (time.perf_counter() - t0) / max(1, len(all_hyps)) * 1000
        t0 = time.perf_counter()
        for _ in range(5):
            for lang, h in all_hyps:
                ms[lang].match(h.text, None, h.text_lang)
        warm = (time.perf_counter() - t0) / max(1, 5 * len(all_hyps)) * 1000
        print(f"- {name}: {cold:.3f} ms first time (espeak-ng phonemisation), {warm:.3f} ms "
              f"repeated (baseline: text matching)")  # fmt: skip
    print("\n## Voice channel build (default synthesised corpus, grammar, language mix)")
    cache = Path(tempfile.mkdtemp(prefix="bench-speech-cache-"))
    cfg = VoiceChannelConfig(language="mix", cache_dir=cache)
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
          f"evaluations {100 * np.trace(e[:, :4]) / 4:.1f} %")  # fmt: skip


if __name__ == "__main__":
    main()
