"""Push-to-talk: a WAV recording from the page -> what was heard and which command, if any.

The one adapter between live teaching and the speech pipeline: `hear(wav, lang)`. It runs the
project's recogniser (grammar mode) and phoneme matcher, as `dronecoach listen` does; a
hypothesis the matcher rejects, or nothing heard, gives no command.
"""

from __future__ import annotations

import io
import threading
from typing import Any

import numpy as np

from dronecoach.errors import UserError
from dronecoach.speech.dictionary import Dictionary

MAX_SECONDS = 10.0
MIN_SECONDS = 0.1


def decode_wav(data: bytes, max_seconds: float = MAX_SECONDS) -> np.ndarray:
    """A WAV (or other libsndfile) body as 16 kHz mono int16; UserError if it cannot be used."""
    import soundfile as sf

    from dronecoach.speech.corpus import resample, to_int16

    if not data:
        raise UserError("the audio body is empty")
    try:
        info = sf.info(io.BytesIO(data))
    except Exception:  # libsndfile reports format problems with several types
        raise UserError("the body is not audio (expected a 16 kHz mono WAV)") from None
    if info.frames == 0 or info.samplerate <= 0:
        raise UserError("the audio holds no samples")
    seconds = info.frames / info.samplerate
    if seconds > max_seconds:
        raise UserError(f"the audio is {seconds:.1f} s long; at most {max_seconds:g} s")
    if seconds < MIN_SECONDS:
        raise UserError(f"the audio is {seconds * 1000:.0f} ms long; at least {MIN_SECONDS:g} s")
    try:
        x, rate = sf.read(io.BytesIO(data), dtype="float64", always_2d=True)
    except Exception as exc:
        raise UserError(f"the audio cannot be decoded: {exc}") from None
    return to_int16(resample(x.mean(axis=1), rate) * 32768.0)


class Listener:
    """Recogniser and matcher per language, built on first use; one utterance at a time."""

    def __init__(self, dictionary: Dictionary, mode: str = "grammar", threshold: float = 0.5):
        self.dictionary, self.mode, self.threshold = dictionary, mode, threshold
        self._pipes: dict[str, tuple] = {}
        self._lock = threading.Lock()

    def _pipeline(self, lang: str) -> tuple:
        from dronecoach.speech.matcher import make_matcher
        from dronecoach.speech.recognizer import Recognizer

        if lang not in self._pipes:
            self.dictionary.require(lang)
            self._pipes[lang] = (
                Recognizer(self.dictionary, lang, self.mode),
                make_matcher("phoneme", self.dictionary, lang, self.threshold),
            )
        return self._pipes[lang]

    def hear(self, wav: bytes, lang: str) -> dict[str, Any]:
        """{text, command (None: rejected), confidence, reason}; UserError for bad audio."""
        samples = decode_wav(wav)
        if not np.any(samples):
            return {"text": "", "command": None, "confidence": 0.0, "reason": "silence"}
        with self._lock:
            rec, matcher = self._pipeline(lang)
            hyp = rec.decode(samples)
            m = matcher.match(hyp.text, None, hyp.text_lang)
        if not hyp.text:
            reason = "nothing recognised"
        elif m.command is None:
            reason = f"out of domain (confidence {m.confidence:.2f} < {self.threshold:g})"
        else:
            reason = None
        return {
            "text": hyp.text,
            "command": m.command,
            "confidence": round(float(m.confidence), 4),
            "reason": reason,
        }

    def warm_up(self, lang: str) -> None:
        """Build the language's decoder now (the first utterance would otherwise wait)."""
        with self._lock:
            rec, _ = self._pipeline(lang)
            rec.decode(np.zeros(1600, np.int16))
