"""Whisper on the tuning sets only: choose its settings, fit its confidence.

    python benchmarks/bench_whisper.py --every 3                 # window and prompt choice
    python benchmarks/bench_whisper.py --fit                     # FREE_WEIGHTS for confidence.py
    python benchmarks/bench_whisper.py --every 4 --window 4 6 10 --prompt phrases --fit
    python benchmarks/bench_whisper.py --every 16 --window 4 6 10 --prompt phrases --no-cache
                                                    # the accuracy/CPU curve (docs/voice.md)
    python benchmarks/bench_whisper.py --breakdown --lang en   # encoder vs beam search CPU
    python benchmarks/bench_whisper.py --every 4 --rescore      # likelihood-ratio rescoring:
                                     # fit LR_WEIGHTS, choose LR_BELOW, adopt or not (tuning)
    python benchmarks/bench_whisper.py --lead off top-up always --every 2 --snr 40 20
                                     # silence before a clip cut tight (whisper.LEAD_MODE)
    python benchmarks/bench_whisper.py --no-repeat 0 2 3 --every 2 --snr 40 20
                                     # no repeated n-gram (whisper.NO_REPEAT_NGRAM)
    python benchmarks/bench_whisper.py --slow off 17/16 9/8 6/5 4/3 3/2 --every 2 --snr 40 20
                                     # the second look, slowed (whisper.SLOW)
    python benchmarks/bench_whisper.py --slow 4/3 4/3,3/2 4/3,5/3 --lang es --every 2 --snr 40 20
                                     # a third look where the second is unsure too
    python benchmarks/bench_whisper.py --slow-floor 0 0.6 0.7 0.8 0.9 --every 2 --snr 40 20
                                     # the confidence it needs (whisper.SLOW_FLOOR)
    python benchmarks/bench_whisper.py --summary OUT.json      # each set of a --verdicts file,
                                     # as its kind and as no kind (the README's figures)

Sets: the project corpus (seed 0, 40 dB; every N-th clip with --every) and the tuning
rejection set (`evaluation.rejection_clips(lang, "tuning")`). Nothing reported in
docs/voice.md as a result is measured here. Prints, per language and setting: accuracy of the
closest phrase (threshold 0), CPU seconds per clip (batched), and with --fit the weights and
the threshold minimising false rejection + false acceptance.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from dronecoach.speech import confidence as conf
from dronecoach.speech import evaluation as ev
from dronecoach.speech import harness, whisper
from dronecoach.speech.config import default_cache_dir
from dronecoach.speech.corpus import build_corpus, load_clip_set, snr_dir
from dronecoach.speech.dictionary import kind_of, load_dictionary
from dronecoach.speech.harness import pipeline_for, recognize_clips
from dronecoach.speech.pipeline import PipelineOptions


def _ratios(text: str) -> tuple[tuple[int, int], ...] | None:
    """`UP/DOWN[,UP/DOWN...]` -> ((up, down), ...), one a look; `off` -> None (the language
    left out)."""
    if text == "off":
        return None
    return tuple(tuple(map(int, r.split("/"))) for r in text.split(","))


# Decoding and judging settings whose tuning cost `tuning_cost` prints, value by value:
# (flag, the `whisper` setting, value type, metavar, what its values mean). A setting that is
# a dict is per language: a value sets the language's entry (None: removes it).
TUNING_SETTINGS = (
    ("--no-repeat", "NO_REPEAT_NGRAM", int, "N", "no repeated n-gram (0: off)"),
    ("--slow", "SLOW", _ratios, "UP/DOWN[,UP/DOWN]", "the looks' ratios (off: none)"),
    ("--slow-floor", "SLOW_FLOOR", float, "C", "the confidence the second look needs"),
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--lang", nargs="+", default=["en", "es"])
    ap.add_argument("--window", type=float, nargs="+", default=[whisper.WINDOW_SECONDS])
    ap.add_argument(
        "--prompt", nargs="+", default=["none"], choices=["none", "phrases", "names", "context"]
    )
    ap.add_argument("--fit", action="store_true")
    ap.add_argument(
        "--no-cache",
        action="store_true",
        help="decode every clip (no recognition cache): CPU of every setting in the same run",
    )
    ap.add_argument(
        "--protocol",
        metavar="OUT",
        default=None,
        help="run the evaluation protocol (tuning 40 dB) and write its report to OUT",
    )
    ap.add_argument("--recognizer", nargs="+", default=["whisper"])
    ap.add_argument(
        "--protocol-prompt",
        choices=["tuned", "none", "phrases", "names", "context"],
        default="tuned",
        help="Whisper's initial prompt in the --protocol run (every set decoded with it; "
        "tuned: whisper.TUNED_PROMPT of the language)",
    )
    ap.add_argument(
        "--human",
        metavar="ROOT",
        default=None,
        help="also the real human sets below ROOT (/usr/share/asterisk/sounds after apt-get "
        "install asterisk-core-sounds-en-wav asterisk-core-sounds-es-wav asterisk-prompt-es-co)",
    )
    ap.add_argument("--human-every", type=int, default=1)
    ap.add_argument(
        "--human-offset",
        type=int,
        default=0,
        help="the real human files from the N-th of every --human-every (up to the fifteenth "
        "pass every figure is offset 0 of every 3rd: 1 and 2 are prompts no run had heard)",
    )
    ap.add_argument(
        "--no-refit",
        action="store_true",
        help="judge the --protocol run with the shipped weights (FREE_WEIGHTS, LR_WEIGHTS) "
        "instead of refitting them on its tuning sets",
    )
    ap.add_argument("--held-out-every", type=int, default=2)
    ap.add_argument("--conditions-every", type=int, default=4)
    ap.add_argument(
        "--cached-only",
        action="store_true",
        help="report only the clips already in the recognition cache (a partial "
        "run's figures; each set names its clip count)",
    )
    ap.add_argument(
        "--breakdown",
        action="store_true",
        help="CPU of the encoder and of the beam search per clip, by window, beams and "
        "prompt (24 tuning clips, batched as decoding is; nothing cached)",
    )
    ap.add_argument(
        "--rescore",
        action="store_true",
        help="decode the tuning sets with the likelihood-ratio rescoring, fit its weights and "
        "compare with the free route on the same clips (tuning sets only)",
    )
    ap.add_argument(
        "--snr", type=float, nargs="+", default=[40.0], help="corpus levels (with --rescore)"
    )
    ap.add_argument(
        "--protocol-rescore",
        choices=["tuned", "off", "lr"],
        default="tuned",
        help="Whisper's rescoring in the --protocol run (lr: its weights are fitted on the "
        "tuning sets there, as FREE_WEIGHTS are)",
    )
    ap.add_argument(
        "--rescore-cost",
        action="store_true",
        help="CPU per clip of the free route and of the rescoring, fresh decodes of the same "
        "clips (every 4th tuning clip at 40 dB + every 2nd tuning rejection clip), alternately, "
        "twice, in one process",
    )
    ap.add_argument(
        "--failures",
        action="store_true",
        help="classify what the shipped rule gets wrong on the tuning sets (--snr levels, "
        "every --every-th clip, + the tuning rejection set): rejected with the right phrase in "
        "a beam or the shortlist, rejected with nothing close, wrong command, false acceptance",
    )
    ap.add_argument(
        "--guards",
        action="store_true",
        help="the rescoring's coverage guard (confidence.LR_COVER) against a distance limit, "
        "on the tuning sets of --failures (cached decodings: judging only)",
    )
    ap.add_argument(
        "--check",
        action="store_true",
        help="the second check of sure decodings (whisper.CHECK_PER_KIND, confidence."
        "CHECK_SILENCE / CHECK_MARGIN) on the tuning sets of --failures: every kind scored "
        "(gate 1.01), then judged with each phrases-a-kind, silence floor and rival margin",
    )
    ap.add_argument(
        "--refit-guard",
        type=lambda v: tuple(float(x) for x in v.split(":")),
        nargs="*",
        default=[],
        help="with --guards: WORD_FAR:COVER pairs under which LR_WEIGHTS / LR_BELOW are "
        "refitted (fit_lr) on the same tuning sets",
    )
    ap.add_argument(
        "--per-kind",
        type=int,
        default=None,
        help="with --failures / --guards: decode with this many shortlisted phrases a kind "
        "(whisper.RESCORE_PER_KIND) ...",
    )
    ap.add_argument(
        "--far",
        type=float,
        default=None,
        help="... and this distance limit (whisper.RESCORE_FAR); --shortlists then judges "
        "narrower shortlists from the same decodings",
    )
    ap.add_argument(
        "--shortlists",
        type=lambda v: (int(v.split(":")[0]), float(v.split(":")[1])),
        nargs="*",
        default=[],
        help="with --guards: PER_KIND:FAR shortlists judged (a subset of what was decoded), "
        "each with LR_WEIGHTS / LR_BELOW refitted under each --refit-guard",
    )
    ap.add_argument(
        "--rescore-breakdown",
        action="store_true",
        help="where a clip's CPU goes with rescoring and the check (the --rescore-cost clips, "
        "twice): features, encoder, beam search, shortlist (matcher, phonemes), align of the "
        "rescored (unsure) kinds, align of the checked (sure) kinds, judging; user and "
        "kernel CPU apart",
    )
    ap.add_argument(
        "--rows",
        type=lambda v: tuple(int(x) for x in v.split(":")),
        default=None,
        metavar="ENCODE:ALIGN",
        help="rows per encoder / align call (whisper.ENCODE_ROWS, ALIGN_ROWS; 8:999 = one "
        "call a batch, as before the eighth pass)",
    )
    ap.add_argument(
        "--lead",
        nargs="+",
        choices=["off", "top-up", "always"],
        default=None,
        help="tuning cost (in-domain not right + false acceptance) of each whisper.LEAD_MODE "
        "on the sets of --failures and the --snr 40 dB clips cut to their speech "
        "(`evaluation.cut_to_speech`: the obvious clips' tuning analogue)",
    )
    for flag, name, type_, meta, what in TUNING_SETTINGS:
        ap.add_argument(flag, nargs="+", type=type_, default=None, metavar=meta,
                        help=f"tuning cost, as --lead's, of each whisper.{name}: {what}")  # fmt: skip
    ap.add_argument(
        "--verdicts",
        metavar="OUT",
        default=None,
        help="judge every tuning and held-out set (decoded, cached) and write each "
        "instance's verdict to OUT (JSON lines): proof that a change keeps every judgement "
        "(--same-verdicts); the sets: corpus 40 + 20 dB every --every-th, tuning rejection + "
        "near-domain, held-out every --held-out-every-th, obvious, conditions, rejection "
        "sets, real human sets under --human",
    )
    ap.add_argument(
        "--summary",
        nargs="+",
        metavar="FILE",
        default=None,
        help="each set's figure at 0.5 in --verdicts files, as its kind and as no kind "
        "(decodes nothing)",
    )
    ap.add_argument(
        "--same-verdicts",
        nargs=2,
        metavar=("A", "B"),
        default=None,
        help="compare two --verdicts files: the instances whose verdict differs",
    )
    ap.add_argument(
        "--digest",
        nargs="+",
        metavar="FILE",
        default=None,
        help="a digest of each set's verdicts in --verdicts files (and of the whole file): "
        "what another machine compares with docs/voice.md's without the files",
    )
    args = ap.parse_args()
    if not 0 <= args.human_offset < args.human_every:  # before any set is built or decoded
        ap.error(f"--human-offset must be in 0..{args.human_every - 1} (--human-every "
                 f"{args.human_every}), not {args.human_offset}")  # fmt: skip
    if args.per_kind is not None or args.far is not None:  # every language alike
        whisper.TUNED_SHORTLIST = {}
        whisper.RESCORE_PER_KIND = args.per_kind or whisper.RESCORE_PER_KIND
        whisper.RESCORE_FAR = whisper.RESCORE_FAR if args.far is None else args.far
    if args.rows:
        whisper.ENCODE_ROWS, whisper.ALIGN_ROWS = args.rows
    if args.rescore_breakdown:
        return rescore_breakdown(args.lang)
    if args.same_verdicts:
        return same_verdicts(*args.same_verdicts)
    if args.summary:
        for path in args.summary:
            verdict_summary(path)
        return None
    if args.digest:
        for path in args.digest:
            verdict_digest(path)
        return None
    if args.verdicts:
        return verdicts(args)
    if args.lead:
        return tuning_cost(args, "LEAD_MODE", args.lead)
    for flag, name, *_ in TUNING_SETTINGS:
        values = getattr(args, flag[2:].replace("-", "_"))
        if values:
            return tuning_cost(args, name, values)
    if args.guards:
        return guards(args)
    if args.check:
        return check(args)
    if args.failures:
        return failures(args)
    if args.rescore_cost:
        return rescore_cost(args.lang)
    if args.rescore and not args.protocol:
        return rescore_tuning(args)
    if args.breakdown:
        return breakdown(args.lang)
    if args.cached_only:
        _cached_only()
    if args.protocol:
        return protocol(args)
    d = load_dictionary()
    cache = default_cache_dir()
    root = cache / f"corpus-{d.digest()}-seed0"
    if not all((root / snr_dir(40.0) / lg).is_dir() for lg in args.lang):
        build_corpus(root, d, args.lang, (40.0,), 0)
    for lang in args.lang:
        clips = load_clip_set(root / snr_dir(40.0), d, [lang]).clips[:: args.every]
        ood, _ = ev.rejection_clips(lang, "tuning")
        if args.no_cache:  # a CPU comparison: subsample the rejection clips too
            ood = ood[:: args.every]
        for window in args.window:
            for prompt in args.prompt:
                whisper.WINDOW_SECONDS = window  # the recogniser reads it at construction
                whisper.TUNED_WINDOW = {}
                harness._DECODERS.clear()
                opts = PipelineOptions(
                    recognizer="whisper", threshold=0.0, prompt=None if prompt == "none" else prompt
                )
                t0 = time.process_time()
                rc = None if args.no_cache else cache
                hyps = recognize_clips(clips, d, opts, rc)
                hyps_ood = recognize_clips(ood, d, opts, rc, kinds=["action"] * len(ood))
                p = pipeline_for(d, lang, opts)
                us = [p.judge(h, kind_of(c.command)) for c, (h, _) in zip(clips, hyps, strict=True)]
                acc = 100 * np.mean(
                    [u.command == c.command for u, c in zip(us, clips, strict=True)]
                )
                secs = [s for _, s in hyps + hyps_ood if s > 0]
                cpu = statistics.fmean(secs) if secs else float("nan")
                print(f"{lang} window {window:g} prompt {prompt}: closest-phrase accuracy "
                      f"{acc:.1f}% of {len(clips)}; CPU {cpu:.2f} s/clip "
                      f"(run {time.process_time() - t0:.0f} s)", flush=True)  # fmt: skip
                for u, c in zip(us, clips, strict=True):
                    if u.command != c.command:
                        print(f"   {c.command}: {u.text!r} -> {u.command}")
                if args.fit:
                    fit(d, lang, p, clips, hyps, ood, hyps_ood)


MISSING = "\x00uncached"


def _cached_only() -> None:
    """Decode nothing: clips missing from the cache get a marker and are dropped per set."""
    from dronecoach.speech import protocol as pr
    from dronecoach.speech.pipeline import SpeechPipeline
    from dronecoach.speech.recognizer import Hypothesis

    harness.RecognitionCache.save = lambda self: None
    SpeechPipeline.hear_many = lambda self, clips, kinds: [Hypothesis(MISSING, (), "")] * len(clips)
    build = pr.build_sets

    def build_cached(*a, **k):
        sets, skipped = build(*a, **k)
        for s in sets:
            keep = [i for i, h in enumerate(s.hyps) if h.text != MISSING]
            s.clips = [s.clips[i] for i in keep]
            s.kinds = [s.kinds[i] for i in keep]
            s.hyps = [s.hyps[i] for i in keep]
            s.seconds = [s.seconds[i] for i in keep]
        return [s for s in sets if s.clips], skipped

    pr.build_sets = build_cached


def protocol(args) -> None:
    """The protocol per recogniser, fitted and thresholded on its tuning sets only."""
    import functools
    from pathlib import Path

    from dronecoach.speech import protocol as pr
    from dronecoach.speech.report import write_protocol_report

    kw = {}
    if args.protocol_prompt != "tuned":
        kw["prompt"] = None if args.protocol_prompt == "none" else args.protocol_prompt
    if args.protocol_rescore != "tuned":
        kw["rescore"] = args.protocol_rescore
    if kw:
        pr.PipelineOptions = functools.partial(PipelineOptions, **kw)
    free = functools.partial(PipelineOptions, **{**kw, "rescore": "off"})

    class Free(pr.Decoded):
        """The same decodings judged by the free route alone (side by side)."""

        @property
        def options(self):
            return free(recognizer="whisper")

    d = load_dictionary()
    cache = default_cache_dir()
    sets, skipped = [], []
    for rec in args.recognizer:
        t0 = time.time()
        got, skip = pr.build_sets(
            d, args.lang, cache, (40.0,), args.conditions_every, None, rec,
            args.held_out_every, args.every, Path(args.human) if args.human else None,
            args.human_every, args.human_offset,
        )  # fmt: skip
        print(f"{rec}: decoded in {time.time() - t0:.0f} s", flush=True)
        sets += got
        skipped += skip
        if rec == "whisper" and args.protocol_rescore != "off":
            sets += [
                Free(s.name, s.lang, s.in_domain, s.clips, s.kinds, s.hyps, s.seconds, "whisper-free")
                for s in got
            ]  # fmt: skip
        if rec == "whisper" and not args.no_refit:
            for lang in args.lang:
                mine = [s for s in got if s.lang == lang]
                xs, ys = pr.training_data(mine, d, lang)
                w = conf.fit(xs, ys, conf.FREE_L2, conf.FREE_SIGNS)
                conf.FREE_WEIGHTS[lang] = w
                t = pr.choose_threshold(mine, d, lang)
                t = min(0.99, max(0.01, t))
                shifted = (*w[:-1], round(w[-1] - math.log(t / (1 - t)), 4))
                conf.FREE_WEIGHTS[lang] = shifted
                print(f"whisper {lang}: fitted on {len(xs)} tuning clips: {w}; threshold {t:g} "
                      f"-> FREE_WEIGHTS[{lang!r}] = {shifted}", flush=True)  # fmt: skip
                opts = pr.PipelineOptions(recognizer="whisper", threshold=0.0)
                if harness.pipeline_for(d, lang, opts).recognizer.rescore:
                    inst = [
                        (h, k, s.in_domain, c.command)
                        for s in mine
                        if s.name.startswith("tuning") or s.name == "rejection (tuning)"
                        for c, h, k in zip(s.clips, s.hyps, s.kinds, strict=True)
                    ]
                    fit_lr(d, lang, inst, opts)
    out = Path(args.protocol)
    lines = write_protocol_report(sets, d, out, 0.5, sorted(set(skipped)))
    (out / "protocol.md").write_text("\n".join(lines), "utf-8")
    print("\n".join(lines))


def breakdown(langs: list[str]) -> None:
    """Where a clip's CPU goes: one encoder call and one beam search per batch, timed apart
    (CPU seconds of the process, per clip), for the settings that could be made cheaper."""
    import ctranslate2

    d = load_dictionary()
    root = default_cache_dir() / f"corpus-{d.digest()}-seed0"
    if not all((root / snr_dir(40.0) / lg).is_dir() for lg in langs):
        build_corpus(root, d, langs, (40.0,), 0)
    for lang in langs:
        clips = load_clip_set(root / snr_dir(40.0), d, [lang]).clips[::8][:24]
        r = whisper.WhisperRecognizer(d, lang, "phrases")
        full = r._prompt_tokens
        names = whisper.WhisperRecognizer(d, lang, "names")._prompt_tokens
        model = r._model.model
        settings = [(10, 3, "phrases", full), (10, 3, "phrases", full), (10, 2, "phrases", full),
                    (10, 1, "phrases", full), (10, 3, "names", names), (10, 3, "none", full[-4:]),
                    (8, 3, "phrases", full), (6, 3, "phrases", full)]  # fmt: skip
        for window, beam, name, prompt in settings:
            r.window = window
            enc_s = gen_s = 0.0
            for i in range(0, len(clips), whisper.BATCH):
                feats = np.stack([r._features(c.samples) for c in clips[i : i + whisper.BATCH]])
                t = time.process_time()
                enc = model.encode(ctranslate2.StorageView.from_array(feats), to_cpu=True)
                enc_s += time.process_time() - t
                t = time.process_time()
                model.generate(
                    enc, [prompt] * len(feats), beam_size=beam, num_hypotheses=beam,
                    max_length=len(prompt) + whisper.MAX_NEW_TOKENS, return_scores=True,
                    return_no_speech_prob=True, suppress_blank=True,
                )  # fmt: skip
                gen_s += time.process_time() - t
            n = len(clips)
            print(f"{lang} window {window} s, beam {beam}, prompt {name} ({len(prompt)} tokens): "
                  f"encoder {1000 * enc_s / n:.0f} ms, beam search {1000 * gen_s / n:.0f} ms "
                  f"per clip", flush=True)  # fmt: skip


def cost(p, inst) -> tuple[float, float, float]:
    """(in-domain not delivered right %, of which rejected %, false acceptance %) of
    (hypothesis, kind, in-domain, intended command) instances judged by pipeline `p`."""
    wrong = fr = fa = n_in = n_out = 0
    for h, k, pos, cmd in inst:
        u = p.judge(h, k)
        if pos:
            n_in += 1
            wrong += u.command != cmd
            fr += u.command is None
        else:
            n_out += 1
            fa += u.command is not None
    return 100 * wrong / max(1, n_in), 100 * fr / max(1, n_in), 100 * fa / max(1, n_out)


def fit_lr(d, lang, inst, opts, belows=(0.5, 0.65, 0.8)) -> bool:
    """Fit LR_WEIGHTS[lang] on tuning instances, choose LR_BELOW and the bias shift that
    minimise (in-domain not right + false acceptance) of the combined rule, and compare with
    the free route alone on the same instances. Returns whether the tuning sets choose it."""
    from dataclasses import replace

    p_lr = pipeline_for(d, lang, replace(opts, rescore="lr", threshold=0.5))
    p_off = pipeline_for(d, lang, replace(opts, rescore="off", threshold=0.5))
    base = cost(p_off, inst)
    n_rescored = sum(bool(h.rescored) for h, *_ in inst)
    print(f"   {lang} rescoring: {n_rescored} of {len(inst)} tuning instances have a shortlist; "
          f"free route alone: not right {base[0]:.1f} % (rejected {base[1]:.1f}), false "
          f"acceptance {base[2]:.1f} %: cost {base[0] + base[2]:.1f}", flush=True)  # fmt: skip
    best = (base[0] + base[2], None)
    for below in belows:
        conf.LR_BELOW[lang] = below
        xs, ys = [], []
        for h, k, pos, cmd in inst:
            if not h.rescored or not normalize(h):
                continue
            _, x = p_off.free_evidence(h, k)
            if x is None or conf.free_confidence(x, lang) >= below:
                continue
            got = p_lr.rescored_evidence(h, k)
            if got is None:
                continue
            (_, c_lr), xr = got
            xs.append(xr)
            ys.append(pos and c_lr == cmd)
        if len(set(ys)) < 2:
            print(f"   below {below}: {len(ys)} instances, one class only: not fitted")
            continue
        w = conf.fit(xs, ys, conf.FREE_L2, conf.LR_SIGNS)
        for shift in np.round(np.arange(-3.0, 3.01, 0.25), 2):
            conf.LR_WEIGHTS[lang] = (*w[:-1], round(w[-1] + shift, 4))
            c = cost(p_lr, inst)
            if c[0] + c[2] < best[0] - 1e-9:
                best = (c[0] + c[2], (below, conf.LR_WEIGHTS[lang], c))
        print(f"   below {below}: fitted on {len(xs)} ({sum(ys)} right): {w}", flush=True)
    if best[1] is None:
        print(f"   {lang}: the tuning sets do not choose rescoring (no setting beats "
              f"{base[0] + base[2]:.1f})", flush=True)  # fmt: skip
        conf.LR_BELOW[lang] = belows[0]
        return False
    below, w, c = best[1]
    conf.LR_BELOW[lang], conf.LR_WEIGHTS[lang] = below, w
    print(f"   {lang}: chosen LR_BELOW = {below}, LR_WEIGHTS[{lang!r}] = {w}: not right "
          f"{c[0]:.1f} % (rejected {c[1]:.1f}), false acceptance {c[2]:.1f} %: cost "
          f"{c[0] + c[2]:.1f} against {base[0] + base[2]:.1f}", flush=True)  # fmt: skip
    return True


def normalize(h) -> bool:
    from dronecoach.speech.dictionary import normalize_text

    return bool(normalize_text(h.text))


def rescore_tuning(args) -> None:
    """The rescoring on the tuning sets only (project corpus at --snr, every --every-th clip,
    + the tuning rejection set, each rejection clip as both kinds)."""
    d = load_dictionary()
    cache = default_cache_dir()
    root = cache / f"corpus-{d.digest()}-seed0"
    for snr in args.snr:
        if not all((root / snr_dir(snr) / lg).is_dir() for lg in args.lang):
            build_corpus(root, d, args.lang, (snr,), 0)
    whisper.RESCORE_BELOW = 0.8  # wide enough for every LR_BELOW tried
    opts = PipelineOptions(recognizer="whisper", rescore="lr", threshold=0.0)
    for lang in args.lang:
        clips = [
            c
            for snr in args.snr
            for c in load_clip_set(root / snr_dir(snr), d, [lang]).clips[:: args.every]
        ]
        ood, _ = ev.rejection_clips(lang, "tuning")
        t0 = time.process_time()
        hyps = recognize_clips(clips, d, opts, cache)
        hyps_ood = recognize_clips(ood, d, opts, cache, kinds=["action"] * len(ood))
        secs = [s for _, s in hyps + hyps_ood if s > 0]
        print(f"{lang}: {len(clips)} tuning clips + {len(ood)} tuning rejection clips; CPU "
              f"{statistics.fmean(secs) if secs else float('nan'):.2f} s/clip decoded with "
              f"rescoring (run {time.process_time() - t0:.0f} s)", flush=True)  # fmt: skip
        inst = [
            (h, kind_of(c.command), True, c.command) for c, (h, _) in zip(clips, hyps, strict=True)
        ]
        inst += [(h, k, False, None) for (h, _) in hyps_ood for k in ("action", "evaluation")]
        fit_lr(d, lang, inst, opts)


def _tuning_instances(args, d, cache, lang, opts):
    """(clip, hypothesis, kind, in-domain) of the tuning sets of `rescore_tuning` (decoded
    with the 0.8 gate, a superset of the shipped gate's shortlists: same judgements)."""
    root = cache / f"corpus-{d.digest()}-seed0"
    for snr in args.snr:
        if not (root / snr_dir(snr) / lang).is_dir():
            build_corpus(root, d, [lang], (snr,), 0)
    clips = [
        c
        for snr in args.snr
        for c in load_clip_set(root / snr_dir(snr), d, [lang]).clips[:: args.every]
    ]
    ood = ev.rejection_clips(lang, "tuning")[0] + ev.near_domain_clips(lang)
    hyps = recognize_clips(clips, d, opts, cache)
    hyps_ood = recognize_clips(ood, d, opts, cache, kinds=["action"] * len(ood))
    inst = [(c, h, kind_of(c.command), True) for c, (h, _) in zip(clips, hyps, strict=True)]
    inst += [(c, h, k, False) for c, (h, _) in zip(ood, hyps_ood, strict=True)
             for k in ("action", "evaluation")]  # fmt: skip
    return inst


def failures(args) -> None:
    """What the shipped rule (free route + rescoring) gets wrong on the tuning sets, by class
    (docs/voice.md, sixth pass): in-domain clips rejected although the right command's phrase
    is the closest phrase of a beam or in the rescored shortlist ("right in reach"), rejected
    with neither ("nothing close"), accepted as another command ("wrong"); out-of-domain clips
    accepted ("false acceptance", by the free route or by the rescoring)."""
    from collections import Counter

    d = load_dictionary()
    cache = default_cache_dir()
    whisper.RESCORE_BELOW = 0.8
    opts = PipelineOptions(recognizer="whisper", rescore="lr", threshold=0.5)
    for lang in args.lang:
        p = pipeline_for(d, lang, opts)
        cmd_of = {ph: c for c, ph in d.entries(lang)}
        counts: Counter = Counter()
        n_in = n_out = 0
        for c, h, k, pos in _tuning_instances(args, d, cache, lang, opts):
            u = p.judge(h, k)
            n_in += pos
            n_out += not pos
            if pos and u.command == c.command:
                continue
            if not pos and u.command is None:
                continue
            if pos and u.command is not None:
                cls = "wrong command"
            elif pos:
                beams = {m.command for m in (p._free_matcher.match(t, k, lang)
                                             for t in (h.text, *h.nbest) if t.strip())}  # fmt: skip
                listed = {cmd_of.get(ph) for ph, _ in h.rescored}
                cls = ("rejected, right in a beam" if c.command in beams else
                       "rejected, right in the shortlist only" if c.command in listed else
                       "rejected, nothing close")  # fmt: skip
            else:
                cls = "false acceptance, " + ("rescored" if "rescored" in _why(p, h, k) else "free")
            counts[cls] += 1
            lrs = ", ".join(f"{ph} {v:+.1f}" for ph, v in sorted(h.rescored, key=lambda t: -t[1]))
            print(f"{lang} {cls}: {c.path.name} [{c.command or k}] heard {h.text!r} "
                  f"(beams {list(h.nbest)}) -> {u.command} {u.confidence:.2f} "
                  f"{u.phrase!r}; rescored: {lrs}", flush=True)  # fmt: skip
        print(f"{lang}: {n_in} in-domain, {n_out} out-of-domain instances (tuning sets)")
        for cls, n in sorted(counts.items()):
            base = n_in if cls.startswith(("rejected", "wrong")) else n_out
            print(f"   {cls}: {n} ({100 * n / max(1, base):.1f} %)")


def pitched_up(clips: list) -> list:
    """Tuning clips as higher voices (docs/voice.md, fourteenth pass): resampled by 4/5 and
    played at 16 kHz (3.9 semitones higher, 1.25 times faster), with 40 dB of noise again;
    a tuning set (the corpus speakers alone)."""
    from dataclasses import replace

    from scipy.signal import resample_poly

    from dronecoach.speech.corpus import add_noise, round_int16

    out = []
    for i, c in enumerate(clips):
        x = resample_poly(c.samples.astype(np.float64), 4, 5)
        y = round_int16(add_noise(x, 40.0, np.random.default_rng(i)))
        out.append(replace(c, samples=y))
    return out


def tuning_cost(args, name: str, values: list) -> None:
    """The tuning cost of each value of the decoding setting `whisper.<name>` (LEAD_MODE:
    docs/voice.md, twelfth pass): the corpus at --snr every --every-th clip, its 40 dB clips
    cut to their speech, and the tuning rejection + near-domain sets (each clip as both
    kinds); shipped options, threshold 0.5. A dict setting is set for the language alone
    (a None value leaves the language out)."""
    d = load_dictionary()
    cache = default_cache_dir()
    root = cache / f"corpus-{d.digest()}-seed0"
    opts = PipelineOptions(recognizer="auto", threshold=0.5)
    for lang in args.lang:
        for snr in {*args.snr, 40.0}:
            if not (root / snr_dir(snr) / lang).is_dir():
                build_corpus(root, d, [lang], (snr,), 0)
        sets = {
            f"{snr:g} dB": load_clip_set(root / snr_dir(snr), d, [lang]).clips[:: args.every]
            for snr in args.snr
        }
        sets["40 dB cut to speech"] = ev.cut_to_speech(
            load_clip_set(root / snr_dir(40.0), d, [lang]).clips[:: args.every]
        )
        # Printed, not in the cost (comparable with the earlier passes): high voices.
        high = pitched_up(load_clip_set(root / snr_dir(40.0), d, [lang]).clips[:: args.every])
        ood = ev.rejection_clips(lang, "tuning")[0] + ev.near_domain_clips(lang)
        shipped = getattr(whisper, name)
        for mode in values:
            if isinstance(shipped, dict):  # per language
                mine = {} if mode is None else {lang: mode}
                setattr(whisper, name, {k: v for k, v in shipped.items() if k != lang} | mine)
            else:
                setattr(whisper, name, mode)
            harness._DECODERS.clear()  # a recogniser's fingerprint names the setting
            p = pipeline_for(d, lang, opts)
            wrong = n = 0
            label = f"{name} {'off' if mode is None else mode}"
            for set_name, clips in sets.items():
                hyps = recognize_clips(clips, d, opts, cache)
                bad = sum(p.judge(h, kind_of(c.command)).command != c.command
                          for c, (h, _) in zip(clips, hyps, strict=True))  # fmt: skip
                wrong, n = wrong + bad, n + len(clips)
                print(f"{lang} {label}, {set_name}: not right {bad} of {len(clips)} "
                      f"({100 * bad / len(clips):.1f} %)", flush=True)  # fmt: skip
            hyps = recognize_clips(high, d, opts, cache)
            bad = sum(p.judge(h, kind_of(c.command)).command != c.command
                      for c, (h, _) in zip(high, hyps, strict=True))  # fmt: skip
            print(f"{lang} {label}, 40 dB pitched up 3.9 semitones (not in the cost): not right "
                  f"{bad} of {len(high)} ({100 * bad / len(high):.1f} %)", flush=True)  # fmt: skip
            # Each clip as both kinds, so its re-decodes look at both (`Hypothesis.checked`).
            both, kinds = [c for c in ood for _ in (0, 1)], ["action", "evaluation"] * len(ood)
            hyps = recognize_clips(both, d, opts, cache, kinds=kinds)
            fa = sum(p.judge(h, k).command is not None
                     for (h, _), k in zip(hyps, kinds, strict=True))  # fmt: skip
            fa_pc, nr_pc = 100 * fa / (2 * len(ood)), 100 * wrong / n
            print(f"{lang} {label}: not right {nr_pc:.1f} % + false acceptance {fa_pc:.1f} % "
                  f"({fa} of {2 * len(ood)}) = cost {nr_pc + fa_pc:.1f}", flush=True)  # fmt: skip
        setattr(whisper, name, shipped)


def guards(args) -> None:
    """Cost (in-domain not right + false acceptance, %) on the tuning sets of `failures` for
    each guard on taking a rescored phrase: none, a coverage of the phrase's words by the
    beams (LR_COVER at COVER_WORD_FAR), or a limit on the beam's phoneme distance to it."""
    import functools

    from dronecoach.speech.pipeline import SpeechPipeline

    d = load_dictionary()
    cache = default_cache_dir()
    whisper.RESCORE_BELOW = 0.8
    opts = PipelineOptions(recognizer="whisper", rescore="lr", threshold=0.5)
    evidence = SpeechPipeline.rescored_evidence
    for lang in args.lang:
        got = _tuning_instances(args, d, cache, lang, opts)
        inst = [(h, k, pos, c.command) for c, h, k, pos in got]
        near = [i for i, (c, *_r) in enumerate(got) if "/near/" in str(c.path)]
        p = pipeline_for(d, lang, opts)
        p_off = pipeline_for(d, lang, replace_opts(opts, rescore="off"))
        show = functools.partial(_show, lang, inst=inst, near=near)

        show("free route", p_off)
        saved = conf.LR_COVER.pop(lang, None)
        show("rescoring, no guard", p)
        for far in (0.34, 0.5, 0.67):
            conf.COVER_WORD_FAR = far
            for cover in (0.34, 0.5, 0.67, 1.0):
                conf.LR_COVER[lang] = cover
                show(f"coverage >= {cover:g} (word within {far:g})", p)
        if args.refit_guard:  # refit LR_WEIGHTS / LR_BELOW under each guard (fit_lr)
            w0, b0 = conf.LR_WEIGHTS[lang], conf.LR_BELOW[lang]
            for far, cover in [(None, None), *args.refit_guard]:
                if far is None:
                    conf.LR_COVER.pop(lang, None)
                else:
                    conf.COVER_WORD_FAR, conf.LR_COVER[lang] = far, cover
                print(f"{lang} refit with coverage {cover} (word within {far}):", flush=True)
                if fit_lr(d, lang, inst, replace_opts(opts, threshold=0.0)):
                    show("   -> refitted", p)
                else:
                    print(f"{lang}    -> rescoring not chosen under this guard", flush=True)
                conf.LR_WEIGHTS[lang], conf.LR_BELOW[lang] = w0, b0
        for per_kind, far in args.shortlists:
            w0, b0 = conf.LR_WEIGHTS[lang], conf.LR_BELOW[lang]

            def narrowed(self, hyp, kind=None, per_kind=per_kind, far=far):
                return _narrowed(self, hyp, kind, evidence, per_kind, far)

            SpeechPipeline.rescored_evidence = narrowed
            for wfar, cover in [(None, None), *args.refit_guard]:
                if wfar is None:
                    conf.LR_COVER.pop(lang, None)
                else:
                    conf.COVER_WORD_FAR, conf.LR_COVER[lang] = wfar, cover
                name = f"shortlist {per_kind} within {far:g}, coverage {cover} ({wfar})"
                print(f"{lang} {name}:", flush=True)
                if fit_lr(d, lang, inst, replace_opts(opts, threshold=0.0)):
                    show(f"   -> {name}, refitted", p)
                else:
                    print(f"{lang}    -> {name}: rescoring not chosen", flush=True)
                conf.LR_WEIGHTS[lang], conf.LR_BELOW[lang] = w0, b0
            SpeechPipeline.rescored_evidence = evidence
        conf.COVER_WORD_FAR = 0.5
        conf.LR_COVER.pop(lang, None)
        for limit in (0.3, 0.4, 0.5, 0.6, 0.7):

            def limited(self, hyp, kind=None, limit=limit):
                got = evidence(self, hyp, kind)
                dist = None if got is None else got[1][conf.LR_FEATURES.index("phone_distance")]
                return None if got is None or dist > limit else got

            SpeechPipeline.rescored_evidence = limited
            show(f"beam distance <= {limit:g}", p)
            SpeechPipeline.rescored_evidence = evidence
        if saved is not None:
            conf.LR_COVER[lang] = saved


def check(args) -> None:
    """Cost (in-domain not right + false acceptance, %) on the tuning sets of `failures` of
    the second check of sure free decodings, for each (phrases a kind K, silence floor S, rival
    margin M). Decoded once with every kind's shortlist scored (gate 1.01: a sure kind gets
    the unsure kinds' shortlist, of which its decoded phrase and the closest to the beams, K
    in all, are kept when judging, as `shortlist` scores them with CHECK_PER_KIND = K; a
    decoded phrase outside that shortlist is left unchecked here). Judged by the shipped
    `SpeechPipeline.second_check` (refuse below the floor, take the rival above the margin)."""
    import dataclasses
    import itertools

    d = load_dictionary()
    cache = default_cache_dir()
    whisper.RESCORE_BELOW = 1.01
    whisper.CHECK_PER_KIND = {}
    opts = PipelineOptions(recognizer="whisper", rescore="lr", threshold=0.5)
    for lang in args.lang:
        got = _tuning_instances(args, d, cache, lang, opts)
        p = pipeline_for(d, lang, opts)
        sure = []
        for _c, h, k, _pos in got:
            _, x = p.free_evidence(h, k) if normalize(h) else (None, None)
            sure.append(x is not None and conf.free_confidence(x, lang) >= conf.LR_BELOW[lang])

        def narrow(h, k, K, p=p):
            ds = sorted((dd, ph) for dd, c, ph in p._beam_distances(h) if kind_of(c) == k)
            own = p.free_evidence(h, k)[0].phrase
            keep = {own, *[ph for _, ph in ds if ph != own][: K - 1]}
            return dataclasses.replace(h, rescored=tuple((ph, v) for ph, v in h.rescored
                                                         if ph in keep))  # fmt: skip

        base = cost(p, [(h, k, pos, c.command) for c, h, k, pos in got])
        print(f"{lang}: {sum(sure)} of {len(got)} tuning instances sure (free confidence >= "
              f"{conf.LR_BELOW[lang]:g}); shipped rule: not right {base[0]:.1f} %, false "
              f"acceptance {base[2]:.1f} %: cost {base[0] + base[2]:.1f}", flush=True)  # fmt: skip
        results = []
        for K in (1, 2, 3, 6):
            whisper.CHECK_PER_KIND[lang] = K
            inst = [(narrow(h, k, K) if s else h, k, pos, c.command)
                    for (c, h, k, pos), s in zip(got, sure, strict=True)]  # fmt: skip
            grid = itertools.product((-np.inf, 0, 1, 1.5, 2, 2.5, 3, 4), (np.inf, 2, 1, 0.5, 0))
            for floor, margin in grid:
                conf.CHECK_SILENCE[lang], conf.CHECK_MARGIN[lang] = floor, margin
                c = cost(p, inst)
                results.append((round(c[0] + c[2], 6), K, floor, margin, c))
        results.sort(key=lambda r: (r[0], r[1]))
        for tot, K, floor, margin, c in results[:10]:
            print(f"{lang} check {K} a kind, silence >= {floor:g}, margin <= {margin:g}: not "
                  f"right {c[0]:.1f} % (rejected {c[1]:.1f}), false acceptance {c[2]:.1f} %: "
                  f"cost {tot:.1f}", flush=True)  # fmt: skip
        whisper.CHECK_PER_KIND.pop(lang, None)
        conf.CHECK_SILENCE.pop(lang, None)
        conf.CHECK_MARGIN.pop(lang, None)


def _narrowed(self, hyp, kind=None, evidence=None, per_kind=3, far=0.9):
    """`rescored_evidence` as if the shortlist had been `per_kind` phrases a kind whose
    closest phrase is within `far` (a subset of the decoded, wider, shortlist)."""
    import dataclasses

    from dronecoach.speech.dictionary import KINDS

    dists = self._beam_distances(hyp)
    keep: set[str] = set()
    for k in KINDS:
        mine = sorted((dd, ph) for dd, cmd, ph in dists if kind_of(cmd) == k)
        if mine and mine[0][0] <= far:
            keep |= {ph for _, ph in mine[:per_kind]}
    kept = tuple((ph, v) for ph, v in hyp.rescored if ph in keep)
    return evidence(self, dataclasses.replace(hyp, rescored=kept), kind)


def _show(lang, name, pipe, inst, near) -> None:
    """One line of `guards`: cost on the instances, false acceptance on the near-domain ones."""
    c = cost(pipe, inst)
    fa_near = 100 * np.mean([pipe.judge(inst[i][0], inst[i][1]).command is not None for i in near])
    print(f"{lang} {name}: not right {c[0]:.1f} % (rejected {c[1]:.1f}), false acceptance "
          f"{c[2]:.1f} % (near-domain {fa_near:.1f}): cost {c[0] + c[2]:.1f}", flush=True)  # fmt: skip


def replace_opts(opts, **kw):
    from dataclasses import replace

    return replace(opts, **kw)


def _why(p, h, k) -> str:
    """'rescored' when the rescoring's phrase was taken for this judgement."""
    u = p.judge(h, k)
    free = pipeline_for(p.dictionary, p.lang, p.options.__class__(
        **{**p.options.__dict__, "rescore": "off"}))  # fmt: skip
    return "rescored" if free.judge(h, k).command != u.command else "free"


def rescore_cost(langs: list[str]) -> None:
    """What the rescoring adds to a clip's CPU (nothing cached; a warm-up decode first)."""
    d = load_dictionary()
    root = default_cache_dir() / f"corpus-{d.digest()}-seed0"
    if not all((root / snr_dir(40.0) / lg).is_dir() for lg in langs):
        build_corpus(root, d, langs, (40.0,), 0)
    for lang in langs:
        clips = load_clip_set(root / snr_dir(40.0), d, [lang]).clips[::4]
        ood = ev.rejection_clips(lang, "tuning")[0][::2]
        both = clips + ood
        kinds = [kind_of(c.command) for c in clips] + ["action"] * len(ood)
        for rep in range(2):
            for mode in ("off", "lr"):
                opts = PipelineOptions(recognizer="whisper", rescore=mode)
                p = pipeline_for(d, lang, opts)
                p.hear_many([both[0].samples], [None])  # warm-up: the model load
                if mode == "lr" and rep == 0:
                    t = time.process_time()
                    p.recognizer.silence_scores([ph for _, ph in d.entries(lang)])
                    print(f"{lang}: silence scores of all {len(d.entries(lang))} phrases, once "
                          f"per process: {time.process_time() - t:.2f} s", flush=True)  # fmt: skip
                t = time.process_time()  # the command clips, then the rejection clips
                out = recognize_clips(clips, d, opts, None, kinds=kinds[: len(clips)])
                t_cmd = time.process_time() - t
                out += recognize_clips(ood, d, opts, None, kinds=kinds[len(clips) :])
                ms = 1000 * (time.process_time() - t) / len(both)
                n = sum(bool(h.rescored) for h, _ in out)
                slow = [sum(h.slowed is not None for h, _ in part)
                        for part in (out[: len(clips)], out[len(clips) :])]  # fmt: skip
                print(f"{lang} rescore={mode} round {rep + 1}: {len(clips)} tuning + {len(ood)} "
                      f"rejection clips, {ms:.0f} ms CPU per clip, {n} rescored, {slow[0]} + "
                      f"{slow[1]} heard again slowed; the command clips alone "
                      f"{1000 * t_cmd / len(clips):.0f} ms", flush=True)  # fmt: skip


VERDICT_THRESHOLDS = (0.0, 0.5)  # the report's (curves from threshold 0) and the default


def verdicts(args) -> None:
    """Every instance of the tuning and held-out sets judged as shipped, written one JSON
    line each: set, clip, kind, threshold, and the verdict (command, phrase, confidence to
    6 places, reason) with a digest of the hypothesis. Judged as the set's kind and as no
    kind (`teach` and `listen` without --kind), at VERDICT_THRESHOLDS."""
    import hashlib
    import json
    from pathlib import Path

    from dronecoach.speech import protocol as pr

    d = load_dictionary()
    cache = default_cache_dir()
    t0, c0 = time.time(), time.process_time()
    sets, skipped = pr.build_sets(
        d, args.lang, cache, tuple(args.snr), args.conditions_every, None, "whisper",
        args.held_out_every, args.every, Path(args.human) if args.human else None,
        args.human_every, args.human_offset,
    )  # fmt: skip
    opts = PipelineOptions(recognizer="whisper")
    for lang in args.lang:
        near = ev.near_domain_clips(lang)
        both = [c for c in near for _ in (0, 1)]
        s = pr.Decoded("rejection (tuning near-domain)", lang, False, both,
                       ["action", "evaluation"] * len(near), recognizer="whisper")  # fmt: skip
        s.hyps = [h for h, _ in recognize_clips(both, d, opts, cache, kinds=s.kinds)]
        sets.append(s)
    print(f"decoded in {time.time() - t0:.0f} s ({time.process_time() - c0:.0f} CPU-s); "
          f"skipped voices: {skipped}", flush=True)  # fmt: skip
    n = 0
    with open(args.verdicts, "w", encoding="utf-8") as f:
        for s in sets:
            for c, h, k in zip(s.clips, s.hyps, s.kinds, strict=True):
                digest = hashlib.sha256(json.dumps(h.to_json()).encode()).hexdigest()[:16]
                for t in VERDICT_THRESHOLDS:
                    p = pipeline_for(d, s.lang, replace_opts(opts, threshold=t))
                    for kind in (k, None):
                        u = p.judge(h, kind)
                        f.write(json.dumps({
                            "set": s.name, "lang": s.lang, "clip": _below(c.path, cache), "kind": kind,
                            "threshold": t, "command": u.command, "phrase": u.phrase,
                            "confidence": round(u.confidence, 6), "reason": u.reason,
                            "hyp": digest,
                        }, ensure_ascii=False) + "\n")  # fmt: skip
                        n += 1
    print(f"{n} verdicts -> {args.verdicts}")
    verdict_summary(args.verdicts)
    verdict_digest(args.verdicts)


def _truth(clip: str) -> str:
    """The command a verdict's clip says ("" for a rejection clip): its folder's name, or for
    a real human prompt of a command word, `evaluation.HUMAN_COMMANDS`'."""
    if clip.startswith("human/"):
        return ev.HUMAN_COMMANDS.get(clip.removeprefix("human/"), "")
    return clip.rsplit("/", 2)[-2]


def verdict_summary(path: str, threshold: float = 0.5) -> None:
    """Each set's figure in a --verdicts file at `threshold`: correct (in-domain sets) or
    rejected (rejection sets), judged as the set's kind (a voice experiment's channel; a
    rejection clip as an action and as an evaluation, each half a clip) and as no kind
    (`listen` without --kind, `teach`: once a clip), with the 95 % Wilson interval over
    the set's distinct clips; a rejection set also as actions alone and as evaluations alone
    (`teach --advice actions|evaluations`). What the README's Whisper tables and
    docs/teach.md give, from the file alone."""
    import json

    from dronecoach.speech import protocol as pr

    sets: dict[tuple[str, str], dict[str, dict]] = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            v = json.loads(line)
            if v["threshold"] != threshold:
                continue
            rows = sets.setdefault((v["lang"], v["set"]), {"kind": {}, "none": {}})
            ood = v["set"].startswith("rejection")
            good = v["command"] is None if ood else v["command"] == _truth(v["clip"])
            if v["kind"] is None:
                rows["none"][v["clip"]] = good  # a rejection clip's twice: the same verdict
            else:
                rows["kind"].setdefault(v["clip"], []).append(good)
                rows.setdefault(v["kind"], {})[v["clip"]] = good
    for (lang, name), rows in sets.items():
        clips = len(rows["kind"])
        what = "rejected" if name.startswith("rejection") else "correct"

        def share(judged: dict, n: int = clips) -> str:
            ok = sum(sum(g) / len(g) if isinstance(g, list) else g for g in judged.values())
            lo, hi = pr.wilson(ok, n)
            return f"{100 * ok / max(1, n):.1f} % ({lo:.1f}-{hi:.1f})"

        line = (f"{lang} {name}: {clips} clips, {what} at {threshold:g} as its kind "
                f"{share(rows['kind'])}, as no kind {share(rows['none'])}")  # fmt: skip
        if what == "rejected":  # what a session taking one kind gets (teach --advice)
            line += "; as actions " + share(rows.get("action", {}))
            line += ", as evaluations " + share(rows.get("evaluation", {}))
        print(line, flush=True)


def verdict_digest(path: str) -> None:
    """sha256 (16 hex digits) of each set's verdicts (every field but the clip's cache root,
    in the file's order) and of the file's: equal digests = the same judgements and the same
    hypotheses' numbers (the `hyp` digest), on another machine too."""
    import hashlib
    import json

    sets: dict[tuple[str, str], hashlib._Hash] = {}
    whole, count = hashlib.sha256(), {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            v = json.loads(line)
            v["clip"] = _cache_relative(v["clip"])
            b = json.dumps(v, sort_keys=True, ensure_ascii=False).encode()
            key = (v["lang"], v["set"])
            sets.setdefault(key, hashlib.sha256()).update(b)
            count[key] = count.get(key, 0) + 1
            whole.update(b)
    for (lang, name), h in sets.items():
        print(f"digest {lang} {name} ({count[lang, name]} verdicts): {h.hexdigest()[:16]}")
    print(f"digest {path}: {whole.hexdigest()[:16]}")


def _below(path, root) -> str:
    """A clip's path below the cache folder where it lies there (two caches compare)."""
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


def _cache_relative(clip: str) -> str:
    """A verdict's clip path from its corpus folder on (another machine's cache root cut)."""
    import re

    return re.sub(r"^.*/(corpus-[^/]+/)", r"\1", clip)


def same_verdicts(a: str, b: str) -> None:
    """How many verdicts of two --verdicts files agree (keyed by set, clip, kind and
    threshold; corpus clips by their path below the cache folder); each one that differs is
    printed."""
    import json

    def load(path):
        out = {}
        with open(path, encoding="utf-8") as f:
            for line in f:
                v = json.loads(line)
                clip = _cache_relative(v["clip"])
                out[(v["set"], v["lang"], clip, v["kind"], v["threshold"])] = v
        return out

    va, vb = load(a), load(b)
    keys = va.keys() & vb.keys()
    fields = ("command", "phrase", "confidence", "reason")
    differ = [k for k in sorted(keys, key=repr) if any(va[k][f] != vb[k][f] for f in fields)]
    hyps = sum(va[k]["hyp"] != vb[k]["hyp"] for k in keys)
    for k in differ:
        print("differs:", k, {f: (va[k][f], vb[k][f]) for f in fields if va[k][f] != vb[k][f]})
    print(f"{len(keys)} verdicts in both ({len(va) - len(keys)} only in {a}, "
          f"{len(vb) - len(keys)} only in {b}); {len(differ)} differ; "
          f"{hyps} with another hypothesis digest")  # fmt: skip


def rescore_breakdown(langs: list[str]) -> None:
    """`WhisperRecognizer.decode_many` with rescoring and the check, stage by stage, on the
    --rescore-cost clips (nothing cached; model load and silence scores before the clock):
    CPU per clip, user and kernel (sys) apart, and the align rows a clip."""
    import resource

    import ctranslate2

    from dronecoach.speech.dictionary import KINDS, normalize_text
    from dronecoach.speech.recognizer import Hypothesis

    def now():
        u = resource.getrusage(resource.RUSAGE_SELF)
        return np.array([u.ru_utime, u.ru_stime])

    d = load_dictionary()
    root = default_cache_dir() / f"corpus-{d.digest()}-seed0"
    if not all((root / snr_dir(40.0) / lg).is_dir() for lg in langs):
        build_corpus(root, d, langs, (40.0,), 0)
    stages = ("features", "encoder", "beam search", "shortlist", "align rescored",
              "align checked", "judge")  # fmt: skip
    for lang in langs:
        clips = load_clip_set(root / snr_dir(40.0), d, [lang]).clips[::4]
        ood = ev.rejection_clips(lang, "tuning")[0][::2]
        both = [c.samples for c in clips + ood]
        p = pipeline_for(d, lang, PipelineOptions(recognizer="whisper", rescore="lr"))
        r = p.recognizer
        r.silence_scores([ph for _, ph in d.entries(lang)])
        p.hear_many([both[0]], [None])
        prompt, tok, model = r._prompt_tokens, r._tokenizer, r._model.model
        per_kind, far = r.shortlist_size
        for rep in range(2):
            t = dict.fromkeys(stages, np.zeros(2))
            rows = {"align rescored": 0, "align checked": 0}
            other = 0  # rows of in-domain clips scoring the kind the clip is not judged as
            start = now()
            for i in range(0, len(both), whisper.BATCH):
                chunk = [p.check(c) for c in both[i : i + whisper.BATCH]]
                a = now()
                feats = np.stack([r._features(c) for c in chunk])
                b = now()
                e = r._encode(feats)
                c = now()
                res = model.generate(
                    ctranslate2.StorageView.from_array(e),
                    [prompt] * len(chunk), beam_size=whisper.BEAM, num_hypotheses=whisper.BEAM,
                    max_length=len(prompt) + whisper.MAX_NEW_TOKENS, return_scores=True,
                    return_no_speech_prob=True, suppress_blank=True, sampling_temperature=1.0,
                    sampling_topk=1,
                )  # fmt: skip
                hyps = []
                for x, rr in zip(chunk, res, strict=True):
                    texts = [tok.decode([q for q in s if q < tok.eot]).strip()
                             for s in rr.sequences_ids]  # fmt: skip
                    hyps.append(Hypothesis(
                        texts[0] if texts else "", tuple(texts[1:]), lang, frames=len(x) // 160,
                        logprob=float(rr.scores[0]) if rr.scores else None,
                        no_speech=float(rr.no_speech_prob),
                    ))  # fmt: skip
                g = now()
                lists = {"align rescored": [], "align checked": []}
                for j, h in enumerate(hyps):  # `SpeechPipeline.shortlist`, its two parts apart
                    said = kind_of(clips[i + j].command) if i + j < len(clips) else None
                    unsure, sure = [], []
                    if normalize_text(h.text):
                        dists = p._beam_distances(h)
                        for kind in KINDS:
                            m, x = p.free_evidence(h, kind)
                            if x is None:
                                continue
                            mine = sorted((dd, q) for dd, cmd, q in dists if kind_of(cmd) == kind)
                            before = len(unsure) + len(sure)
                            if conf.free_confidence(x, lang) >= r.gate:
                                others = [q for _, q in mine if q != m.phrase]
                                sure += [m.phrase, *others[: r.check_size - 1]]
                            elif mine and mine[0][0] <= far:
                                unsure += [q for _, q in mine[:per_kind]]
                            if said is not None and kind != said:
                                other += len(unsure) + len(sure) - before
                    lists["align rescored"].append(unsure)
                    lists["align checked"].append(sure)
                s_ = now()
                spent = {}
                for name, ls in lists.items():
                    a2 = now()
                    js = [j for j, ph in enumerate(ls) for _ in ph]
                    flat = [q for ph in ls for q in ph]
                    n = feats.shape[-1]
                    frames = [min(n, max(1, len(chunk[j]) // 160)) for j in js]
                    r._align_scores(e, js, flat, frames)
                    r.silence_scores(flat)
                    rows[name] += len(flat)
                    spent[name] = now() - a2
                j0 = now()
                for h in hyps:
                    for k in KINDS:
                        p.judge(h, k)
                j1 = now()
                for name, v in (
                    ("features", b - a),
                    ("encoder", c - b),
                    ("beam search", g - c),
                    ("shortlist", s_ - g),
                    ("judge", j1 - j0),
                    *spent.items(),
                ):
                    t[name] = t[name] + v  # fmt: skip
            n = len(both)
            total = now() - start
            print(f"{lang} round {rep + 1} ({len(clips)} tuning + {len(ood)} rejection clips): "
                  f"CPU per clip {1000 * total.sum() / n:.0f} ms (sys {1000 * total[1] / n:.0f}); "
                  + "; ".join(f"{k} {1000 * v.sum() / n:.0f} (sys {1000 * v[1] / n:.0f})"
                              for k, v in t.items())
                  + f"; align rows a clip: rescored {rows['align rescored'] / n:.2f}, "
                  f"checked {rows['align checked'] / n:.2f}, of which for the kind an in-domain "
                  f"clip is not judged as {other / n:.2f}", flush=True)  # fmt: skip


def fit(d, lang, p, clips, hyps, ood, hyps_ood) -> None:
    xs, ys = [], []
    sets = [(c, h, kind_of(c.command), True) for c, (h, _) in zip(clips, hyps, strict=True)]
    for kind in ("action", "evaluation"):
        sets += [(c, h, kind, False) for c, (h, _) in zip(ood, hyps_ood, strict=True)]
    for c, h, k, pos in sets:
        if not h.text.strip():
            continue
        m, x = p.free_evidence(h, k)
        if x is None:
            continue
        xs.append(x)
        ys.append(pos and m.command == c.command)
    w = conf.fit(xs, ys, conf.FREE_L2, conf.FREE_SIGNS)
    print(f"   weights {lang}: {w}")
    # threshold minimising FR + FA on the same tuning sets
    conf.FREE_WEIGHTS[lang] = w
    best = (9e9, 0.5)
    for t in np.round(np.linspace(0.05, 0.95, 91), 2):
        fr = fa = n_in = n_out = 0
        for _, h, k, pos in sets:
            u = p.judge(h, k)
            ok = u.command is not None and u.confidence >= t
            if pos:
                n_in += 1
                fr += not ok
            else:
                n_out += 1
                fa += ok
        cost = fr / max(1, n_in) + fa / max(1, n_out)
        if cost < best[0] - 1e-12:
            best = (cost, float(t))
    t = best[1]
    print(
        f"   threshold {t:g} (FR+FA {100 * best[0]:.1f}); bias shift {-math.log(t / (1 - t)):.4f}"
    )


if __name__ == "__main__":
    main()
