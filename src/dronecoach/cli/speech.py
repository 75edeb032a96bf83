"""Sub-commands of the voice channel: `corpus build`, `listen`, `speech-report`."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from dronecoach.cli.progress import rich_progress
from dronecoach.errors import UserError


def _corpus_build(args: argparse.Namespace) -> int:
    from dronecoach.speech.corpus import BASE_SNR, build_corpus
    from dronecoach.speech.dictionary import load_dictionary

    d = load_dictionary(args.dictionary)
    with rich_progress() as progress:
        sets = build_corpus(
            Path(args.out), d, args.lang, args.snr or [BASE_SNR], args.seed,
            lambda done, total: progress("synthesising", done, total), args.speakers,
        )  # fmt: skip
    for s in sets:
        print(f"wrote {s}")
    return 0


def _expand(paths: list[str]) -> list[Path]:
    """Files named, and every audio file (any format the reader decodes) under folders."""
    from dronecoach.speech.audio import audio_suffixes, is_audio_file

    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(f for f in p.rglob("*") if is_audio_file(f))
            if not found:
                kinds = " ".join(sorted(audio_suffixes()))
                raise UserError(f"folder {p} holds no audio files ({kinds})")
            out.extend(found)
        elif p.exists():
            out.append(p)
        else:
            raise UserError(f"audio file {p} does not exist")
    return out


def _listen(args: argparse.Namespace) -> int:
    """Every file through the speech pipeline; a bad file is reported (stderr, and a JSON
    row with its `error`) and the others go on, unless --strict (stop at the first: exit 2).
    Exit 1 when some file was bad, 0 when all were heard."""
    from dronecoach.speech.audio import decode_audio
    from dronecoach.speech.dictionary import load_dictionary
    from dronecoach.speech.pipeline import PipelineOptions, SpeechPipeline

    d = load_dictionary(args.dictionary)
    if args.lang is not None:
        d.require(args.lang)
    options = PipelineOptions(
        args.mode, args.matcher, args.threshold, args.max_seconds, recognizer=args.recognizer
    )
    files = _expand(args.paths)
    pipelines: dict[str, SpeechPipeline] = {}
    bad = 0
    tally: dict[tuple[str, str], list[int]] = {}  # (lang, command) -> [clips, right, rejected]
    wrong_lang: list[Path] = []
    try:
        for path in files:
            lang = args.lang or _lang_of(path, d.languages)
            guessed = args.lang is None and lang not in Path(path).parts[:-1]
            try:
                samples = decode_audio(path, args.max_seconds)
            except UserError as exc:
                if args.strict:
                    raise
                bad += 1
                _print_bad(path, str(exc), args)
                continue
            if lang not in pipelines:
                pipelines[lang] = SpeechPipeline(d, lang, options)
            u = pipelines[lang].understand(samples, args.kind)
            _print_understanding(path, lang, u, args)
            _count(tally, path, lang, u)
            if guessed and u.command is None and len(u.phonemes.split()) >= 4:
                wrong_lang.append(path)  # speech sounds, but no phrase of this language
        if not args.json:
            _print_accuracy(tally)
    except BrokenPipeError:  # `listen ... | head`: the reader left, not an error
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - keeps interpreter exit quiet
        return 0
    if wrong_lang:
        others = [x for x in d.languages if x != "en"]
        print(
            f"hint: {len(wrong_lang)} clip(s) had speech sounds but were rejected as English "
            f"(the default); if they are in another language, give it: "
            f"--lang {' or --lang '.join(others)}"
            " (or lay the clips out as LANG/COMMAND/)",
            file=sys.stderr,
        )
    if bad:
        print(f"{bad} of {len(files)} file(s) could not be used (see above)", file=sys.stderr)
    return 1 if bad else 0


def _count(tally: dict, path: Path, lang: str, u) -> None:
    """Count a clip whose folder names its command (LANG/COMMAND/clip) against that command."""
    from dronecoach.speech.dictionary import COMMANDS

    meant = Path(path).parent.name
    if meant not in COMMANDS:
        return
    row = tally.setdefault((lang, meant), [0, 0, 0])
    row[0] += 1
    row[1] += u.command == meant
    row[2] += u.command is None


def _print_accuracy(tally: dict) -> None:
    """Per language and command: clips, share heard as the folder's command, share rejected."""
    if not tally:
        return
    print("\naccuracy per command (the folder names the command meant):")
    print(f"{'lang':<5} {'command':<12} {'clips':>5} {'correct':>8} {'rejected':>9}")
    for lang in dict.fromkeys(k[0] for k in tally):
        rows = [(c, v) for (lg, c), v in tally.items() if lg == lang]
        for cmd, (n, right, rejected) in rows:
            print(
                f"{lang:<5} {cmd:<12} {n:>5} {100 * right / n:>7.1f}% {100 * rejected / n:>8.1f}%"
            )
        n = sum(v[0] for _, v in rows)
        right = sum(v[1] for _, v in rows)
        rejected = sum(v[2] for _, v in rows)
        print(f"{lang:<5} {'all':<12} {n:>5} {100 * right / n:>7.1f}% {100 * rejected / n:>8.1f}%")


