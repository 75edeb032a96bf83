"""Matching: every phrase maps to itself, out-of-domain text is rejected, nothing crashes."""

from __future__ import annotations

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from rapidfuzz.distance import Levenshtein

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
    assert m.match("awful", "action").command is None  # no action is close to it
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


# --- phoneme-level matching of a phone hypothesis (what the phone loop hears) ---------------

PM = {lang: PhonemeMatcher(D, lang, 0.0) for lang in D.languages}


def _phones(lang: str, phrase: str) -> list[str]:
    from dronecoach.speech import phonemes

    return list(phonemes.arpabet(phrase, D.voices[lang]))


def _margin(lang: str, cmd: str, phrase: str) -> int:
    """Broad-phoneme edits from a phrase to the closest phrase of another command of its kind."""
    m = PM[lang]
    code = m.phrase_code(phrase)
    others = [m.phrase_code(p) for c, p in D.entries(lang, kind_of(cmd)) if c != cmd]
    return min(Levenshtein.distance(code, o) for o in others)


PHONES = sorted({p for lang in D.languages for _, ph in D.entries(lang) for p in _phones(lang, ph)})


@settings(max_examples=300, deadline=None)
@given(
    lang=st.sampled_from(sorted(D.languages)),
    pick=st.integers(min_value=0),
    edit=st.sampled_from(["substitute", "delete", "insert"]),
    where=st.integers(min_value=0),
    phone=st.sampled_from(PHONES),
)
def test_one_phoneme_off_still_lands_on_its_command(lang, pick, edit, where, phone):
    """A near-miss pronunciation (one phoneme substituted, dropped or added) of a phrase is
    still closest to that phrase's command, whenever the edit moved it less than half way to
    another command's phrase (then no other phrase can be nearer in edits; the matcher's
    length normalisation must not change that)."""
    from dronecoach.speech import phonemes

    cmd, phrase = D.entries(lang)[pick % len(D.entries(lang))]
    ph = _phones(lang, phrase)
    i = where % (len(ph) + (edit == "insert"))
    if edit == "substitute":
        ph[i] = phone
    elif edit == "delete" and len(ph) > 2:
        del ph[i]
    elif edit == "insert":
        ph.insert(i, phone)
    code = PM[lang].phrase_code(phrase)
    moved = Levenshtein.distance(code, phonemes.arpabet_to_broad(ph))
    assume(2 * moved < _margin(lang, cmd, phrase))
    best = PM[lang].phone_distances(ph, kind_of(cmd))
    assert best[0][1] == cmd, (phrase, ph, best[:3])
    assert best[0][0] <= moved / max(1, len(code)) + 1e-9


@settings(max_examples=100, deadline=None)
@given(lang=st.sampled_from(sorted(D.languages)), pick=st.integers(min_value=0))
def test_exact_phones_of_a_phrase_are_at_distance_zero(lang, pick):
    cmd, phrase = D.entries(lang)[pick % len(D.entries(lang))]
    best = PM[lang].phone_distances(_phones(lang, phrase), kind_of(cmd))
    assert best[0][0] == 0.0 and any(c == cmd for d, c, _ in best if d == 0.0)


@pytest.mark.parametrize(
    "lang, text, command",
    [("en", "go backwards", "back"), ("en", "go forwards", "forward"),
     ("en", "turn to the left", "turn_left"), ("es", "vete a la derecha", "right"),
     ("es", "gira hacia derecha", "turn_right"), ("es", "muy muy mal", "very_bad"),
     ("es", "vete a la izquierda", "left"), ("es", "perfecta", "perfect"),
     ("es", "sube arriba", "up")],
)  # fmt: skip
def test_near_miss_phrasings_land_on_their_command(lang, text, command):
    got = MATCHERS[("PhonemeMatcher", lang)].match(text, kind_of(command))
    assert got.command == command, got
    best = PM[lang].phone_distances(_phones(lang, text), kind_of(command))
    assert best[0][1] == command, best[:3]


def test_a_phone_string_far_from_everything_is_far():
    best = PM["en"].phone_distances(
        ["S", "IY", "K", "S", "T", "IY", "N", "S", "EH", "V", "AH", "N"], "action"
    )
    assert best[0][0] > 0.6
