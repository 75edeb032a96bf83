"""The evaluation protocol of issue 10: tuning, held-out, conditions and rejection sets
(`evaluation`), decoded once (cached), judged at any threshold; the confidence is fitted and
the default threshold chosen on the tuning sets only.

Per language and set: accuracy on accepted clips, false rejection (in-domain clips
rejected), correct (delivered right / all in-domain clips), and false acceptance (rejection
clips that became advice, decoded as either kind), the last two with a 95 % Wilson interval
over the set's clips (`wilson`): a set of a few dozen clips cannot tell 94 from 96 %.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from dronecoach.speech import confidence as conf
from dronecoach.speech.corpus import Clip, build_corpus, load_clip_set, snr_dir
from dronecoach.speech.dictionary import Dictionary, kind_of
from dronecoach.speech.pipeline import PipelineOptions, Understanding
from dronecoach.speech.recognizer import Hypothesis

Progress = Callable[[str, int, int], None]
THRESHOLDS = np.round(np.linspace(0.0, 1.0, 101), 2)


@dataclass
class Decoded:
    """One set of one language: clips, the kind each was decoded as, hypotheses."""

    name: str
    lang: str
    in_domain: bool
    clips: list[Clip]
    kinds: list[str]
    hyps: list[Hypothesis] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    recognizer: str = "pocketsphinx"

    @property
    def options(self) -> PipelineOptions:
        return PipelineOptions(recognizer=self.recognizer)


def build_sets(
    dictionary: Dictionary,
    langs: list[str],
    cache_dir: Path,
    snrs: tuple[float, ...] = (40.0, 20.0),
    conditions_every: int = 2,
    progress: Progress | None = None,
    recognizer: str = "pocketsphinx",
    held_out_every: int = 1,
    tuning_every: int = 1,
    human_root: Path | None = None,
    human_every: int = 1,
    human_offset: int = 0,
) -> tuple[list[Decoded], list[str]]:
    """All sets of the protocol, decoded by `recognizer` (pocketsphinx: grammar mode);
    (sets, skipped voices). `held_out_every` N > 1 keeps every N-th held-out clip (a
    cheaper run; the report names the clip counts). `human_root`: also the real human sets
    found there (`evaluation.human_clips`, every `human_every`-th file from the
    `human_offset`-th)."""
    from dronecoach.speech import evaluation as ev
    from dronecoach.speech.harness import recognize_clips

    root = cache_dir / f"corpus-{dictionary.digest()}-seed0"
    missing = [s for s in snrs if not all((root / snr_dir(s) / lg).is_dir() for lg in langs)]
    if missing:
        tick = (lambda a, b: progress("synthesising corpus", a, b)) if progress else None
        build_corpus(root, dictionary, langs, missing, 0, tick)
    sets: list[Decoded] = []
    skipped: list[str] = []
    for lang in langs:
        for snr in snrs:
            clips = load_clip_set(root / snr_dir(snr), dictionary, [lang]).clips[::tuning_every]
            sets.append(Decoded(f"tuning {snr:g} dB", lang, True, clips, []))
        held, skip = ev.held_out_clips(dictionary, lang)
        skipped += skip
        held = held[::held_out_every]
        sets.append(Decoded("held-out", lang, True, held, []))
        second, skip = ev.second_engine_clips(dictionary, lang)
        skipped += skip
        if second:
            second = second[::held_out_every]
            sets.append(Decoded("held-out, second engine (Kokoro-82M)", lang, True, second, []))
        clips, skip = ev.obvious_clips(dictionary, lang)
        skipped += skip
        sets.append(Decoded("obvious (espeak-ng stock voices)", lang, True, clips, []))
        for cond, clips in ev.condition_clips(held[::conditions_every]).items():
            sets.append(Decoded(f"held-out + {cond}", lang, True, clips, []))
        for which in ("tuning", "held-out", "new voices"):
            if which == "new voices":
                clips, skip = ev.new_voice_rejection_clips(lang)
            else:
                clips, skip = ev.rejection_clips(lang, which)
            skipped += skip
            both = [c for c in clips for _ in (0, 1)]
            kinds = ["action", "evaluation"] * len(clips)
            sets.append(Decoded(f"rejection ({which})", lang, False, both, kinds))
        if human_root is not None:
            human, skip = ev.human_clips(human_root, lang, human_every, human_offset)
            skipped += skip
            for name, (ood, commands) in human.items():
                if commands:
                    sets.append(Decoded(f"{name}: command words", lang, True, commands, []))
                both = [c for c in ood for _ in (0, 1)]
                kinds = ["action", "evaluation"] * len(ood)
                sets.append(Decoded(f"rejection ({name})", lang, False, both, kinds))
    options = PipelineOptions(recognizer=recognizer)
    for s in sets:
        s.recognizer = recognizer
        if not s.kinds:
            s.kinds = [kind_of(c.command) for c in s.clips]
        out = recognize_clips(s.clips, dictionary, options, cache_dir, progress, s.kinds)
        s.hyps = [h for h, _ in out]
        s.seconds = [t for _, t in out]
    return sets, sorted(set(skipped))


def judge(
    s: Decoded, dictionary: Dictionary, threshold: float = 0.0, as_kind: bool = True
) -> list[Understanding]:
    """Each decode of `s` judged as its kind (the voice experiment's channel) or, with
    `as_kind=False`, as no kind: against every phrase (`listen` without --kind, `teach`)."""
    from dronecoach.speech.harness import pipeline_for

    p = pipeline_for(dictionary, s.lang, replace(s.options, threshold=threshold))
    kinds = s.kinds if as_kind else [None] * len(s.hyps)
    return [p.judge(h, k) for h, k in zip(s.hyps, kinds, strict=True)]


def wilson(successes: float, trials: float, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval (95 % by default) of a proportion, in %. `successes` may be
    fractional: a clip judged twice counts its two outcomes as halves (`metrics`), so the
    trials are clips, not decodes, which are not independent. (0, 100) for no trials."""
    if trials <= 0:
        return 0.0, 100.0
    p, z2 = successes / trials, z * z
    mid = (p + z2 / (2 * trials)) / (1 + z2 / trials)
    half = z * np.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials)) / (1 + z2 / trials)
    lo = 0.0 if p <= 0 else max(0.0, mid - half)  # (the formula's exact ends, kept exact)
    hi = 1.0 if p >= 1 else min(1.0, mid + half)
    return 100.0 * lo, 100.0 * hi


