"""The voice channel: every clip of the configured corpus decoded once, compiled to a table.

For each intended command the table holds one entry per clip of that command (in the
configured language(s) and noise level): the index the speech pipeline
(`dronecoach.speech.pipeline`, the same code path as `listen`) made of it, or NOTHING (-1)
when it rejected the clip. The engine's uniform draw then picks a recording at random.
Recognition results persist in a cache keyed by clip content hash, recogniser fingerprint
(model files, mode, decoder options, phone loop, lexicon, dictionary, trimming) and expected
kind; matching and confidence are re-run on every build (well under 1 ms per clip) so
threshold or matcher changes need no decoding.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from dronecoach.channels import NOTHING, ChannelTable, TableChannel
from dronecoach.core.actions import Action, Evaluation
from dronecoach.errors import UserError
from dronecoach.speech.audio import DEFAULT_MAX_SECONDS
from dronecoach.speech.config import VoiceChannelConfig
from dronecoach.speech.corpus import BASE_SNR, Clip, build_corpus, load_clip_set, snr_dir
from dronecoach.speech.dictionary import Dictionary, index_of, kind_of, load_dictionary
from dronecoach.speech.pipeline import PipelineOptions, SpeechPipeline, Understanding
from dronecoach.speech.recognizer import Hypothesis

Progress = Callable[[str, int, int], None]


def default_cache_dir() -> Path:
    """$DRONECOACH_CACHE, else $XDG_CACHE_HOME/dronecoach, else ~/.cache/dronecoach."""
    if env := os.environ.get("DRONECOACH_CACHE"):
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dronecoach"


class RecognitionCache:
    """Hypotheses on disk, one JSON file per recogniser fingerprint."""

    def __init__(self, root: Path | None, fingerprint: str):
        self.path = None if root is None else Path(root) / "recognition" / f"{fingerprint}.json"
        self.data: dict[str, list] = {}
        self.dirty = False
        if self.path is not None and self.path.is_file():
            try:
                self.data = json.loads(self.path.read_text("utf-8"))
            except (json.JSONDecodeError, UnicodeDecodeError):
                self.data = {}  # a damaged cache is only lost time

    def get(self, key: str) -> Hypothesis | None:
        v = self.data.get(key)
        try:
            return None if v is None else Hypothesis.from_json(v)
        except (TypeError, IndexError, ValueError):
            return None  # an entry of another layout: decode again

    def put(self, key: str, hyp: Hypothesis) -> None:
        self.data[key] = hyp.to_json()
        self.dirty = True

    def save(self) -> None:
        if self.path is None or not self.dirty:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:  # another process may have added results meanwhile: keep them too
            on_disk = json.loads(self.path.read_text("utf-8"))
            self.data = {**on_disk, **self.data}
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            pass
        tmp = self.path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.data, ensure_ascii=False), "utf-8")
        os.replace(tmp, self.path)
        self.dirty = False


@dataclass(frozen=True)
class ClipResult:
    """One clip through the pipeline."""

    clip: Clip
    hypothesis: Hypothesis
    understanding: Understanding
    seconds: float  # CPU seconds decoding took (0.0 when it came from the cache)

    @property
    def command(self) -> str | None:
        return self.understanding.command

    @property
    def correct(self) -> bool:
        return self.understanding.command == self.clip.command


_DECODERS: dict[tuple, SpeechPipeline] = {}


def pipeline_for(dictionary: Dictionary, lang: str, options: PipelineOptions) -> SpeechPipeline:
    """A SpeechPipeline with the given options; its decoder is shared per (dictionary,
    language, mode, decoder options) in this process (decoders are costly to load)."""
    key = (dictionary.digest(), lang, options.mode, repr(sorted((options.decoder or {}).items())))
    if key not in _DECODERS:
        _DECODERS[key] = SpeechPipeline(dictionary, lang, options)
    return _DECODERS[key].with_options(options)


def recognize_clips(
    clips: list[Clip],
    dictionary: Dictionary,
    options: PipelineOptions,
    cache_dir: Path | None,
    progress: Progress | None = None,
    kinds: list[str] | None = None,
) -> list[tuple[Hypothesis, float]]:
    """(hypothesis, decode CPU seconds) per clip, decoding only what the cache lacks.
    Each clip is decoded as its command's kind, or as `kinds[i]` where given."""
    import time

    out: list[tuple[Hypothesis, float] | None] = [None] * len(clips)
    caches: dict[str, RecognitionCache] = {}
    todo = []
    for i, clip in enumerate(clips):
        rec = pipeline_for(dictionary, clip.lang, options)
        cache = caches.get(clip.lang) or caches.setdefault(
            clip.lang, RecognitionCache(cache_dir, rec.fingerprint)
        )
        hit = cache.get(f"{clip.digest}:{kinds[i] if kinds else kind_of(clip.command)}")
        if hit is not None:
            out[i] = (hit, 0.0)
        else:
            todo.append(i)
    for n, i in enumerate(todo):
        clip = clips[i]
        rec = pipeline_for(dictionary, clip.lang, options)
        t0 = time.process_time()
        kind = kinds[i] if kinds else kind_of(clip.command)
        hyp = rec.hear(clip.samples, kind)
        out[i] = (hyp, time.process_time() - t0)
        caches[clip.lang].put(f"{clip.digest}:{kind}", hyp)
        if progress:
            progress(f"decoding {options.mode}", n + 1, len(todo))
        if (n + 1) % 200 == 0:
            for c in caches.values():
                c.save()
    for c in caches.values():
        c.save()
    return [o for o in out if o is not None]


def evaluate_clips(
    clips: list[Clip],
    dictionary: Dictionary,
    mode: str = "grammar",
    matcher: str = "phoneme",
    threshold: float = 0.5,
    cache_dir: Path | None = None,
    progress: Progress | None = None,
    max_seconds: float = DEFAULT_MAX_SECONDS,
) -> list[ClipResult]:
    """Every clip through the speech pipeline (restricted to the clip's kind)."""
    options = PipelineOptions(mode, matcher, threshold, max_seconds)
    hyps = recognize_clips(clips, dictionary, options, cache_dir, progress)
    results = []
    for clip, (hyp, secs) in zip(clips, hyps, strict=True):
        u = pipeline_for(dictionary, clip.lang, options).judge(hyp, kind_of(clip.command))
        results.append(ClipResult(clip, hyp, u, secs))
    return results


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
        cfg.max_clip_seconds,
    )  # fmt: skip
    name = f"voice-{cfg.language}-{cfg.decoding}-{cfg.matcher}"
    if cfg.snr_db is not None:
        name += f"-snr{cfg.snr_db:g}"
    return TableChannel(channel_table(results), name)
