"""Domain matching: a recogniser hypothesis -> the closest dictionary command, or nothing.

The closest phrase by Levenshtein distance wins (ties: the first phrase in file order), as in
Twiefel et al. 2014 / Contreras et al. 2020; confidence = 1 - min(1, d / len(best phrase)).
Unlike those, a hypothesis whose confidence is below `threshold` is *rejected* (command None):
an out-of-domain or empty utterance must give no advice rather than random advice.

`PhonemeMatcher` compares broad phoneme strings (see `phonemes`); `TextMatcher` compares
normalised letters, the baseline the phoneme matcher is measured against.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass

from rapidfuzz.distance import Levenshtein
from rapidfuzz.process import extractOne

from dronecoach.speech import phonemes
from dronecoach.speech.dictionary import KINDS, Dictionary, kind_of, normalize_text

DEFAULT_THRESHOLD = 0.5


@dataclass(frozen=True)
class Match:
    """What a hypothesis was taken for. `command` None = rejected."""

    text: str
    command: str | None
    kind: str | None
    phrase: str | None
    distance: float
    confidence: float


def ascii_letters(text: str) -> str:
    """Normalised text without accents or spaces (the text matcher's alphabet)."""
    decomposed = unicodedata.normalize("NFKD", normalize_text(text))
    return "".join(c for c in decomposed if c.isascii() and c.isalnum())


class _Matcher:
    """Shared argmin-with-threshold over one language's phrases, optionally one kind."""

    def __init__(self, dictionary: Dictionary, lang: str, threshold: float = DEFAULT_THRESHOLD):
        if not 0.0 <= threshold <= 1.0:
            raise ValueError("threshold must be within [0, 1]")
        dictionary.require(lang)
        self.dictionary, self.lang, self.threshold = dictionary, lang, threshold
        self._choices: dict[str | None, tuple[list[str], list[tuple[str, str]]]] = {}
        for kind in (None, *KINDS):
            entries = dictionary.entries(lang, kind)
            self._choices[kind] = ([self.encode_phrase(p) for _, p in entries], entries)

    def encode_phrase(self, phrase: str) -> str:
        raise NotImplementedError

    def encode_hypothesis(self, text: str, text_lang: str | None) -> str:
        raise NotImplementedError

    def match(self, text: str, kind: str | None = None, text_lang: str | None = None) -> Match:
        """Closest command of `kind` (None: any) to `text`, words of language `text_lang`."""
        if kind is not None and kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS} or None")
        return self.match_encoded(text, self.encode_hypothesis(text, text_lang), kind)

    def match_encoded(self, text: str, code: str, kind: str | None) -> Match:
        choices, entries = self._choices[kind]
        if not code:
            return Match(text, None, None, None, float("inf"), 0.0)
        _, dist, i = extractOne(code, choices, scorer=Levenshtein.distance)
        command, phrase = entries[i]
        confidence = 1.0 - min(1.0, dist / max(1, len(choices[i])))
        if confidence < self.threshold:
            return Match(text, None, None, phrase, float(dist), confidence)
        return Match(text, command, kind_of(command), phrase, float(dist), confidence)


class PhonemeMatcher(_Matcher):
    """Levenshtein over broad phonemes; the hypothesis is phonemised in its own language."""

    def phone_distances(self, phones: tuple[str, ...] | list[str], kind: str | None = None):
        """(normalised distance, command, phrase) of a phone hypothesis (ARPAbet, e.g. the
        phone loop's) to every phrase of `kind`, closest first; distance = Levenshtein over
        broad phonemes / phrase length (0 = identical; 1 = as far as the phrase is long).
        Closest = fewest edits (as the paper's argmin), then the smaller normalised distance,
        then file order: normalising first would let a long phrase beat a short one that is
        fewer edits away ("mmal": 1 edit from "mal", 2 from "muy mal", both 1/3)."""
        choices, entries = self._choices[kind]
        code = phonemes.arpabet_to_broad(list(phones))
        raw = [Levenshtein.distance(code, c) for c in choices]
        out = [
            (r, r / max(1, len(c)), cmd, phrase)
            for r, c, (cmd, phrase) in zip(raw, choices, entries, strict=True)
        ]
        out.sort(key=lambda t: (t[0], t[1]))  # stable: ties keep file order
        return [(d, cmd, phrase) for _, d, cmd, phrase in out]

    def choices(self, kind: str | None = None) -> tuple[list[str], list[tuple[str, str]]]:
        """(encoded phrases, (command, phrase) entries) of `kind`, in file order."""
        return self._choices[kind]

    def phrase_code(self, phrase: str) -> str:
        return self.encode_phrase(phrase)

    def encode_phrase(self, phrase: str) -> str:
        return phonemes.broad(phrase, self.dictionary.voices[self.lang])

    def encode_hypothesis(self, text: str, text_lang: str | None) -> str:
        norm = normalize_text(text)
        if not norm:
            return ""
        voice = self.dictionary.voices.get(text_lang or self.lang, text_lang or self.lang)
        return phonemes.broad(norm, voice)


class TextMatcher(_Matcher):
    """Levenshtein over normalised letters (accents and spaces removed)."""

    def encode_phrase(self, phrase: str) -> str:
        return ascii_letters(phrase)

    def encode_hypothesis(self, text: str, text_lang: str | None) -> str:
        return ascii_letters(text)


MATCHERS = {"phoneme": PhonemeMatcher, "text": TextMatcher}


def make_matcher(
    name: str, dictionary: Dictionary, lang: str, threshold: float = DEFAULT_THRESHOLD
) -> _Matcher:
    """A matcher by name ('phoneme' or 'text')."""
    return MATCHERS[name](dictionary, lang, threshold)
