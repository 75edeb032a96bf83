"""The speech pipeline on audio made in the test: the paper's command names and the bare
Spanish words are understood, out-of-domain speech and noise are rejected, the confidence
falls as noise rises, and bad input gets a clear error."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
import soundfile as sf

from dronecoach.errors import UserError
from dronecoach.speech.audio import decode_audio, resample
from dronecoach.speech.corpus import SPEAKERS, add_noise, synthesize_clip
from dronecoach.speech.dictionary import kind_of, load_dictionary
from dronecoach.speech.pipeline import (
    PipelineOptions,
    SpeechPipeline,
    Understanding,
    decode_audio_bytes,
)

D = load_dictionary()
PAPER_NAMES = {
    "en": {
        "up": "up", "down": "down", "right": "go right", "left": "go left",
        "forward": "go forward", "back": "go back", "turn_right": "turn right",
        "turn_left": "turn left", "stop": "stop", "very_bad": "very bad", "bad": "bad",
        "well": "well", "perfect": "perfect",
    },
    "es": {
        "up": "sube", "down": "baja", "right": "derecha", "left": "izquierda",
        "forward": "adelante", "back": "atrás", "turn_right": "gira a la derecha",
        "turn_left": "gira a la izquierda", "stop": "detente", "very_bad": "muy mal",
        "bad": "mal", "well": "bien", "perfect": "perfecto",
    },
}  # fmt: skip
OUT_OF_DOMAIN = {
    "en": ["what time is it", "open the door please", "banana", "the weather is nice today",
           "where is the station", "I would like a sandwich"],
    "es": ["qué hora es", "abre la puerta por favor", "plátano", "hace buen tiempo hoy",
           "dónde está la estación", "quiero un bocadillo"],
}  # fmt: skip


@pytest.fixture(scope="module")
def pipelines():
    return {lang: SpeechPipeline(D, lang) for lang in ("en", "es")}


def _say(text: str, lang: str, speaker: int, take: int = 0) -> np.ndarray:
    return synthesize_clip(text, SPEAKERS[lang][speaker], take, 40.0, 11, lang) / 32768.0


@pytest.mark.parametrize("lang", ["en", "es"])
def test_paper_names_and_bare_spanish_words_are_understood(pipelines, lang):
    """Each of the paper's 13 names (English) / bare Spanish words, said by 4 speakers: most
    are understood and almost none becomes the wrong advice (an unsure one is rejected)."""
    p = pipelines[lang]
    got = []
    for speaker in range(4):
        for command, text in PAPER_NAMES[lang].items():
            u = p.understand(_say(text, lang, speaker), kind_of(command))
            assert isinstance(u, Understanding)
            got.append((text, command, u.command))
    right = [t for t, c, g in got if g == c]
    wrong = [(t, g) for t, c, g in got if g not in (c, None)]
    # measured: en 44/52 right, 3 wrong ("down" heard as "go up", "stop" as "down", "turn left"
    # as "go left"); es 43/52 right, 1 wrong ("sube" often decoded right but rejected: known)
    assert len(right) >= (42 if lang == "en" else 40), got
    assert len(wrong) <= 3, wrong
    if lang == "en":
        assert {t for t, c, g in got if g == c} >= {"go back", "go forward", "turn left"}
    else:
        assert {t for t, c, g in got if g == c} >= {"izquierda", "derecha", "atrás", "baja"}


@pytest.mark.parametrize("lang", ["en", "es"])
def test_out_of_domain_speech_and_noise_are_rejected(pipelines, lang):
    p = pipelines[lang]
    rng = np.random.default_rng(5)
    clips = [_say(t, lang, i % 6, 1) for i, t in enumerate(OUT_OF_DOMAIN[lang])]
    n = 24000
    clips += [
        rng.standard_normal(n) * 0.05,  # white noise
        np.cumsum(rng.standard_normal(n)) / 400,  # brown noise
        np.sin(2 * np.pi * 50 * np.arange(n) / 16000) * 0.1 + rng.standard_normal(n) * 1e-3,
        rng.standard_normal(n) * 1e-4,  # a quiet room
    ]
    accepted = []
    for i, x in enumerate(clips):
        for kind in ("action", "evaluation"):
            u = p.understand(x, kind)
            if u.command is not None:
                accepted.append((i, kind, u.text, round(u.confidence, 2)))
            else:
                assert u.reason and u.confidence < p.options.threshold
    # of 20 decodes; measured 3 ("what time is it", "the weather is nice today" -> left);
    # the grammar alone accepts all 16 speech decodes
    assert len(accepted) <= 4, accepted


def test_confidence_falls_as_noise_rises_on_average(pipelines):
    rng = np.random.default_rng(2)
    levels = (40.0, 10.0, 0.0, -5.0)
    mean = dict.fromkeys(levels, 0.0)
    items = [("en", "go left", "left"), ("en", "perfect", "perfect"), ("es", "sube", "up"),
             ("es", "muy mal", "very_bad"), ("en", "turn right", "turn_right"),
             ("es", "detente", "stop")]  # fmt: skip
    for lang, text, command in items:
        clean = _say(text, lang, 0) * 32768.0
        for snr in levels:
            u = pipelines[lang].understand(add_noise(clean, snr, rng) / 32768.0, kind_of(command))
            mean[snr] += u.confidence / len(items)
    values = [mean[s] for s in levels]
    assert values == sorted(values, reverse=True), mean
    assert values[0] - values[-1] > 0.3, mean


def test_understand_takes_int16_and_float_alike(pipelines):
    x = _say("very bad", "en", 0)
    a = pipelines["en"].understand(x, "evaluation")
    b = pipelines["en"].understand(np.round(x * 32768).astype(np.int16), "evaluation")
    assert a == b and a.command == "very_bad"


def test_too_long_utterance_is_refused_with_a_clear_message():
    p = SpeechPipeline(D, "en", PipelineOptions(max_seconds=2.0))
    with pytest.raises(UserError, match=r"3\.0 s long; at most 2 s"):
        p.understand(np.zeros(48000) + 0.01)


def _wav_bytes(x: np.ndarray, rate: int = 16000, fmt: str = "WAV") -> bytes:
    buf = io.BytesIO()
    sf.write(buf, x, rate, format=fmt)
    return buf.getvalue()


def test_decode_audio_bytes_converts_any_rate_and_format():
    x = np.sin(np.arange(44100) / 7) * 0.3
    for fmt in ("WAV", "FLAC", "OGG"):
        y = decode_audio_bytes(_wav_bytes(np.column_stack([x, x]), 44100, fmt))
        assert y.dtype == np.float64 and y.ndim == 1 and abs(len(y) - 16000) <= 1
        assert 0.2 < np.abs(y).max() <= 1.0


@pytest.mark.parametrize("fmt", ["WAV", "RAW"])
def test_decode_audio_reads_gsm_telephone_audio(tmp_path, fmt):
    """GSM 06.10 (telephone prompts, Asterisk's .gsm; `sox x.gsm x.wav` keeps the codec in
    a WAV) is read as a non-seekable stream by libsndfile: reading it must still work."""
    x = np.sin(np.arange(8000) / 5) * 0.4
    path = tmp_path / ("take.wav" if fmt == "WAV" else "take.gsm")
    sf.write(path, x, 8000, subtype="GSM610", format=fmt)
    y = decode_audio(path)
    assert abs(len(y) - 16000) <= 16000 * 0.05 and 0.2 < np.abs(y).max() <= 1.0
    assert np.corrcoef(y[200:15000], resample(x, 8000)[200:15000])[0, 1] > 0.9


@pytest.mark.parametrize(
    "data, message",
    [
        (b"", "empty (0 bytes)"),
        (b"hello, this is not a sound file at all", "not audio"),
        (_wav_bytes(np.zeros(0)), "empty (no samples)"),
        (_wav_bytes(np.zeros(16000)), "silent"),
        (_wav_bytes(np.ones(16000 * 11) * 0.1), "11.0 s long; one utterance may last at most 10 s"),
    ],
)
def test_decode_audio_bytes_refuses_bad_input_clearly(data, message):
    with pytest.raises(UserError, match=re.escape(message)):
        decode_audio_bytes(data)


def test_longer_limit_is_configurable():
    assert len(decode_audio_bytes(_wav_bytes(np.ones(16000 * 11) * 0.1), max_seconds=12)) > 0


def test_options_are_checked():
    for bad in ({"mode": "fast"}, {"matcher": "sound"}, {"threshold": 2.0}, {"max_seconds": 0}):
        with pytest.raises(UserError):
            PipelineOptions(**bad)