def _lang_of(path: Path, languages) -> str:
    """The language of a clip laid out LANG/COMMAND/*.wav (nearest such folder), else "en"."""
    return next((part for part in reversed(Path(path).parts[:-1]) if part in languages), "en")


def _print_bad(path: Path, message: str, args: argparse.Namespace) -> None:
    print(f"skipped: {message}", file=sys.stderr)
    if args.json:
        print(json.dumps({"path": str(path), "command": None, "error": message}))
    sys.stdout.flush()


def _print_understanding(path: Path, lang: str, u, args: argparse.Namespace) -> None:
    if args.json:
        print(json.dumps({"path": str(path), "lang": lang, **u.to_json()}, ensure_ascii=False))
    else:
        got = u.command or f"(rejected: {u.reason})"
        dist = "-" if u.distance is None else f"{u.distance:.2f}"
        heard = f"{u.text!r} (slowed)" if u.slowed else repr(u.text)
        print(f"{path}: heard {heard} [{u.phonemes}] -> {got} (phrase {u.phrase!r}, "
              f"phoneme distance {dist}, confidence {u.confidence:.2f})")  # fmt: skip
    sys.stdout.flush()


def _speech_report(args: argparse.Namespace) -> int:
    from dronecoach.speech.config import default_cache_dir
    from dronecoach.speech.corpus import build_corpus, load_clip_set, snr_dir
    from dronecoach.speech.dictionary import load_dictionary
    from dronecoach.speech.harness import evaluate_clips
    from dronecoach.speech.report import write_report

    d = load_dictionary(args.dictionary)
    cache = Path(args.cache_dir) if args.cache_dir else default_cache_dir()
    langs = args.lang or list(d.languages)
    with rich_progress() as progress:
        if args.corpus is None:
            root = cache / f"corpus-{d.digest()}-seed0"
            missing = [
                s for s in args.snr if not all((root / snr_dir(s) / lg).is_dir() for lg in langs)
            ]
            if missing:
                build_corpus(
                    root, d, langs, missing, 0, lambda a, b: progress("synthesising", a, b)
                )
            sets = {f"{s:g} dB": root / snr_dir(s) for s in args.snr}
        else:
            root = Path(args.corpus)
            subs = sorted(p for p in root.glob("snr*") if p.is_dir()) if root.is_dir() else []
            sets = {p.name.removeprefix("snr") + " dB": p for p in subs} or {"recorded": root}
            if not args.lang:  # the languages the recordings are in, not every dictionary one
                first = next(iter(sets.values()))
                found = (
                    [lg for lg in d.languages if (first / lg).is_dir()] if first.is_dir() else []
                )
                langs = found or langs
        runs, open_runs = {}, {}
        for noise, folder in sets.items():
            clips = load_clip_set(folder, d, langs, args.on_bad_audio).clips
            for rec, mode, matcher in _decodings(args):
                res = evaluate_clips(
                    clips, d, mode, matcher, args.threshold, cache, progress, recognizer=rec
                )
                res0 = evaluate_clips(clips, d, mode, matcher, 0.0, cache, recognizer=rec)
                label = mode if rec == "pocketsphinx" else rec
                for lang in langs:
                    key = (lang, noise, label, matcher)
                    runs[key] = [r for r in res if r.clip.lang == lang]
                    open_runs[key] = [r for r in res0 if r.clip.lang == lang]
    path = write_report(runs, d, Path(args.out), _command_line(args), open_runs)
    if args.protocol:
        from dronecoach.speech import protocol
        from dronecoach.speech.evaluation import HELD_OUT
        from dronecoach.speech.report import write_protocol_report

        plangs = [lg for lg in langs if lg in HELD_OUT]
        psets, skipped = [], []
        with rich_progress() as progress:
            for rec in dict.fromkeys(_resolved(r) for r in args.recognizer):
                got, skip = protocol.build_sets(d, plangs, cache, progress=progress, recognizer=rec)
                psets += got
                skipped += skip
        extra = write_protocol_report(psets, d, Path(args.out), args.threshold, skipped)
        path.write_text(path.read_text("utf-8") + "\n" + "\n".join(extra), "utf-8")
    print(path.read_text("utf-8"))
    return 0


