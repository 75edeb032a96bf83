"""espeak-ng synthesis does not depend on what the process did before (the synthesis zygote)."""

from __future__ import annotations

import hashlib
import os
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.speech import espeak

PHRASES = [("go back", "en-us"), ("turn left", "en-us+f3"), ("atrás", "es"), ("muy bien", "es+m2")]


def digest() -> str:
    h = hashlib.sha256()
    for text, voice in PHRASES:
        x, sr = espeak.synthesize(text, voice, rate=150, seed=3)
        assert sr > 0 and len(x) > 1000
        h.update(x.tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def first() -> str:
    return digest()


@pytest.fixture(scope="module")
def first_atras() -> str:
    x, _ = espeak.synthesize(*PHRASES[2], rate=150, seed=3)
    return hashlib.sha256(x.tobytes()).hexdigest()


def test_synthesis_is_the_same_after_phonemising_many_random_strings(first):
    """Phonemising many strings in this process changed what the engine's next utterances
    sounded like (here: after about 120 random strings of letters, digits and punctuation; the
    pocketsphinx paper-names test failed after the Whisper tests had run in its worker).
    Synthesis now never happens in a process that used the engine."""
    r = random.Random(0)
    chars = "abcdefghijklmnopqrstuvwxyz áéíóúñ,.?!0123456789"
    for _ in range(300):
        text = "".join(r.choice(chars) for _ in range(r.randint(1, 40)))
        espeak.phonemize(text, r.choice(["en-us", "es"]))
    assert digest() == first


@settings(max_examples=150, deadline=None)
@given(st.text(min_size=0, max_size=40))
def test_any_phonemised_text_leaves_synthesis_unchanged(first_atras, text):
    """The same, for any text (the examples' phonemisations accumulate in this process)."""
    espeak.phonemize(text, "es")
    x, _ = espeak.synthesize(*PHRASES[2], rate=150, seed=3)
    assert hashlib.sha256(x.tobytes()).hexdigest() == first_atras


def test_a_forked_process_synthesises_the_same_with_its_own_zygote(first):
    """An executor's forked worker must not talk over its parent's pipes."""
    espeak.synthesize("stop", "en-us")  # the parent's zygote exists before the fork
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child reports through the pipe
        code = 1
        try:
            os.close(r)
            os.write(w, digest().encode())
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    with os.fdopen(r) as f:
        got = f.read()
    os.waitpid(pid, 0)
    assert got == first
    assert digest() == first  # and the parent's zygote still answers


def test_an_unknown_voice_is_a_clear_error_and_the_next_call_works(first):
    with pytest.raises(RuntimeError, match="no-such-voice"):
        espeak.synthesize("stop", "no-such-voice")
    assert digest() == first
