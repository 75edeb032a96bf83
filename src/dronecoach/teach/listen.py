"""Push-to-talk: a WAV recording from the page -> what was heard and which command, if any.

The one adapter between live teaching and the speech pipeline: `hear(wav, lang)` checks the
request body and hands the samples to `dronecoach.speech.pipeline.SpeechPipeline`, as
`dronecoach listen` does: an utterance below the acoustic confidence threshold, out of domain
or nothing but noise, gives no command and says why.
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
# The pipeline's reasons for an utterance that holds no speech (speech/pipeline.py judge()).
NON_SPEECH = ("too quiet", "no speech", "no words")


def decode_wav(data: bytes, max_seconds: float = MAX_SECONDS) -> np.ndarray:
    """A WAV body as 16 kHz mono int16; UserError (or HTTPError 400) if it cannot be used.
    Its header is checked first (`limits.wav_header`: WAV only, 8-48 kHz, <= 2 channels,
    <= max_seconds), which bounds what decoding and resampling cost."""
    import soundfile as sf

    from dronecoach.speech.corpus import round_int16
    from dronecoach.teach.limits import wav_header

    if not data:
        raise UserError("the audio body is empty")
    wav_header(data, max_seconds, MIN_SECONDS)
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
    return round_int16(resample_bounded(x.mean(axis=1), rate) * 32768.0)


MAX_RATIO_TERM = 1000  # 16000/44100 = 160/441 stays exact; odd rates are approximated


def resample_bounded(x: np.ndarray, rate: int) -> np.ndarray:
    """Float signal at `rate` Hz -> 16 kHz by a polyphase filter whose up/down factors are at
    most MAX_RATIO_TERM: exact for the usual rates (8, 11.025, 16, 22.05, 24, 32, 44.1, 48 kHz),
    within 0.05 % of the true ratio for any other rate of 8-48 kHz (under a cent of pitch).
    An exact ratio for a rate such as 47,999 Hz (16000/47999) builds a filter of about a
    million taps: 1.2 s and 50 MB for one 10 s clip here, instead of 0.15 s."""
    from fractions import Fraction

    from scipy.signal import resample_poly

    if rate == 16000:
        return x
    if rate > 16000:  # down: 16000/rate < 1, so the numerator is below the denominator
        ratio = Fraction(16000, rate).limit_denominator(MAX_RATIO_TERM)
    else:  # up: bound the denominator of rate/16000 instead
        ratio = 1 / Fraction(rate, 16000).limit_denominator(MAX_RATIO_TERM)
    return resample_poly(x, ratio.numerator, ratio.denominator)


class Listener:
    """One `SpeechPipeline` per language, built on first use; one utterance at a time (a
    pipeline holds one pocketsphinx decoder)."""

    def __init__(
        self,
        dictionary: Dictionary,
        mode: str = "grammar",
        threshold: float = 0.5,
        recognizer: str = "auto",
    ):
        from dronecoach.speech.pipeline import PipelineOptions

        self.dictionary = dictionary
        self.options = PipelineOptions(
            mode=mode, threshold=threshold, max_seconds=MAX_SECONDS, recognizer=recognizer
        )
        self._pipes: dict[str, Any] = {}
        self._lock = threading.Lock()

    def _pipeline(self, lang: str):
        from dronecoach.speech.pipeline import SpeechPipeline

        if lang not in self._pipes:
            self._pipes[lang] = SpeechPipeline(self.dictionary, lang, self.options)
        return self._pipes[lang]

    def hear(self, wav: bytes, lang: str, kind: str | None = None) -> dict[str, Any]:
        """{text, phonemes, phrase, command (None: rejected), kind, confidence, reason},
        judged as `kind` (None: either); UserError for a body that is not usable audio."""
        samples = decode_wav(wav)
        if not np.any(samples):
            return {"text": "", "command": None, "confidence": 0.0, "reason": "silence"}
        with self._lock:
            understood = self._pipeline(lang).understand(samples, kind)
        return understood.to_json()

    def non_speech(self, samples: np.ndarray, lang: str) -> str | None:
        """Why a recording holds no speech, by the pipeline's own rules (too quiet, nothing
        decoded, fewer phones than a word has); None when it does hold speech."""
        if not np.any(samples):
            return "silence: every sample is zero"
        with self._lock:
            understood = self._pipeline(lang).understand(samples)
        if not understood.text or (understood.reason or "").startswith(NON_SPEECH):
            return understood.reason or "no speech heard"
        return None

    def hear_text(self, text: str, lang: str, kind: str | None = None) -> dict[str, Any]:
        """A browser recogniser's hypothesis (Web Speech API) through the domain matcher:
        its words -> phonemes -> Levenshtein to every phrase (of `kind`; None: either), as the
        paper did. There is no acoustic evidence here, so the match confidence (1 -
        normalised distance) decides."""
        from dronecoach.speech.matcher import PhonemeMatcher

        self.dictionary.require(lang)
        text = str(text)[:200]
        with self._lock:
            key = f"text-{lang}"
            if key not in self._pipes:
                self._pipes[key] = PhonemeMatcher(self.dictionary, lang, self.options.threshold)
            m = self._pipes[key].match(text, kind, lang)
        reason = None
        if m.command is None:
            reason = "no words heard" if m.phrase is None else (
                f"words far from every phrase (match {m.confidence:.2f} < "
                f"{self.options.threshold:g})"
            )  # fmt: skip
        return {
            "text": text, "phrase": m.phrase, "command": m.command, "kind": m.kind,
            "confidence": round(m.confidence, 4), "reason": reason, "route": "browser",
        }  # fmt: skip

    def warm_up(self, lang: str) -> None:
        """Build the language's decoder (load the model, decode 0.3 s of noise) and import
        the audio readers now: the first utterance would otherwise wait."""
        import scipy.signal  # noqa: F401  (resampling)
        import soundfile  # noqa: F401

        noise = np.random.default_rng(0).normal(0, 3000, 4800).astype(np.int16)  # decoded
        with self._lock:
            self._pipeline(lang).understand(noise)
