"""The evaluation harness: clips through a speech pipeline, decoding cached on disk.

`recognize_clips` decodes only what the recognition cache lacks (keyed by clip content hash,
the pipeline's fingerprint: recogniser, model files, mode, decoder options, dictionary, and
the expected kind); `evaluate_clips` judges the hypotheses (matching and confidence: well
under 1 ms per clip, re-run on every call, so threshold or matcher changes need no decoding).
Used by the voice channel, `speech-report` and the protocol; imports nothing of channels/.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from dronecoach.speech.audio import DEFAULT_MAX_SECONDS
from dronecoach.speech.corpus import Clip
from dronecoach.speech.dictionary import Dictionary, kind_of
from dronecoach.speech.pipeline import PipelineOptions, SpeechPipeline, Understanding
from dronecoach.speech.recognizer import Hypothesis

Progress = Callable[[str, int, int], None]
BATCH = 8  # clips per Whisper call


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
    """A SpeechPipeline with the given options; its recogniser is shared per (dictionary,
    language, recogniser and its decoding options) in this process (costly to load)."""
    key = (dictionary.digest(), lang, options.decoding_key)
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
    Each clip is decoded as its command's kind, or as `kinds[i]` where given, and made
    ready to be judged as that kind and as no kind (the protocol's verdicts, `listen` and
    `teach`). Whisper decodes BATCH clips per call (CPU seconds are the batch's share per
    clip)."""

    out: list[tuple[Hypothesis, float] | None] = [None] * len(clips)
    caches: dict[str, RecognitionCache] = {}
    free = options.resolved == "whisper"  # a free recogniser hears the same whatever the kind
    kind = [kinds[i] if kinds else kind_of(c.command) for i, c in enumerate(clips)]
    keys = [f"{c.digest}:{'free' if free else kind[i]}" for i, c in enumerate(clips)]
    judged: dict[str, frozenset[str | None]] = {}  # cache key -> every kind it is judged as
    for i, k in enumerate(keys):
        judged[k] = judged.get(k, frozenset([None])) | {kind[i]}
    todo: dict[str, list[int]] = {}  # cache key -> clips with it (decoded once)
    hits: dict[str, list[int]] = {}
    for i, clip in enumerate(clips):
        if clip.lang not in caches:
            rec = pipeline_for(dictionary, clip.lang, options)
            caches[clip.lang] = RecognitionCache(cache_dir, rec.fingerprint)
        hit = caches[clip.lang].get(keys[i])
        if hit is not None:
            out[i] = (hit, 0.0)
            hits.setdefault(keys[i], []).append(i)
        else:
            todo.setdefault(keys[i], []).append(i)

    def batches(firsts: list[int], size: int):
        """(language, its pipeline, up to `size` clips of it) over the clips `firsts`."""
        for lang in dict.fromkeys(clips[i].lang for i in firsts):
            rec = pipeline_for(dictionary, lang, options)
            mine = [i for i in firsts if clips[i].lang == lang]
            for b in range(0, len(mine), size):
                yield lang, rec, mine[b : b + size]

    if free:  # a cached hypothesis judged as a kind its check had not looked at: now
        for lang, rec, part in batches([ix[0] for ix in hits.values()], BATCH):
            t0 = time.process_time()
            old = [out[i][0] for i in part]
            new = rec.complete([clips[i].samples for i in part], old,
                               [judged[keys[i]] for i in part])  # fmt: skip
            secs = (time.process_time() - t0) / len(part)
            for i, h, hyp in zip(part, old, new, strict=True):
                if hyp is not h:
                    for j in hits[keys[i]]:
                        out[j] = (hyp, secs if j == i else 0.0)
                    caches[lang].put(keys[i], hyp)
    done = 0
    firsts = [ix[0] for ix in todo.values()]
    for lang, rec, part in batches(firsts, BATCH if free else 1):
        t0 = time.process_time()
        hyps = rec.hear_many([clips[i].samples for i in part], [kind[i] for i in part],
                             [judged[keys[i]] for i in part])  # fmt: skip
        secs = (time.process_time() - t0) / len(part)
        for i, hyp in zip(part, hyps, strict=True):
            for j in todo[keys[i]]:
                out[j] = (hyp, secs if j == i else 0.0)
            caches[lang].put(keys[i], hyp)
        done += len(part)
        if progress:
            progress(f"decoding ({options.resolved})", done, len(firsts))
        if done // 200 != (done - len(part)) // 200:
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
    recognizer: str = "pocketsphinx",
) -> list[ClipResult]:
    """Every clip through the speech pipeline (restricted to the clip's kind)."""
    options = PipelineOptions(mode, matcher, threshold, max_seconds, recognizer=recognizer)
    hyps = recognize_clips(clips, dictionary, options, cache_dir, progress)
    results = []
    for clip, (hyp, secs) in zip(clips, hyps, strict=True):
        u = pipeline_for(dictionary, clip.lang, options).judge(hyp, kind_of(clip.command))
        results.append(ClipResult(clip, hyp, u, secs))
    return results