def _resolved(recognizer: str) -> str:
    from dronecoach.speech.pipeline import AUTO

    return AUTO if recognizer == "auto" else recognizer


def _decodings(args: argparse.Namespace) -> list[tuple[str, str, str]]:
    """(recogniser, pocketsphinx mode, matcher) of each corpus table row: pocketsphinx in
    every --modes with both matchers; Whisper (free) with the phoneme matcher."""
    out: list[tuple[str, str, str]] = []
    for rec in dict.fromkeys(_resolved(r) for r in args.recognizer):
        if rec == "pocketsphinx":
            out += [(rec, m, mt) for m in args.modes for mt in ("text", "phoneme")]
        else:
            out.append((rec, "grammar", "phoneme"))
    return out


def _command_line(args: argparse.Namespace) -> str:
    """The speech-report invocation, rebuilt from its arguments (for the report header)."""
    parts = ["dronecoach speech-report", f"--out {args.out}"]
    if args.corpus:
        parts.append(f"--corpus {args.corpus}")
    else:  # --snr only shapes the synthesised corpus
        parts.append("--snr " + " ".join(f"{s:g}" for s in args.snr))
    parts.append("--modes " + " ".join(args.modes))
    if args.lang:
        parts.append("--lang " + " ".join(args.lang))
    parts.append("--recognizer " + " ".join(args.recognizer))
    parts.append(f"--threshold {args.threshold:g}")
    if not args.protocol:
        parts.append("--no-protocol")
    if args.dictionary:
        parts.append(f"--dictionary {args.dictionary}")
    return " ".join(parts)


def _unit(text: str) -> float:
    v = float(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"{text} is not within 0..1")
    return v


def _positive(text: str) -> float:
    v = float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{text} is not a positive number")
    return v


# Cheap constants (kept here so that `--help` imports no numpy/pocketsphinx).
DEFAULT_THRESHOLD = 0.5
DEFAULT_MAX_SECONDS = 10.0
RECOGNIZERS = ("pocketsphinx", "whisper", "auto")
DEFAULT_RECOGNIZER = "auto"


