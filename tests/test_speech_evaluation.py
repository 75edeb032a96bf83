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


def _human_root(tmp_path, sr=8000):
    """A stand-in for /usr/share/asterisk/sounds: generated prompts in the packages' layout."""
    import soundfile as sf

    rng = np.random.default_rng(3)
    voiced = lambda s: 0.2 * np.sin(2 * np.pi * 180 * np.arange(int(s * sr)) / sr)  # noqa: E731
    en = tmp_path / "en_US_f_Allison"
    for rel, secs in [("a.wav", 1.0), ("b.wav", 0.5), ("c.wav", 0.7), ("digits/1.wav", 0.4),
                      ("e.wav", 12.0), ("silence/1.wav", 1.0)]:  # fmt: skip
        (en / rel).parent.mkdir(parents=True, exist_ok=True)
        x = voiced(secs) + 0.01 * rng.standard_normal(int(secs * sr))
        sf.write(en / rel, x if "silence" not in rel else np.zeros_like(x), sr)
    es = tmp_path / "es_MX_f_Allison"
    es.mkdir()
    for name in ("vm-no.wav", "x.wav", "y.wav"):
        sf.write(es / name, voiced(0.6), sr)
    return tmp_path


def test_human_sets_keep_every_nth_prompt_and_every_command_word(tmp_path):
    root = _human_root(tmp_path)
    sets, skipped = ev.human_clips(root, "en", every=2)
    ((ood, words),) = sets.values()
    # sorted a, b, c, digits/1, e (12 s: over the limit); silence/ is not speech
    assert [c.path.name for c in ood] == ["a.wav", "c.wav"] and not words
    assert all(c.command == "" and c.samples.dtype == np.int16 for c in ood)
    assert any("1 files unreadable or over 10 s" in s for s in skipped)
    sets, skipped = ev.human_clips(root, "es", every=5)
    mx = sets["real human es-MX (Allison Smith)"]
    assert [c.command for c in mx[1]] == ["bad"] and [c.path.name for c in mx[0]] == []
    assert any("es-CO" in s and "not installed" in s for s in skipped)


def test_human_offsets_split_the_prompts_into_disjoint_sets(tmp_path):
    """Every 3rd prompt from offsets 0, 1 and 2: no prompt in two sets, none left out (a
    fresh test set beside the one every earlier figure used); the command words in each."""
    root = _human_root(tmp_path)
    names = []
    for offset in range(3):
        sets, _ = ev.human_clips(root, "en", every=3, offset=offset)
        ((ood, _),) = sets.values()
        names.append({c.path.as_posix() for c in ood})
        mx = ev.human_clips(root, "es", every=3, offset=offset)[0][
            "real human es-MX (Allison Smith)"
        ]
        assert [c.command for c in mx[1]] == ["bad"]
    assert names[0] == {"human/en_US_f_Allison/a.wav", "human/en_US_f_Allison/digits/1.wav"}
    assert not (names[0] & names[1] or names[0] & names[2] or names[1] & names[2])
    ((every_file, _),) = ev.human_clips(root, "en")[0].values()
    assert set().union(*names) == {c.path.as_posix() for c in every_file}
    with pytest.raises(ValueError, match=r"offset must be in 0\.\.2"):
        ev.human_clips(root, "en", every=3, offset=3)


@pytest.mark.skipif(shutil.which("sox") is None, reason="Debian package sox not installed")
def test_a_raw_gsm_prompt_is_read_through_sox(tmp_path):
    import subprocess

    import soundfile as sf

    wav, gsm = tmp_path / "t.wav", tmp_path / "es" / "vm-no.gsm"
    gsm.parent.mkdir()
    sf.write(wav, 0.3 * np.sin(2 * np.pi * 200 * np.arange(8000) / 8000), 8000)
    subprocess.run(["sox", str(wav), "-t", "gsm", str(gsm)], check=True)
    sf.write(wav, np.full(12 * 8000, 0.1), 8000)  # a prompt over the 10 s limit: skipped
    subprocess.run(["sox", str(wav), "-t", "gsm", str(gsm.with_name("long.gsm"))], check=True)
    sets, skipped = ev.human_clips(tmp_path, "es")
    assert sets["real human es-CO (July E. Jiménez)"][0] == []
    assert any("es-CO (July E. Jiménez): 1 files unreadable or over 10 s" in s for s in skipped)
    (clip,) = sets["real human es-CO (July E. Jiménez)"][1]
    assert clip.command == "bad" and abs(len(clip.samples) - 16000) < 400
    assert np.abs(clip.samples).max() > 3000  # the tone, not silence


def test_cut_to_speech_keeps_the_sound_and_drops_the_silence_around_it():
    """The obvious clips' tuning analogue: a corpus clip's lead-in and tail are cut away."""
    from pathlib import Path

    from dronecoach.speech.corpus import Clip

    rng = np.random.default_rng(3)
    sound = (rng.uniform(-1, 1, 4800) * 8000).astype(np.int16)
    quiet = (rng.uniform(-1, 1, 6400) * 2).astype(np.int16)  # a 40 dB floor's level
    x = np.concatenate([quiet, sound, quiet[:4000]])
    (c,) = ev.cut_to_speech([Clip(Path("a.wav"), "en", "up", x)])
    assert np.array_equal(c.samples, sound) and c.command == "up"
