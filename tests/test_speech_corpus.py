"""Corpus synthesis (layout, format, noise floor, byte-identical) and user recordings."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import soundfile as sf
from speech_helpers import small_corpus

from dronecoach.errors import UserError
from dronecoach.speech.corpus import (
    SPEAKERS,
    TAKES,
    build_corpus,
    load_clip_set,
    synthesize_clip,
)
from dronecoach.speech.dictionary import COMMANDS, load_dictionary

D = load_dictionary()


def test_at_least_15_clips_from_5_speakers_per_command_and_language():
    for lang in ("en", "es"):
        names = {s.name for s in SPEAKERS[lang]}
        voices = {(s.voice, s.pitch, s.rate) for s in SPEAKERS[lang]}
        assert len(names) == len(voices) >= 5
        assert len(SPEAKERS[lang]) * TAKES >= 15


def test_small_corpus_layout_and_format():
    root = small_corpus()
    for lang in ("en", "es"):
        for cmd in COMMANDS:
            files = sorted((root / lang / cmd).glob("*.wav"))
            assert [f.name for f in files] == [
                f"{lang}{s}-t{t}.wav" for s in (1, 2) for t in (1, 2, 3)
            ]
    info = sf.info(root / "es" / "stop" / "es1-t1.wav")
    assert (info.samplerate, info.channels, info.subtype) == (16000, 1, "PCM_16")


def test_clips_have_a_noise_floor_not_digital_silence():
    x, _ = sf.read(small_corpus() / "en" / "up" / "en1-t1.wav", dtype="int16")
    lead = x[:1600].astype(float)  # first 0.1 s: before the speech starts
    assert np.count_nonzero(lead) > 1500
    speech = np.sort(np.abs(x.astype(float)))[-len(x) // 4 :]
    snr = 10 * np.log10(np.mean(speech**2) / np.mean(lead**2))
    assert 25 < snr < 70


def test_rebuild_is_byte_identical_and_seed_matters(tmp_path):
    def digest(root):
        h = hashlib.sha256()
        for f in sorted(root.rglob("*.wav")):
            h.update(f.relative_to(root).as_posix().encode() + f.read_bytes())
        return h.hexdigest()

    sets = [build_corpus(tmp_path / n, D, ["es"], (40.0, 10.0), seed=s, speakers=1)
            for n, s in (("a", 3), ("b", 3), ("c", 4))]  # fmt: skip
    a, b, c = (digest(s[0].parent) for s in sets)
    assert a == b != c
    assert [p.name for p in sets[0]] == ["snr40", "snr10"]


def test_lower_snr_is_noisier():
    quiet = synthesize_clip("go up", SPEAKERS["en"][0], 0, 40.0, 1, "en").astype(float)
    loud = synthesize_clip("go up", SPEAKERS["en"][0], 0, 10.0, 1, "en").astype(float)
    assert np.std(loud[:1600]) > 10 * np.std(quiet[:1600])


def _user_set(tmp_path):
    root = tmp_path / "mine"
    (root / "en" / "stop").mkdir(parents=True)
    t = np.arange(44100) / 44100
    stereo = np.stack([np.sin(2 * np.pi * 300 * t), 0.5 * np.sin(2 * np.pi * 500 * t)], 1) * 0.3
    sf.write(root / "en" / "stop" / "ana-1.wav", stereo, 44100, subtype="FLOAT")
    (root / "en" / "stop" / "ana-2.wav").write_bytes(b"RIFF\x00\x00garbage")
    sf.write(root / "en" / "stop" / "ana-3.wav", np.zeros((0, 1)), 16000)
    return root


def test_user_recordings_are_converted_and_bad_files_skipped_by_name(tmp_path):
    got = load_clip_set(_user_set(tmp_path), D, ["en"], on_error="skip")
    assert [c.path.name for c in got.clips] == ["ana-1.wav"]
    clip = got.clips[0]
    assert clip.samples.dtype == np.int16 and clip.samples.ndim == 1
    assert len(clip.samples) == 16000
    assert clip.speaker == "ana" and clip.command == "stop"
    assert len(got.skipped) == 2
    assert "ana-2.wav" in got.skipped[0] and "is not audio" in got.skipped[0]
    assert "ana-3.wav" in got.skipped[1] and "empty" in got.skipped[1]


def test_user_recordings_refused_on_request(tmp_path):
    with pytest.raises(UserError, match=r"ana-2\.wav"):
        load_clip_set(_user_set(tmp_path), D, ["en"], on_error="error")


def test_unknown_command_folder_and_missing_language_are_user_errors(tmp_path):
    (tmp_path / "en" / "jump").mkdir(parents=True)
    with pytest.raises(UserError, match="jump"):
        load_clip_set(tmp_path, D, ["en"])
    with pytest.raises(UserError, match="language es"):
        load_clip_set(tmp_path, D, ["es"])
    with pytest.raises(UserError, match="unknown language 'xx'"):
        load_clip_set(tmp_path, D, ["xx"])


def test_integer_and_float_snr_give_the_same_clip():
    spk = SPEAKERS["es"][1]
    a = synthesize_clip("alto", spk, 2, 20, 5, "es")
    b = synthesize_clip("alto", spk, 2, 20.0, 5, "es")
    assert np.array_equal(a, b)