def metrics(s: Decoded, us: list[Understanding], threshold: float) -> dict:
    """Figures of one set at a threshold (from understandings judged at threshold 0), with
    the 95 % interval of `correct` and `false_acceptance` over the set's distinct clips (a
    rejection clip is judged as an action and as an evaluation: two decodes, one clip)."""
    ok = [u.command is not None and u.confidence >= threshold for u in us]
    n = max(1, len(us))
    clips = len({str(c.path) for c in s.clips}) or 1
    if not s.in_domain:
        fa = 100.0 * sum(ok) / n
        return {"clips": len(us), "false_acceptance": fa,
                "false_acceptance_ci": wilson(fa / 100.0 * clips, clips)}  # fmt: skip
    right = [a and u.command == c.command for a, u, c in zip(ok, us, s.clips, strict=True)]
    correct = 100.0 * sum(right) / n
    return {
        "clips": len(us),
        "accuracy_on_accepted": 100.0 * sum(right) / max(1, sum(ok)),
        "false_rejection": 100.0 * (len(us) - sum(ok)) / n,
        "correct": correct,
        "correct_ci": wilson(correct / 100.0 * clips, clips),
    }


def training_data(sets: list[Decoded], dictionary: Dictionary, lang: str):
    """(features, labels) of the tuning sets of a language: label True = in-domain clip
    whose decoded phrase is the intended command; False = wrong decode or rejection clip."""
    from dronecoach.speech.harness import pipeline_for

    xs, ys = [], []
    for s in sets:
        if s.lang != lang or not (s.name.startswith("tuning") or s.name == "rejection (tuning)"):
            continue
        p = pipeline_for(dictionary, lang, replace(s.options, threshold=0.0))
        free = s.options.resolved == "whisper"
        for c, h, k in zip(s.clips, s.hyps, s.kinds, strict=True):
            if not h.text.strip():
                continue
            m, x = p.free_evidence(h, k) if free else p.evidence(h, k)
            if x is None:
                continue
            xs.append(x)
            ys.append(s.in_domain and m.command == c.command)
    return xs, ys


def fit_weights(sets: list[Decoded], dictionary: Dictionary) -> dict[str, tuple[float, ...]]:
    """Confidence weights per language, fitted on the tuning sets only."""
    return {
        lang: conf.fit(*training_data(sets, dictionary, lang)) for lang in {s.lang for s in sets}
    }


def choose_threshold(sets: list[Decoded], dictionary: Dictionary, lang: str) -> float:
    """The threshold minimising false rejection + false acceptance on the tuning sets."""
    tuning = [
        s
        for s in sets
        if s.lang == lang and (s.name.startswith("tuning") or s.name == "rejection (tuning)")
    ]
    judged = [(s, judge(s, dictionary)) for s in tuning]
    best, best_cost = 0.5, float("inf")
    for t in THRESHOLDS:
        fr = np.mean([metrics(s, u, t)["false_rejection"] for s, u in judged if s.in_domain])
        fa = np.mean([metrics(s, u, t)["false_acceptance"] for s, u in judged if not s.in_domain])
        if fr + fa < best_cost - 1e-9:
            best, best_cost = float(t), fr + fa
    return best
