"""The recogniser: deterministic whatever the decoding order, and accurate enough on a small
pinned set of synthesised clips (floors hold for the pinned package versions)."""

from __future__ import annotations

import random
from importlib.metadata import version

import numpy as np
import pytest
from speech_helpers import pinned_versions, small_corpus

from dronecoach.speech.corpus import load_clip_set
from dronecoach.speech.dictionary import kind_of, load_dictionary
from dronecoach.speech.harness import evaluate_clips
from dronecoach.speech.recognizer import Recognizer, jsgf, trim

D = load_dictionary()


@pytest.fixture(scope="module")
def clips():
    return load_clip_set(small_corpus(), D).clips


def test_same_clip_same_hypothesis_in_any_order(clips):
    en = [c for c in clips if c.lang == "en"][:40]
    rec = Recognizer(D, "en", "grammar")
    forward = {c.path: rec.decode(c.samples, kind_of(c.command)).text for c in en}
    shuffled = en[:]
    random.Random(3).shuffle(shuffled)
    again = {c.path: rec.decode(c.samples, kind_of(c.command)).text for c in shuffled}
    fresh = Recognizer(D, "en", "grammar")
    backward = {c.path: fresh.decode(c.samples, kind_of(c.command)).text for c in en[::-1]}
    assert forward == again == backward
    assert len(set(forward.values())) > 10  # a real variety of hypotheses was compared


def test_grammar_only_yields_domain_words(clips):
    rec = Recognizer(D, "es", "grammar")
    words = set(D.words("es"))
    for c in [c for c in clips if c.lang == "es"][:30]:
        assert set(rec.decode(c.samples, kind_of(c.command)).text.split()) <= words


def test_silence_gives_no_command():
    rec = Recognizer(D, "en", "grammar")
    rng = np.random.default_rng(0)
    hum = (rng.standard_normal(16000) * 30).astype(np.int16)
    from dronecoach.speech.matcher import PhonemeMatcher

    got = PhonemeMatcher(D, "en").match(rec.decode(hum).text)
    assert got.command is None


def test_trim_keeps_the_speech_and_cuts_the_background():
    rng = np.random.default_rng(1)
    x = (rng.standard_normal(32000) * 20).astype(np.int16)
    x[12000:20000] = (np.sin(np.arange(8000) / 5) * 8000).astype(np.int16)
    y = trim(x)
    assert 8000 <= len(y) <= 8000 + 2 * 25 * 160 + 320
    assert np.abs(y).max() == np.abs(x).max()


def test_jsgf_lists_each_phrase_once():
    g = jsgf(["go up", "stop", "go up"])
    assert g.count("go up") == 1 and "public <command> = go up | stop ;" in g


def test_accuracy_floors_on_pinned_clips(clips):
    pins = pinned_versions()
    for pkg in ("pocketsphinx", "espeakng-loader"):
        if version(pkg) != pins[pkg]:
            pytest.skip(f"floors were measured with {pkg}=={pins[pkg]}, found {version(pkg)}")
    res = evaluate_clips(clips, D, "grammar", "phoneme", 0.5, cache_dir=None)
    acc = {lang: np.mean([r.correct for r in res if r.clip.lang == lang]) for lang in ("en", "es")}
    # measured 2026-12 on this corpus (2 speakers x 3 takes x 13 commands per language)
    assert acc["en"] >= FLOORS["en"], acc
    assert acc["es"] >= FLOORS["es"], acc


# measured through the issue-10 pipeline (a rejection counts as a miss; before it, with
# nothing ever rejected and a smaller dictionary: en 0.987, es 0.974): en 0.910 (71/78),
# es 0.846 (66/78); floors = measured minus one clip, never lowered
FLOORS = {"en": 0.897, "es": 0.833}


def test_fingerprint_covers_trimming_and_decoder_options(monkeypatch):
    import dronecoach.speech.recognizer as r

    base = Recognizer(D, "en").fingerprint
    assert Recognizer(D, "en", options={"topn": 4}).fingerprint != base
    monkeypatch.setitem(r.TRIM, "en", (25, 0.35))
    assert Recognizer(D, "en").fingerprint != base


def test_fingerprint_covers_the_phone_loop(monkeypatch):
    import dronecoach.speech.recognizer as r

    base = Recognizer(D, "es").fingerprint
    monkeypatch.setattr(r, "PHONE_LOOP_VERSION", r.PHONE_LOOP_VERSION + 1)
    assert Recognizer(D, "es").fingerprint != base


def test_the_phone_loop_gives_a_phoneme_hypothesis_and_scores(clips):
    rec = Recognizer(D, "en", "grammar")
    c = next(c for c in clips if c.lang == "en" and c.command == "turn_left")
    h = rec.decode(c.samples, "action")
    assert h.text and len(h.phones) >= 3 and all(p.isupper() for p in h.phones)
    assert h.frames > 30 and h.path_ascore is not None and h.path_ascore < 0
    assert h.path_score is not None and h.loop_score is not None
