"""A minimal ctypes binding to libespeak-ng as shipped by the `espeakng-loader` wheel.

Why ctypes and not a CLI: the wheel bundles the library and its voice data, so `pip install`
alone sets up synthesis and phonemisation; no system package, no subprocess per phrase. The
library keeps global state (current voice, parameters), so every call goes through one lock
and sets the voice it needs.
"""

from __future__ import annotations

import atexit
import ctypes
import json
import os
import subprocess
import sys
import threading
from functools import lru_cache
from pathlib import Path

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

    libespeak-ng keeps state from one call to the next that no API resets: a function-static
    pitch-flutter index in wavegen.c changes with every utterance, and phonemising some texts
    (punctuation, digits, random strings) changes what a later utterance sounds like. So no
    utterance is synthesised in a process that has used the engine: each is synthesised in a
    forked child of a *synthesis zygote*, a separate interpreter that initialised the engine
    and never used it. Every clip starts from the same state, whatever this process phonemised
    or synthesised before, and a rebuilt corpus is byte-identical whatever its order.
    """
    if not hasattr(os, "fork"):  # pragma: no cover - Windows: order-dependent samples
        e = engine()
        with _LOCK:
            return e._synth_unlocked(text, voice, rate, pitch, pitch_range, seed), e.sample_rate
    request = {"text": text, "voice": voice, "rate": rate, "pitch": pitch}
    request |= {"range": pitch_range, "seed": seed}
    with _LOCK:
        data, sample_rate = _zygote().ask(request)
    return np.frombuffer(data, dtype="<i2").astype(np.int16), sample_rate


class _Zygote:
    """The synthesis zygote of this process (see `synthesize`): a fresh interpreter that
    answers one request (a JSON line) with a header line ("ok RATE NBYTES" or "error TEXT")
    and the samples, each synthesised in a child it forks for it. It exits when this process
    closes its stdin (at exit, or when this process ends)."""

    def __init__(self) -> None:
        src = Path(__file__).resolve().parents[2]  # the folder that holds this dronecoach
        code = f"import sys; sys.path.insert(0, {str(src)!r}); "
        code += "from dronecoach.speech.espeak import _serve; _serve()"
        self.owner = os.getpid()
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE
        )

    def ask(self, request: dict) -> tuple[bytes, int]:
        try:
            self.proc.stdin.write(json.dumps(request).encode() + b"\n")
            self.proc.stdin.flush()
            head = self.proc.stdout.readline().decode().split(" ", 2)
        except (BrokenPipeError, OSError):
            head = []
        if head[:1] == ["ok"]:
            sample_rate, n = int(head[1]), int(head[2])
            data = self.proc.stdout.read(n)
            if len(data) == n:
                return data, sample_rate
        why = (head[1:] and " ".join(head[1:]).strip()) or "the synthesis process ended"
        raise RuntimeError(
            f"espeak-ng failed to synthesise {request['text']!r} with voice "
            f"{request['voice']!r}: {why}"
        )

    def close(self) -> None:
        if self.owner == os.getpid() and self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:  # pragma: no cover - a hung engine
                self.proc.kill()


_ZYGOTE: _Zygote | None = None


def _zygote() -> _Zygote:
    """This process's zygote, started on first use; a forked process (an executor's worker)
    starts its own rather than talk over its parent's pipes."""
    global _ZYGOTE
    z = _ZYGOTE
    if z is None or z.owner != os.getpid() or z.proc.poll() is not None:
        z = _ZYGOTE = _Zygote()
        atexit.register(z.close)
    return z


def _serve() -> None:
    """The zygote's loop (`_Zygote`): initialise the engine, never use it, fork per request."""
    e = engine()
    out = sys.stdout.buffer
    for line in sys.stdin.buffer:
        q = json.loads(line)
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # child: synthesise, send, exit without running the zygote's cleanup
            code = 1
            try:
                os.close(r)
                x = e._synth_unlocked(
                    q["text"], q["voice"], q["rate"], q["pitch"], q["range"], q["seed"]
                )
                with os.fdopen(w, "wb") as f:
                    f.write(x.astype("<i2").tobytes())
                code = 0
            finally:
                os._exit(code)
        os.close(w)
        with os.fdopen(r, "rb") as f:
            data = f.read()
        _, status = os.waitpid(pid, 0)
        if os.waitstatus_to_exitcode(status) == 0:
            out.write(f"ok {e.sample_rate} {len(data)}\n".encode() + data)
        else:
            out.write(b"error the synthesis child failed (unknown voice or text?)\n")
        out.flush()
