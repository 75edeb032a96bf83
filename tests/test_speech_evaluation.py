"""The evaluation sets: held-out engines really synthesise, conditions and noise are what
they say, and tuning and held-out sentences never overlap."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from dronecoach.speech import evaluation as ev
from dronecoach.speech.dictionary import load_dictionary
from dronecoach.speech.pipeline import SpeechPipeline

D = load_dictionary()


def test_held_out_and_tuning_sentences_and_voices_are_disjoint():
    for lang in ("en", "es"):
        assert not set(ev.TUNING_OOD[lang]) & set(ev.HELD_OUT_OOD[lang])
        tuning_voices = {s.voice for s in ev.SPEAKERS[lang]}
        assert not {v.voice for v in ev.HELD_OUT[lang]} & tuning_voices


@pytest.mark.skipif(shutil.which("flite") is None, reason="Debian package flite not installed")
def test_a_flite_voice_is_understood_by_the_pipeline():
    voice = ev.HELD_OUT["en"][4]  # flite slt
    assert voice.engine == "flite"
    clips, skipped = ev.held_out_clips(D, "en", voices=(voice,))
    assert not skipped and len(clips) == sum(len(p) for p in D.phrases["en"].values())
    p = SpeechPipeline(D, "en")
    picks = [c for c in clips if c.path.stem.endswith("-p1")][:6]
    got = [p.understand(c.samples, None).command for c in picks]
    assert sum(g == c.command for g, c in zip(got, picks, strict=True)) >= 5, got


def test_conditions_change_the_audio_but_keep_its_level_and_speech():
    rng = np.random.default_rng(0)
    t = np.arange(16000) / 16000
    x = (np.sin(2 * np.pi * 200 * t) * 8000 * (t > 0.3)).astype(np.int16)
    for cond in ev.CONDITIONS:
        y = ev.apply_condition(x, cond, rng)
        assert y.dtype == np.int16 and np.isfinite(y).all()
        assert 0.5 * len(x) < len(y) < 1.2 * len(x)
        assert not np.array_equal(y[: len(x)], x) and np.abs(y).max() > 1000
    band = ev.apply_condition(
        (rng.standard_normal(16000) * 3000).astype(np.int16), "phone-mic", rng
    )
    spec = np.abs(np.fft.rfft(band.astype(float)))
    f = np.fft.rfftfreq(16000, 1 / 16000)
    assert spec[f > 5000].mean() < 0.2 * spec[(f > 500) & (f < 3000)].mean()


def test_non_speech_covers_colours_hum_clicks_and_near_silence():
    clips = ev.non_speech("en", 0)
    names = {c.path.stem for c in clips}
    assert {"white-noise-300", "pink-noise-1500", "brown-noise-6000", "hum-50", "claps"} <= names
    assert all(c.command == "" and c.samples.dtype == np.int16 for c in clips)
    quiet = next(c for c in clips if c.path.stem == "near-silence-3")
    assert np.abs(quiet.samples).max() < 100
