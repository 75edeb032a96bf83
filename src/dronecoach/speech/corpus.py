"""Recordings of the commands: synthesised with espeak-ng, or the user's own.

A *clip set* is a folder laid out `LANG/COMMAND/*.wav` (or any other format the reader
decodes: .flac, .ogg, .mp3, ...). A synthesised corpus is a root with
one clip set per noise level, `snr40/`, `snr20/`, ... (`build_corpus`). Clips are 16 kHz mono
int16; user recordings of any rate or channel count are converted on load. Speaker of a clip:
its file name up to the first '-' (synthesised clips are named `SPEAKER-tTAKE.wav`).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dronecoach.errors import UserError
from dronecoach.speech.audio import DEFAULT_MAX_SECONDS, SAMPLE_RATE, decode_audio, resample
from dronecoach.speech.audio import is_audio_file as _is_audio
from dronecoach.speech.dictionary import COMMANDS, Dictionary

BASE_SNR = 40.0  # the noise floor of a "clean" clip: pitfall 1 of NOTES (digital silence)
PAD_SECONDS = (0.35, 0.30)


@dataclass(frozen=True)
class Speaker:
    """One synthetic speaker: espeak-ng voice+variant, pitch (0-99) and rate (words/min)."""

    name: str
    voice: str
    pitch: int
    rate: int


# At least 5 speakers per language (the paper: five people); voices exist in espeak-ng 1.51+.
SPEAKERS: dict[str, tuple[Speaker, ...]] = {
    "en": (
        Speaker("en1", "en-us", 48, 160),
        Speaker("en2", "en-us+f3", 72, 150),
        Speaker("en3", "en+m3", 42, 170),
        Speaker("en4", "en-us+f2", 64, 140),
        Speaker("en5", "en-gb-x-rp+f4", 60, 155),
        Speaker("en6", "en-us+m7", 38, 175),
    ),
    "es": (
        Speaker("es1", "es", 48, 160),
        Speaker("es2", "es+f3", 72, 150),
        Speaker("es3", "es-419+m3", 42, 170),
        Speaker("es4", "es-419+f2", 64, 140),
        Speaker("es5", "es+m1", 38, 175),
        Speaker("es6", "es-419+f4", 60, 155),
    ),
}
TAKES = 3


def speakers_for(lang: str, dictionary: Dictionary) -> tuple[Speaker, ...]:
    """The synthetic speakers of a language (user languages get variants of their voice)."""
    if lang in SPEAKERS:
        return SPEAKERS[lang]
    v = dictionary.voices[lang]
    return tuple(
        Speaker(f"{lang}{i + 1}", f"{v}+{var}", p, r)
        for i, (var, p, r) in enumerate(
            [("m1", 48, 160), ("f3", 72, 150), ("m3", 42, 170), ("f2", 64, 140), ("m7", 38, 175)]
        )
    )


@dataclass
class Clip:
    """One recording of one command, as the recogniser will hear it."""

    path: Path
    lang: str
    command: str
    samples: np.ndarray  # int16, 16 kHz mono

    @property
    def speaker(self) -> str:
        return self.path.stem.split("-")[0]

    @property
    def digest(self) -> str:
        """Content hash of the audio (cache key: renaming a file keeps its results)."""
        return hashlib.sha256(self.samples.tobytes()).hexdigest()[:24]


@dataclass
class ClipSet:
    """Clips found in a folder, with the files that could not be used."""

    clips: list[Clip]
    skipped: list[str] = field(default_factory=list)


def _seed(*parts: object) -> int:
    return int.from_bytes(hashlib.sha256(repr(parts).encode()).digest()[:8], "little")


def noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-power background noise: white plus low-frequency (room/fan) rumble."""
    from scipy.signal import lfilter

    white = rng.standard_normal(n)
    brown = lfilter([1.0], [1.0, -0.98], rng.standard_normal(n))
    mix = 0.6 * white + 0.4 * brown / (np.std(brown) + 1e-12)
    return mix / (np.std(mix) + 1e-12)


