"""The voice channel: every clip of the configured corpus decoded once, compiled to a table.

For each intended command the table holds one entry per clip of that command (in the
configured language(s) and noise level): the index the speech pipeline
(`dronecoach.speech.pipeline`, the same code path as `listen`) made of it, or NOTHING (-1)
when it rejected the clip. The engine's uniform draw then picks a recording at random.
Decoding and its cache are speech's (`dronecoach.speech.harness`: keyed by clip content hash,
the recogniser and its model, mode, decoder options, dictionary, expected kind); matching and
confidence are re-run on every build (well under 1 ms per clip) so threshold or matcher
changes need no decoding. The channel only builds its table from the results.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path

from dronecoach.channels import NOTHING, ChannelTable, TableChannel
from dronecoach.core.actions import Action, Evaluation
from dronecoach.errors import UserError
from dronecoach.speech.config import VoiceChannelConfig, default_cache_dir
from dronecoach.speech.corpus import BASE_SNR, Clip, build_corpus, load_clip_set, snr_dir
from dronecoach.speech.dictionary import Dictionary, index_of, kind_of, load_dictionary
from dronecoach.speech.harness import ClipResult, evaluate_clips
from dronecoach.speech.pipeline import PipelineOptions

Progress = Callable[[str, int, int], None]


def channel_table(results: Iterable[ClipResult]) -> ChannelTable:
    """Deliveries per intended command: one entry per clip (NOTHING when rejected)."""
    actions: list[list[int]] = [[] for _ in Action]
    evaluations: list[list[int]] = [[] for _ in Evaluation]
    for r in results:
        got = NOTHING if r.command is None else index_of(r.command)
        rows = actions if kind_of(r.clip.command) == "action" else evaluations
        rows[index_of(r.clip.command)].append(got)
    missing = [Action(i).name.lower() for i, r in enumerate(actions) if not r] + [
        Evaluation(i).name.lower() for i, r in enumerate(evaluations) if not r
    ]
    if missing:
        raise UserError(f"the corpus has no usable recording of: {', '.join(missing)}")
    return ChannelTable.from_lists(actions, evaluations)


def _resolve(path: Path | None, base_dir: Path) -> Path | None:
    return None if path is None else (path if path.is_absolute() else base_dir / path)


def channel_languages(cfg: VoiceChannelConfig, dictionary: Dictionary) -> list[str]:
    if cfg.language == "mix":
        return list(dictionary.languages)
    dictionary.require(cfg.language)
    return [cfg.language]


def load_clips(
    cfg: VoiceChannelConfig,
    base_dir: Path,
    dictionary: Dictionary,
    progress: Progress | None = None,
) -> list[Clip]:
    """The clips the channel draws from (building the default corpus if it is missing)."""
    langs = channel_languages(cfg, dictionary)
    cache_dir = _resolve(cfg.cache_dir, base_dir) or default_cache_dir()
    corpus = _resolve(cfg.corpus, base_dir)
    snr = cfg.snr_db
    if corpus is None:
        root = cache_dir / f"corpus-{dictionary.digest()}-seed{cfg.seed}"
        level = BASE_SNR if snr is None else snr
        need = [lang for lang in langs if not (root / snr_dir(level) / lang).is_dir()]
        if need:

            def tick(done: int, total: int) -> None:
                if progress:
                    progress("synthesising corpus", done, total)

            remove_stale_builds(root)
            tmp = root / f".build-{os.getpid()}"
            try:
                build_corpus(tmp, dictionary, need, (level,), cfg.seed, tick)
                for lang in need:
                    dest = root / snr_dir(level) / lang
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    with contextlib.suppress(OSError):  # another process finished it first
                        os.replace(tmp / snr_dir(level) / lang, dest)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
        clipset, snr = load_clip_set(root / snr_dir(level), dictionary, langs), None
    else:
        if not corpus.is_dir():
            raise UserError(f"corpus folder {corpus} does not exist")
        if snr is not None and (corpus / snr_dir(snr)).is_dir():
            corpus, snr = corpus / snr_dir(snr), None
        elif snr is None and (corpus / snr_dir(BASE_SNR)).is_dir():
            corpus = corpus / snr_dir(BASE_SNR)
        clipset = load_clip_set(
            corpus, dictionary, langs, cfg.on_bad_audio, snr, cfg.seed, cfg.max_clip_seconds
        )
    if clipset.skipped and progress:
        for msg in clipset.skipped:
            progress(f"skipped: {msg}", 0, 0)
    return clipset.clips


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def remove_stale_builds(root: Path) -> list[Path]:
    """Remove `root/.build-PID` folders whose process is gone (a killed corpus build);
    a build of a live process is left alone. Returns the folders removed."""
    removed = []
    for d in root.glob(".build-*") if root.is_dir() else ():
        pid = d.name.removeprefix(".build-")
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
    return removed


def build_voice_channel(
    cfg: VoiceChannelConfig, base_dir: Path, progress: Progress | None = None
) -> TableChannel:
    """The voice channel an experiment uses. `progress(description, done, total)` is called
    while the corpus is synthesised or clips are decoded (cold start only)."""
    dictionary = load_dictionary(_resolve(cfg.dictionary, base_dir))
    clips = load_clips(cfg, base_dir, dictionary, progress)
    cache_dir = _resolve(cfg.cache_dir, base_dir) or default_cache_dir()
    results = evaluate_clips(
        clips, dictionary, cfg.decoding, cfg.matcher, cfg.threshold, cache_dir, progress,
        cfg.max_clip_seconds, cfg.recognizer,
    )  # fmt: skip
    name = f"voice-{cfg.language}-{cfg.decoding}-{cfg.matcher}"
    recognizer = PipelineOptions(recognizer=cfg.recognizer).resolved  # "auto": what decoded
    if recognizer != "pocketsphinx":
        name = f"voice-{cfg.language}-{recognizer}"
    if cfg.snr_db is not None:
        name += f"-snr{cfg.snr_db:g}"
    return TableChannel(channel_table(results), name)
