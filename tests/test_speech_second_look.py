"""Whisper's second look: a clip the first hearing is unsure of is slowed and heard again
(and with two looks, still unsure, slowed more and heard a third time). The judging rule on
hand-made hypotheses (no model), which clips are heard again with the decoder mocked (in one
pass and when a cached hypothesis is completed), and the real model on a clip of a high voice
that only the slowed hearing gets right."""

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
    third = dataclasses.replace(UNSURE, slowed=dataclasses.replace(UNSURE, slowed=SURE))
    assert auto.judge(third, "action") == u  # the third look's hearing, surer than both
    none = dataclasses.replace(UNSURE, slowed=dataclasses.replace(UNSURE, slowed=UNSURE))
    assert "; slowed: " in auto.judge(none, "action").reason
    assert "; slowed more: " in auto.judge(none, "action").reason  # each hearing's reason
    off = SpeechPipeline(d, "es", PipelineOptions(recognizer="whisper", rescore="off"))
    assert off.judge(dataclasses.replace(UNSURE, slowed=SURE), "action").command is None


@settings(max_examples=60, deadline=None)
@given(
    heard=st.lists(
        st.tuples(st.sampled_from(TEXTS), st.floats(-3.0, 0.0), st.floats(0.0, 1.0)),
        min_size=2,
        max_size=3,
    ),
    kind=st.sampled_from(["action", "evaluation", None]),
    t=st.floats(0.0, 1.0),
)
def test_a_judgement_at_any_threshold_is_the_one_at_zero_thresholded(auto, heard, kind, t):
    """What the threshold curves rely on: the looks change the judgement, not how a
    threshold acts on it (a delivered command's confidence is the one compared)."""
    h = None
    for text, logprob, no_speech in reversed(heard):  # the first hearing, then each look
        h = Hypothesis(text, (), "es", frames=80, logprob=logprob, no_speech=no_speech, slowed=h)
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
    assert calls == [16000, slowed_size(0)]  # the clip, then once slowed: sure, no third
    assert h.slowed is not None and h.slowed.text == SURE.text and h.checked == ("action",)
    assert h.slowed.checked == ("action",) and h.slowed.slowed is None
    assert Hypothesis.from_json(json.loads(json.dumps(h.to_json()))) == h  # the cache's form
    assert auto.judge(h, "action").command == "back"
    calls.clear()
    mock_decoder(monkeypatch, lambda c: SURE, calls)
    (g,) = auto.hear_many([tone()], ["action"])
    assert calls == [16000] and g.slowed is None  # sure at once: heard once


@pytest.fixture
def two_looks(monkeypatch):
    """Spanish looks twice (the fourteenth pass's option): 4/3, then 5/3."""
    monkeypatch.setattr(wh, "SLOW", {**wh.SLOW, "es": ((4, 3), (5, 3))})


def slowed_size(look: int, n: int = 16000) -> int:
    """The length of an n-sample clip at a look (resampled by its up/down ratio)."""
    up, down = wh.SLOW["es"][look]
    return -(-n * up // down)


def test_a_clip_unsure_at_the_second_look_is_heard_at_the_third(auto, monkeypatch, two_looks):
    """With two looks: the third hearing (5/3) where the second (4/3) is unsure too, each a
    resampling of the clip itself, and the judgement takes the surest."""
    calls = []
    mock_decoder(monkeypatch, lambda c: SURE if len(c) == slowed_size(1) else UNSURE, calls)
    (h,) = auto.hear_many([tone()], ["action"])
    assert calls == [16000, slowed_size(0), slowed_size(1)]
    assert h.slowed.text == UNSURE.text and h.slowed.slowed.text == SURE.text
    assert h.slowed.slowed.checked == ("action",) and h.slowed.slowed.slowed is None
    assert Hypothesis.from_json(json.loads(json.dumps(h.to_json()))) == h  # the cache's form
    u = auto.judge(h, "action")
    assert u.command == "back" and u.slowed


@pytest.mark.parametrize("looks", [((4, 3),), ((4, 3), (5, 3))])
def test_a_cached_hypothesis_judged_as_a_new_kind_gets_its_looks(auto, monkeypatch, looks):
    """Sure as an action, so heard once; judged later as an evaluation (which it is not
    sure of), `complete` hears it slowed then (at every look: no look is sure of it as an
    evaluation either), and not again once it has."""
    monkeypatch.setattr(wh, "SLOW", {**wh.SLOW, "es": looks})
    calls = []
    mock_decoder(monkeypatch, lambda c: SURE, calls)
    (h,) = auto.hear_many([tone()], ["action"])
    assert h.slowed is None and calls == [16000]
    assert auto.complete([tone()], [h], [frozenset(["action"])])[0] is h  # nothing missing
    (g,) = auto.complete([tone()], [h], [frozenset(["evaluation"])])
    assert calls == [16000, *(slowed_size(k) for k in range(len(looks)))]
    assert g.checked == ("action", "evaluation")
    assert (g.slowed.slowed is not None) == (len(looks) == 2)
    assert auto.complete([tone()], [g], [frozenset(["evaluation"])])[0] is g
    assert len(calls) == 1 + len(looks)


def test_completing_a_slowed_hearing_hears_its_next_look(auto, monkeypatch, two_looks):
    """A clip heard slowed as an action (sure there at the second look) and judged later as
    an evaluation: its second look's hearing is completed in turn, with the third look."""
    calls = []
    mock_decoder(monkeypatch, lambda c: UNSURE if len(c) == 16000 else SURE, calls)
    (h,) = auto.hear_many([tone()], ["action"])
    assert h.slowed.slowed is None and len(calls) == 2
    (g,) = auto.complete([tone()], [h], [frozenset(["evaluation"])])
    assert calls[2:] == [slowed_size(1)]  # the first hearing stays; the third look is new
    assert g.slowed.checked == ("action", "evaluation") and g.slowed.slowed is not None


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
