"""Text -> phonemes: espeak-ng IPA, mapped to ARPAbet (the recogniser's phone set) and to a
broad one-letter alphabet shared by all languages (what the matcher compares).

Why a broad alphabet: the hypothesis may come out in another language's words (free-form
English decoding of Spanish speech) or another accent; collapsing near phones (e/ɛ/eɪ,
β/b/v, ð/d, θ/t, ʃ/tʃ/dʒ, ...) makes the Levenshtein distance count real differences only.
"""

from __future__ import annotations

import re
from functools import lru_cache

from dronecoach.speech import espeak

# espeak-ng IPA segment -> ARPAbet phones; longest segments are matched first.
IPA_TO_ARPABET: dict[str, tuple[str, ...]] = {
    "tʃ": ("CH",), "dʒ": ("JH",), "aɪ": ("AY",), "aʊ": ("AW",), "eɪ": ("EY",), "oʊ": ("OW",),
    "əʊ": ("OW",), "ɔɪ": ("OY",), "ɜː": ("ER",), "ɑː": ("AA",), "iː": ("IY",), "uː": ("UW",),
    "ɔː": ("AO",), "ɚ": ("ER",), "ɝ": ("ER",), "ɪɹ": ("IH", "R"), "ɛɹ": ("EH", "R"),
    "a": ("AA",), "ɑ": ("AA",), "ɒ": ("AA",), "æ": ("AE",), "ʌ": ("AH",), "ə": ("AH",),
    "ɐ": ("AH",), "e": ("EY",), "ɛ": ("EH",), "ɜ": ("ER",), "i": ("IY",), "ɪ": ("IH",),
    "ᵻ": ("IH",), "y": ("IY",), "o": ("OW",), "ɔ": ("AO",), "u": ("UW",), "ʊ": ("UH",),
    "b": ("B",), "β": ("B",), "v": ("V",), "d": ("D",), "ð": ("DH",), "t": ("T",),
    "θ": ("TH",), "ɡ": ("G",), "g": ("G",), "ɣ": ("G",), "k": ("K",), "p": ("P",),
    "f": ("F",), "s": ("S",), "z": ("Z",), "ʃ": ("SH",), "ʒ": ("ZH",), "x": ("HH",),
    "h": ("HH",), "l": ("L",), "ɫ": ("L",), "ʎ": ("Y",), "ɹ": ("R",), "ɾ": ("R",),
    "r": ("R",), "ʁ": ("R",), "m": ("M",), "n": ("N",), "ŋ": ("NG",), "ɲ": ("N", "Y"),
    "w": ("W",), "j": ("Y",), "ʝ": ("Y",),
}  # fmt: skip
_SEGMENTS = sorted(IPA_TO_ARPABET, key=len, reverse=True)
_DROP = re.compile(r"[ˈˌ\-_ˑ̃͡‿|()0-9]")

# ARPAbet -> broad class letters (vowels a e i o u; merged consonant classes).
ARPABET_TO_BROAD: dict[str, str] = {
    "AA": "a", "AE": "a", "AH": "a", "AO": "o", "AW": "au", "AY": "ai", "EH": "e", "ER": "er",
    "EY": "e", "IH": "i", "IY": "i", "OW": "o", "OY": "oi", "UH": "u", "UW": "u",
    "B": "b", "V": "b", "P": "p", "D": "d", "DH": "d", "T": "t", "TH": "t", "G": "g",
    "K": "k", "F": "f", "S": "s", "Z": "s", "SH": "c", "ZH": "c", "CH": "c", "JH": "c",
    "HH": "h", "L": "l", "R": "r", "M": "m", "N": "n", "NG": "n", "W": "w", "Y": "y",
}  # fmt: skip


def ipa(text: str, voice: str) -> str:
    """espeak-ng IPA of a text (words separated by spaces)."""
    return espeak.phonemize(text, voice)


def ipa_to_arpabet(ipa_text: str) -> list[str]:
    """ARPAbet phones of an IPA string (stress, length and unknown symbols dropped)."""
    s = _DROP.sub("", ipa_text).replace("ː", "ː")
    out: list[str] = []
    i = 0
    while i < len(s):
        for seg in _SEGMENTS:
            if s.startswith(seg, i):
                out.extend(IPA_TO_ARPABET[seg])
                i += len(seg)
                break
        else:
            i += 1  # spaces, length marks after an unlisted vowel, rare symbols
    return out


def arpabet_to_broad(phones: list[str]) -> str:
    """Broad one-letter string of ARPAbet phones (stress digits ignored)."""
    return "".join(ARPABET_TO_BROAD.get(p.rstrip("012"), "") for p in phones)


@lru_cache(maxsize=65536)
def arpabet(text: str, voice: str) -> tuple[str, ...]:
    """ARPAbet phones of a text in the language of espeak `voice` (cached)."""
    return tuple(ipa_to_arpabet(ipa(text, voice))) if text.strip() else ()


@lru_cache(maxsize=65536)
def broad(text: str, voice: str) -> str:
    """Broad phoneme string of a text in the language of espeak `voice` (cached)."""
    return arpabet_to_broad(list(arpabet(text, voice)))
