"""A minimal ctypes binding to libespeak-ng as shipped by the `espeakng-loader` wheel.

Why ctypes and not a CLI: the wheel bundles the library and its voice data, so `pip install`
alone sets up synthesis and phonemisation; no system package, no subprocess per phrase. The
library keeps global state (current voice, parameters), so every call goes through one lock
and sets the voice it needs.
"""

from __future__ import annotations

import ctypes
import os
import threading
from functools import lru_cache

import numpy as np

AUDIO_OUTPUT_SYNCHRONOUS = 2
CHARS_UTF8 = 1
PHONEMES_IPA = 0x02
RATE, VOLUME, PITCH, RANGE = 1, 2, 3, 4

_LOCK = threading.Lock()
_CALLBACK = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.c_void_p
)


class _Espeak:
    def __init__(self) -> None:
        import espeakng_loader

        lib = ctypes.CDLL(espeakng_loader.get_library_path())
        lib.espeak_Initialize.restype = ctypes.c_int
        lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
        lib.espeak_SetVoiceByName.restype = ctypes.c_int
        lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
        lib.espeak_TextToPhonemes.argtypes = [
            ctypes.POINTER(ctypes.c_void_p),
            ctypes.c_int,
            ctypes.c_int,
        ]
        lib.espeak_TextToPhonemes.restype = ctypes.c_char_p
        lib.espeak_Synth.argtypes = [
            ctypes.c_void_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int, ctypes.c_uint,
            ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p,
        ]  # fmt: skip
        lib.espeak_SetSynthCallback.argtypes = [_CALLBACK]
        lib.espeak_ng_SetRandSeed.argtypes = [ctypes.c_long]
        lib.espeak_Synchronize.restype = ctypes.c_int
        data = espeakng_loader.get_data_path().encode()
        self.sample_rate = lib.espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, data, 0)
        if self.sample_rate <= 0:
            raise RuntimeError("libespeak-ng failed to initialise")
        self._chunks: list[np.ndarray] = []

        def on_audio(wav, n, _events):  # called by the library during espeak_Synth
            if wav and n > 0:
                self._chunks.append(np.ctypeslib.as_array(wav, shape=(n,)).copy())
            return 0

        self._cb = _CALLBACK(on_audio)  # keep a reference: the library holds a raw pointer
        lib.espeak_SetSynthCallback(self._cb)
        self.lib = lib

    def set_voice(self, voice: str) -> None:
        if self.lib.espeak_SetVoiceByName(voice.encode()) != 0:
            raise ValueError(f"espeak-ng has no voice {voice!r}")

    def phonemes(self, text: str, voice: str) -> str:
        with _LOCK:
            self.set_voice(voice)
            buf = ctypes.create_string_buffer(text.encode("utf-8"))
            ptr = ctypes.c_void_p(ctypes.addressof(buf))
            parts = []
            while ptr.value:
                out = self.lib.espeak_TextToPhonemes(ctypes.byref(ptr), CHARS_UTF8, PHONEMES_IPA)
                if out:
                    parts.append(out.decode("utf-8"))
            return " ".join(p.strip() for p in parts if p.strip())

    def _synth_unlocked(
        self, text: str, voice: str, rate: int, pitch: int, pitch_range: int, seed: int
    ) -> np.ndarray:
        """Synthesise in this process (callers hold _LOCK; see `synthesize` for why a fork)."""
        self.set_voice(voice)
        self.lib.espeak_SetParameter(RATE, rate, 0)
        self.lib.espeak_SetParameter(PITCH, pitch, 0)
        self.lib.espeak_SetParameter(RANGE, pitch_range, 0)
        self._chunks = []
        self.lib.espeak_ng_SetRandSeed(seed)
        data = text.encode("utf-8") + b"\0"
        self.lib.espeak_Synth(data, len(data), 0, 0, 0, CHARS_UTF8, None, None)
        self.lib.espeak_Synchronize()
        chunks, self._chunks = self._chunks, []
        return np.concatenate(chunks) if chunks else np.zeros(0, np.int16)


@lru_cache(maxsize=1)
def engine() -> _Espeak:
    """The process-wide espeak-ng instance (initialised on first use, about 10 ms)."""
    return _Espeak()


def phonemize(text: str, voice: str) -> str:
    """IPA phonemes of `text` in espeak-ng's `voice` (a language code such as 'en-us', 'es')."""
    return engine().phonemes(text, voice)


def synthesize(
    text: str, voice: str, rate: int = 160, pitch: int = 50, pitch_range: int = 50, seed: int = 1
) -> tuple[np.ndarray, int]:
    """(int16 samples, sample rate) of `text` spoken by `voice` (e.g. 'en-us+f3').

    libespeak-ng keeps waveform state from one utterance to the next that no API resets (a
    function-static pitch-flutter index in wavegen.c), so the same call gives slightly
    different samples depending on what was said before. Each utterance is therefore
    synthesised in a forked child of a process that never synthesises itself: every clip
    starts from the same state, and a rebuilt corpus is byte-identical whatever its order.
    """
    e = engine()
    if not hasattr(os, "fork"):  # pragma: no cover - Windows: order-dependent samples
        with _LOCK:
            return e._synth_unlocked(text, voice, rate, pitch, pitch_range, seed), e.sample_rate
    with _LOCK:
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # child: synthesise, send, exit without running parent's cleanup
            code = 1
            try:
                os.close(r)
                x = e._synth_unlocked(text, voice, rate, pitch, pitch_range, seed)
                with os.fdopen(w, "wb") as f:
                    f.write(x.astype("<i2").tobytes())
                code = 0
            finally:
                os._exit(code)
        os.close(w)
        with os.fdopen(r, "rb") as f:
            data = f.read()
        _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"espeak-ng failed to synthesise {text!r} with voice {voice!r}")
    return np.frombuffer(data, dtype="<i2").astype(np.int16), e.sample_rate
