"""Whisper's second look: a clip the first hearing is unsure of is slowed and heard again.
The judging rule on hand-made hypotheses (no model), which clips are heard again with the
decoder mocked (in one pass and when a cached hypothesis is completed), and the real model
on a clip of a high voice that only the slowed hearing gets right."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.speech import whisper as wh
from dronecoach.speech.dictionary import load_dictionary
from dronecoach.speech.pipeline import PipelineOptions, SpeechPipeline
from dronecoach.speech.recognizer import Hypothesis

SURE = Hypothesis("Retrocede.", ("retrocede", "retrocede,"), "es", frames=80, logprob=-0.1,
                  no_speech=0.01)  # fmt: skip
UNSURE = Hypothesis("¡Jajajaja!", ("jaja", "ja, ja"), "es", frames=80, logprob=-2.5,
                    no_speech=0.6)  # fmt: skip
TEXTS = ("Retrocede.", "a la izquierda,", "¡Jajajaja!", "perfecto,", "Gracias.", "alto", "")


@pytest.fixture(scope="module")
def d():
    return load_dictionary()


@pytest.fixture(scope="module")
def auto(d):
    return SpeechPipeline(d, "es", PipelineOptions(recognizer="whisper", rescore="lr"))


def at(p: SpeechPipeline, t: float) -> SpeechPipeline:
    return p.with_options(dataclasses.replace(p.options, threshold=t))


def test_the_slowed_hearing_is_taken_only_where_the_first_is_unsure(auto, d):
    assert auto.judge(UNSURE, "action").command is None  # heard once: rejected
    u = auto.judge(dataclasses.replace(UNSURE, slowed=SURE), "action")
    assert u.command == "back" and u.slowed and u.confidence >= 0.5, u
    sure = auto.judge(dataclasses.replace(SURE, slowed=UNSURE), "action")
    assert sure == auto.judge(SURE, "action") and not sure.slowed  # the sure first stands
    both = auto.judge(dataclasses.replace(UNSURE, slowed=UNSURE), "action")
    assert both.command is None and "; slowed: " in both.reason
    off = SpeechPipeline(d, "es", PipelineOptions(recognizer="whisper", rescore="off"))
    assert off.judge(dataclasses.replace(UNSURE, slowed=SURE), "action").command is None


@settings(max_examples=60, deadline=None)
@given(
    texts=st.tuples(st.sampled_from(TEXTS), st.sampled_from(TEXTS)),
    logprobs=st.tuples(st.floats(-3.0, 0.0), st.floats(-3.0, 0.0)),
    no_speech=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
    kind=st.sampled_from(["action", "evaluation", None]),
    t=st.floats(0.0, 1.0),
)
def test_a_judgement_at_any_threshold_is_the_one_at_zero_thresholded(
    auto, texts, logprobs, no_speech, kind, t
):
    """What the threshold curves rely on: the second look changes the judgement, not how a
    threshold acts on it (a delivered command's confidence is the one compared)."""
    second = Hypothesis(texts[1], (), "es", frames=80, logprob=logprobs[1], no_speech=no_speech[1])
    h = Hypothesis(texts[0], (), "es", frames=80, logprob=logprobs[0], no_speech=no_speech[0],
                   slowed=second)  # fmt: skip
    zero, u = at(auto, 0.0).judge(h, kind), at(auto, t).judge(h, kind)
    assert u.confidence == zero.confidence and u.slowed == zero.slowed
    assert u.command == (zero.command if zero.confidence >= t else None)


def mock_decoder(monkeypatch, heard, calls):
    """WhisperRecognizer.decode_many mocked: a clip is heard as `heard(clip)`; the length of
    every clip decoded is noted in `calls` (a slowed clip is longer)."""

    def decode_many(self, clips, shortlist=None, again=None):
        calls.extend(len(c) for c in clips)
        return [heard(c) for c in clips]

    monkeypatch.setattr(wh.WhisperRecognizer, "decode_many", decode_many)


def tone(n: int = 16000) -> np.ndarray:
    return (np.sin(np.arange(n) / 5) * 8000).astype(np.int16)  # loud enough to decode


def test_only_an_unsure_clip_is_heard_again_slowed(auto, monkeypatch):
    calls = []
    mock_decoder(monkeypatch, lambda c: UNSURE if len(c) == 16000 else SURE, calls)
    (h,) = auto.hear_many([tone()], ["action"])
    up, down = wh.SLOW["es"]
    assert calls == [16000, -(-16000 * up // down)]  # the clip, then once slowed
    assert h.slowed is not None and h.slowed.text == SURE.text and h.checked == ("action",)
    assert h.slowed.checked == ("action",)
    assert Hypothesis.from_json(json.loads(json.dumps(h.to_json()))) == h  # the cache's form
    assert auto.judge(h, "action").command == "back"
    calls.clear()
    mock_decoder(monkeypatch, lambda c: SURE, calls)
    (g,) = auto.hear_many([tone()], ["action"])
    assert calls == [16000] and g.slowed is None  # sure at once: heard once


def test_a_cached_hypothesis_judged_as_a_new_kind_gets_its_second_look(auto, monkeypatch):
    """Sure as an action, so heard once; judged later as an evaluation (which it is not
    sure of), `complete` hears it slowed then, and not again once it has."""
    calls = []
    mock_decoder(monkeypatch, lambda c: SURE, calls)
    (h,) = auto.hear_many([tone()], ["action"])
    assert h.slowed is None and calls == [16000]
    assert auto.complete([tone()], [h], [frozenset(["action"])])[0] is h  # nothing missing
    (g,) = auto.complete([tone()], [h], [frozenset(["evaluation"])])
    assert g.slowed is not None and len(calls) == 2 and g.checked == ("action", "evaluation")
    assert auto.complete([tone()], [g], [frozenset(["evaluation"])])[0] is g
    assert len(calls) == 2


@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng makes the clips")
def test_a_high_voice_misheard_at_once_is_heard_right_slowed(d):
    """espeak-ng's own female variants (tuning voices of the corpus, at its stock pitch),
    which Whisper base mishears the first time ("solía" for "subir", "good, bad" for "move
    back"): heard right on the second look, and rejected with it off."""
    from dronecoach.speech.evaluation import stock_espeak

    said = {"es": ("subir", "es+f3", 150, "up"), "en": ("move back", "en-us+f3", 210, "back")}
    for lang, (words, voice, rate, command) in said.items():
        x = stock_espeak(words, voice, rate)
        p = SpeechPipeline(d, lang, PipelineOptions(recognizer="auto"))
        u = p.understand(x)
        assert u.command == command and u.slowed and u.confidence >= 0.5, u
        h = p.hear(x)
        once = p.judge(dataclasses.replace(h, slowed=None))
        assert once.command is None, once  # the first hearing alone: rejected
