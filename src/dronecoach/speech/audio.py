"""Audio in: any file or byte string the reader (libsndfile via soundfile) decodes, checked
and converted to 16 kHz mono before anything expensive runs.

One utterance is at most `DEFAULT_MAX_SECONDS` (configurable): a long recording is refused
with a clear message instead of being decoded for minutes into one command. Empty data,
data that is not audio and all-zero audio are refused too, each with its own message.
"""

from __future__ import annotations

import io
from math import gcd
from pathlib import Path

import numpy as np

from dronecoach.errors import UserError

SAMPLE_RATE = 16000
DEFAULT_MAX_SECONDS = 10.0


def resample(x: np.ndarray, rate: int) -> np.ndarray:
    """Float signal at `rate` Hz -> 16 kHz (polyphase, exact ratio)."""
    if rate == SAMPLE_RATE:
        return x
    from scipy.signal import resample_poly

    g = gcd(SAMPLE_RATE, rate)
    return resample_poly(x, SAMPLE_RATE // g, rate // g)


def decode_audio(
    source: Path | bytes, max_seconds: float | None = DEFAULT_MAX_SECONDS, name: str = ""
) -> np.ndarray:
    """A sound file (path) or its bytes as 16 kHz mono float in [-1, 1].

    UserError (naming `name` or the path) for an empty, unreadable, too long or silent input.
    `max_seconds` None: no length limit."""
    import soundfile as sf

    what = name or (f"audio file {source}" if isinstance(source, Path) else "audio data")
    if isinstance(source, bytes | bytearray):
        if not source:
            raise UserError(f"{what} is empty (0 bytes)")
        handle = io.BytesIO(source)
    else:
        if source.is_file() and source.stat().st_size == 0:
            raise UserError(f"{what} is empty (0 bytes)")
        handle = source
    try:
        with sf.SoundFile(handle) as f:
            rate, frames = f.samplerate, f.frames
            if max_seconds is not None and frames > max_seconds * rate:
                raise UserError(
                    f"{what} is {frames / rate:.1f} s long; one utterance may last at most "
                    f"{max_seconds:g} s (cut the recording, or raise the limit: "
                    "--max-seconds / max_clip_seconds)"
                )
            # frames named: libsndfile opens some encodings (GSM 6.10 in a WAV, as `sox x.gsm
            # x.wav` writes it) as not seekable, where reading "all" is refused
            data = f.read(max(frames, 0) if not f.seekable() else -1, dtype="float64",
                          always_2d=True)  # fmt: skip
    except UserError:
        raise
    except Exception as exc:  # libsndfile reports format problems with several types
        raise UserError(
            f"{what} is not audio the reader can decode ({exc}); use WAV, FLAC, OGG or MP3"
        ) from None
    if data.shape[0] == 0:
        raise UserError(f"{what} is empty (no samples)")
    x = resample(data.mean(axis=1), rate)
    if x.size == 0 or not np.any(np.abs(x) > 1.0 / 32768):
        raise UserError(f"{what} is silent (all samples zero)")
    return x


def to_int16(x: np.ndarray) -> np.ndarray:
    """int16 samples: integer input as it is, float input in [-1, 1] scaled."""
    if np.issubdtype(x.dtype, np.integer):
        return x.astype(np.int16, copy=False)
    return np.clip(np.round(np.asarray(x) * 32768.0), -32768, 32767).astype(np.int16)


# libsndfile format name -> the file name suffixes it is found under (headerless RAW: none).
_SUFFIXES = {
    "WAV": (".wav",), "WAVEX": (".wav",), "FLAC": (".flac",), "OGG": (".ogg", ".oga", ".opus"),
    "MP3": (".mp3",), "AIFF": (".aif", ".aiff", ".aifc"), "AU": (".au", ".snd"),
    "CAF": (".caf",), "W64": (".w64",), "RF64": (".rf64",), "VOC": (".voc",),
    "IRCAM": (".sf",), "NIST": (".sph", ".nist"), "AVR": (".avr",), "HTK": (".htk",),
    "SVX": (".iff", ".svx"), "PAF": (".paf",), "PVF": (".pvf",), "SD2": (".sd2",),
    "WVE": (".wve",), "XI": (".xi",),
}  # fmt: skip


def audio_suffixes() -> frozenset[str]:
    """File name suffixes (".wav", ".flac", ...) of every format the installed reader decodes
    (folder scans take these files; anything else in a folder is not a recording)."""
    import soundfile as sf

    return frozenset(x for fmt in sf.available_formats() for x in _SUFFIXES.get(fmt, ()))


def is_audio_file(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in audio_suffixes()