def speech_power(x: np.ndarray) -> float:
    """Mean power of the loud part of a signal (frames above 10% of the peak frame energy)."""
    frames = x[: len(x) // 160 * 160].reshape(-1, 160) if len(x) >= 160 else x.reshape(1, -1)
    e = (frames.astype(np.float64) ** 2).mean(axis=1)
    loud = e[e >= 0.1 * e.max()] if e.max() > 0 else e
    return float(loud.mean())


def add_noise(x: np.ndarray, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """x (float) plus background noise at `snr_db` below its speech power."""
    p = speech_power(x)
    return x + noise(len(x), rng) * np.sqrt(p / 10 ** (snr_db / 10))


def round_int16(x: np.ndarray) -> np.ndarray:
    """Samples already at int16 scale, rounded and clipped (`audio.to_int16` is the one
    that scales floats in [-1, 1]: two names, since the same name for both hid a probe's
    32768-fold clipping, docs/voice.md fourteenth pass)."""
    return np.clip(np.round(x), -32768, 32767).astype(np.int16)


def synthesize_clip(
    phrase: str, speaker: Speaker, take: int, snr_db: float, seed: int, lang: str
) -> np.ndarray:
    """One synthetic take: espeak-ng speech, 16 kHz, padded, with noise at `snr_db`."""
    from dronecoach.speech import espeak

    rng = np.random.default_rng(_seed(seed, lang, speaker.name, phrase, take, float(snr_db)))
    rate = speaker.rate + int(rng.integers(-12, 13))
    pitch = int(np.clip(speaker.pitch + rng.integers(-6, 7), 0, 99))
    raw, sr = espeak.synthesize(
        phrase, speaker.voice, rate, pitch, seed=int(rng.integers(1, 2**31))
    )
    x = resample(raw.astype(np.float64), sr)
    x *= 10 ** (rng.uniform(-6, 0) / 20)  # speakers are not equally loud
    lead = int(SAMPLE_RATE * (PAD_SECONDS[0] + rng.uniform(0, 0.15)))
    tail = int(SAMPLE_RATE * PAD_SECONDS[1])
    x = np.concatenate([np.zeros(lead), x, np.zeros(tail)])
    return round_int16(add_noise(x, snr_db, rng))


def write_wav(path: Path, samples: np.ndarray) -> None:
    import soundfile as sf

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")  # two processes may write one cached clip
    sf.write(tmp, samples, SAMPLE_RATE, subtype="PCM_16", format="WAV")
    os.replace(tmp, path)


def build_corpus(
    out: Path,
    dictionary: Dictionary,
    languages: Iterable[str] | None = None,
    snrs: Iterable[float] = (BASE_SNR,),
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    speakers: int | None = None,
) -> list[Path]:
    """Synthesise `out/snrN/LANG/COMMAND/SPEAKER-tK.wav`; same inputs, same bytes.

    Take k of speaker s says phrasing (s + k) mod n of the command, so every phrasing is
    heard from several speakers. `speakers` keeps only the first N speakers per language
    (small corpora for tests). Returns the clip-set folders written.
    """
    langs = list(languages or dictionary.languages)
    for lang in langs:
        dictionary.require(lang)
    jobs = []
    for snr in snrs:
        for lang in langs:
            for cmd in COMMANDS:
                phrases = dictionary.phrases[lang][cmd]
                for si, spk in enumerate(speakers_for(lang, dictionary)[:speakers]):
                    for t in range(TAKES):
                        jobs.append((snr, lang, cmd, phrases[(si + t) % len(phrases)], spk, t))
    sets = []
    for i, (snr, lang, cmd, phrase, spk, t) in enumerate(jobs):
        root = out / snr_dir(snr)
        if root not in sets:
            sets.append(root)
        x = synthesize_clip(phrase, spk, t, snr, seed, lang)
        write_wav(root / lang / cmd / f"{spk.name}-t{t + 1}.wav", x)
        if progress:
            progress(i + 1, len(jobs))
    return sets


def snr_dir(snr: float) -> str:
    return f"snr{snr:g}"


def read_audio(path: Path, max_seconds: float | None = DEFAULT_MAX_SECONDS) -> np.ndarray:
    """A sound file as 16 kHz mono int16; UserError naming the file if it cannot be used
    (empty, unreadable, longer than `max_seconds`, silent)."""
    return round_int16(decode_audio(Path(path), max_seconds) * 32768.0)


def load_clip_set(
    root: Path,
    dictionary: Dictionary,
    languages: Iterable[str] | None = None,
    on_error: str = "skip",
    snr_db: float | None = None,
    seed: int = 0,
    max_seconds: float | None = DEFAULT_MAX_SECONDS,
) -> ClipSet:
    """Clips of `root/LANG/COMMAND/*` (every audio format the reader decodes) for the given
    languages (all of the dictionary's that exist there by default). `on_error`: 'skip'
    (report each bad file, go on with the rest) or 'error' (stop at the first). With
    `snr_db`, noise at that SNR is mixed in (seeded per clip), for user recordings."""
    root = Path(root)
    if on_error not in ("skip", "error"):
        raise ValueError("on_error must be 'skip' or 'error'")
    if not root.is_dir():
        raise UserError(f"corpus folder {root} does not exist")
    langs = list(languages) if languages else [d.name for d in sorted(root.iterdir()) if d.is_dir()]
    out = ClipSet([])
    for lang in langs:
        dictionary.require(lang)
        if not (root / lang).is_dir():
            present = sorted(d.name for d in root.iterdir() if d.is_dir())
            hint = (
                f"; it has {', '.join(present)}: pass --lang {' '.join(present)}" if present else ""
            )
            raise UserError(
                f"corpus {root} has no recordings for language {lang} ({root / lang}){hint}"
            )
        for cmd_dir in sorted((root / lang).iterdir()):
            if not cmd_dir.is_dir():
                continue
            if cmd_dir.name not in COMMANDS:
                raise UserError(
                    f"corpus folder {cmd_dir} is not a command; use one of {', '.join(COMMANDS)}"
                )
            for path in sorted(p for p in cmd_dir.iterdir() if _is_audio(p)):
                try:
                    x = read_audio(path, max_seconds)
                except UserError as exc:
                    if on_error == "error":
                        raise
                    out.skipped.append(str(exc))
                    continue
                if snr_db is not None:
                    rng = np.random.default_rng(_seed(seed, hashlib.sha256(x.tobytes()).digest()))
                    x = round_int16(add_noise(x.astype(np.float64), snr_db, rng))
                out.clips.append(Clip(path, lang, cmd_dir.name, x))
    return out