def add_recognizer_option(p: argparse.ArgumentParser, many: bool = False) -> None:
    """`--recognizer` (one, or several to compare side by side)."""
    help_ = (
        "pocketsphinx (grammar + phone loop), whisper (Whisper base, free transcription "
        "matched by phonemes) or auto (the measured best, docs/voice.md; default)"
    )
    if many:
        p.add_argument("--recognizer", nargs="+", choices=RECOGNIZERS,
                       default=[DEFAULT_RECOGNIZER], help=help_ + "; several: side by side")  # fmt: skip
    else:
        p.add_argument("--recognizer", choices=RECOGNIZERS, default=DEFAULT_RECOGNIZER, help=help_)


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Register `corpus`, `listen` and `speech-report`."""

    corpus = sub.add_parser("corpus", help="recordings of the commands")
    csub = corpus.add_subparsers(dest="corpus_command", required=True, metavar="ACTION")
    build = csub.add_parser("build", help="synthesise a corpus with espeak-ng (offline)")
    build.add_argument("--out", default="corpus", help="output folder (default: ./corpus)")
    build.add_argument("--snr", type=float, nargs="+", default=None,
                       help="noise levels in dB SNR, one snrN/ clip set each (default: 40)")  # fmt: skip
    build.add_argument("--seed", type=int, default=0)
    build.add_argument("--lang", nargs="+", default=None, help="languages (default: all)")
    build.add_argument("--dictionary", default=None, help="extra dictionary TOML")
    build.add_argument("--speakers", type=int, default=None, help="first N speakers only")
    build.set_defaults(func=_corpus_build)

    listen = sub.add_parser(
        "listen",
        help="what the recogniser hears in recordings",
        description="Decode each recording and say which command it is taken for, with the "
        "recognised text, the phone hypothesis, the matched phrase, its phoneme distance and "
        "the acoustic confidence; a rejected utterance gives command null and a reason.",
    )
    listen.add_argument(
        "paths", nargs="+", metavar="PATH",
        help="audio files (.wav .flac .ogg .mp3 ...) or folders of them",
    )  # fmt: skip
    listen.add_argument(
        "--lang", default=None,
        help="language of the clips (default: from a LANG/COMMAND/ folder in the path, else en)",
    )  # fmt: skip
    listen.add_argument(
        "--kind", choices=("action", "evaluation"), default=None,
        help="only commands of this kind (default: actions and evaluations)",
    )  # fmt: skip
    listen.add_argument("--mode", choices=("grammar", "free"), default="grammar",
                        help="grammar of the phrases, or the free language model (default grammar)")  # fmt: skip
    listen.add_argument("--matcher", choices=("phoneme", "text"), default="phoneme",
                        help="match the recognised text by phonemes or letters (default phoneme)")  # fmt: skip
    listen.add_argument("--threshold", type=_unit, default=DEFAULT_THRESHOLD,
                        help=f"minimum acoustic confidence (default {DEFAULT_THRESHOLD:g})")  # fmt: skip
    listen.add_argument("--max-seconds", type=_positive, default=DEFAULT_MAX_SECONDS,
                        help=f"longest utterance accepted (default {DEFAULT_MAX_SECONDS:g} s)")  # fmt: skip
    listen.add_argument("--strict", action="store_true",
                        help="stop at the first bad file (default: report it, go on)")  # fmt: skip
    add_recognizer_option(listen)
    listen.add_argument("--dictionary", default=None, help="extra dictionary TOML")
    listen.add_argument("--json", action="store_true", help="one JSON object per line")
    listen.set_defaults(func=_listen)

    rep = sub.add_parser(
        "speech-report",
        help="accuracy of the voice pipeline on a corpus",
        description="Command accuracy, rejections and confusion matrices on a corpus (default: "
        "the synthesised espeak-ng one), then the held-out, conditions and rejection protocol "
        "with its threshold curves; writes report.md, results.json and figures to --out.",
    )
    rep.add_argument("--corpus", default=None,
                     help="recordings LANG/COMMAND/*.wav or a built corpus (default: synthesised)")  # fmt: skip
    rep.add_argument("--out", required=True, metavar="DIR", help="report folder")
    rep.add_argument("--snr", type=float, nargs="+", default=[40.0, 20.0, 10.0],
                     help="noise levels of the synthesised corpus (default: 40 20 10)")  # fmt: skip
    rep.add_argument("--modes", nargs="+", choices=("grammar", "free"), default=["grammar"],
                     help="decoding modes of the corpus table (default: grammar; free is slow)")  # fmt: skip
    rep.add_argument("--lang", nargs="+", default=None,
                     help="languages (default: those of --corpus, else the dictionary's)")  # fmt: skip
    rep.add_argument("--threshold", type=_unit, default=DEFAULT_THRESHOLD,
                     help=f"minimum acoustic confidence (default {DEFAULT_THRESHOLD:g})")  # fmt: skip
    add_recognizer_option(rep, many=True)
    rep.add_argument("--dictionary", default=None, help="extra dictionary TOML")
    rep.add_argument("--cache-dir", default=None, help="decoding cache (default: DRONECOACH_CACHE)")
    rep.add_argument("--on-bad-audio", choices=("skip", "error"), default="skip",
                     help="report a bad file and go on, or stop (default skip)")  # fmt: skip
    rep.add_argument(
        "--no-protocol", dest="protocol", action="store_false",
        help="skip the held-out / conditions / rejection protocol (default: run it for en, es)",
    )  # fmt: skip
    rep.set_defaults(func=_speech_report)
