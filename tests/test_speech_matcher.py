"""Matching: every phrase maps to itself, out-of-domain text is rejected, nothing crashes."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.speech.dictionary import COMMANDS, kind_of, load_dictionary
from dronecoach.speech.matcher import PhonemeMatcher, TextMatcher

D = load_dictionary()
MATCHERS = {
    (cls.__name__, lang): cls(D, lang)
    for cls in (PhonemeMatcher, TextMatcher)
    for lang in D.languages
}


@pytest.mark.parametrize("key", sorted(MATCHERS))
def test_every_phrase_maps_to_its_command(key):
    m = MATCHERS[key]
    lang = key[1]
    for command, phrase in D.entries(lang):
        for kind in (None, kind_of(command)):
            got = m.match(phrase, kind)
            assert got.command == command, (phrase, kind, got)
            assert got.distance == 0 and got.confidence == 1.0


@pytest.mark.parametrize("key", sorted(MATCHERS))
@pytest.mark.parametrize(
    "text", ["", "   ", "the weather is nice today", "banana split with cream", "¿qué hora es?"]
)
def test_out_of_domain_text_is_rejected(key, text):
    got = MATCHERS[key].match(text)
    assert got.command is None and got.kind is None
    assert got.confidence < MATCHERS[key].threshold


def test_kind_restriction_changes_the_answer():
    m = MATCHERS[("PhonemeMatcher", "en")]
    assert m.match("bad", "evaluation").command == "bad"
    assert m.match("bad", "action").command is None  # no action is close to "bad"
    # one text, two kinds, two answers: "gone" is nearest "bad" / "go up"
    assert m.match("gone", "evaluation").command == "bad"
    assert m.match("gone", "action").command == "up"


def test_phoneme_matching_reads_english_words_as_spanish_sounds():
    """Free-form English decoding of Spanish speech: sounds match where letters do not."""
    pm, tm = MATCHERS[("PhonemeMatcher", "es")], MATCHERS[("TextMatcher", "es")]
    assert pm.match("sue bay", "action", text_lang="en").command == "up"
    assert tm.match("sue bay", "action", text_lang="en").command != "up"


def test_threshold_bounds():
    with pytest.raises(ValueError):
        PhonemeMatcher(D, "en", threshold=1.5)
    strict = PhonemeMatcher(D, "en", threshold=1.0)
    assert strict.match("go hop").command is None
    assert strict.match("go up").command == "up"


@settings(max_examples=300, deadline=None)
@given(text=st.text(max_size=60), kind=st.sampled_from([None, "action", "evaluation"]))
def test_matching_never_crashes_and_returns_a_known_command_or_none(text, kind):
    for (_, lang), m in MATCHERS.items():
        got = m.match(text, kind, text_lang=lang)
        assert got.command is None or got.command in COMMANDS
        if got.command is not None:
            assert got.kind == kind_of(got.command)
            assert kind is None or got.kind == kind
            assert got.confidence >= m.threshold
        assert 0.0 <= got.confidence <= 1.0
