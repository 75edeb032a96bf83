"""The honest evaluation sets of the voice pipeline (issue 10).

- *tuning*: the project's espeak-ng corpus (`corpus.build_corpus`), plus a tuning rejection
  set (`TUNING_OOD` sentences by the corpus's own speakers, noise with tuning seeds). Every
  decoder setting, the confidence weights and the default threshold were chosen on it.
- *held-out*: voices and engines never used for tuning: for English the Debian `flite`
  voices (kal, kal16, awb, rms, slt) and `festival` voices (kal_diphone, ked_diphone,
  cmu_us_slt_arctic_hts); for Spanish, where neither Debian nor PyPI offer a second engine
  here, espeak-ng's Klatt synthesisers and named voice variants that the corpus never uses,
  at rates outside the corpus's range. Each voice says every phrasing of every command once.
- *held-out, second engine* (Spanish, optional): Kokoro-82M, a neural synthesiser shipped
  whole on PyPI, speaking espeak-ng's Spanish IPA with its five (Japanese) voice styles at
  five speeds (`kokoro.py`; `second_engine_clips`). Reported as a set of its own, beside the
  Klatt set, not instead of it; skipped where its packages are not installed.
- *conditions*: the held-out clips as a person at a laptop sounds: a room (reverberation,
  RT60 about 0.4 s), a band-limited microphone (300-3400 Hz), pitch shifted up and down
  (other speakers).
- *rejection*: out-of-domain speech (`HELD_OUT_OOD`, other sentences than the tuning ones,
  by held-out voices), noise of three colours at three levels, mains hum, clicks/claps,
  near-silence. Each clip is decoded as an action and as an evaluation: accepting either is
  a false acceptance.

Engines that are not installed are skipped, and the report says which.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from dronecoach.speech.audio import SAMPLE_RATE, resample
from dronecoach.speech.corpus import SPEAKERS, Clip, add_noise, noise, round_int16
from dronecoach.speech.dictionary import COMMANDS, Dictionary


@dataclass(frozen=True)
class Voice:
    """A synthetic voice of some engine: name, engine, its voice id, rate (wpm) and pitch."""

    name: str
    engine: str  # "flite" | "festival" | "espeak" | "kokoro"
    voice: str
    rate: int = 160  # words per minute; kokoro: speed in percent
    pitch: int = 50
    lang: str = "en"  # kokoro: the language of the IPA it is given


HELD_OUT: dict[str, tuple[Voice, ...]] = {
    "en": (
        Voice("flite-kal", "flite", "kal"),
        Voice("flite-kal16", "flite", "kal16"),
        Voice("flite-awb", "flite", "awb"),
        Voice("flite-rms", "flite", "rms"),
        Voice("flite-slt", "flite", "slt"),
        Voice("fest-kal", "festival", "kal_diphone"),
        Voice("fest-ked", "festival", "ked_diphone"),
        Voice("fest-slt", "festival", "cmu_us_slt_arctic_hts"),
    ),
    "es": (
        Voice("esk-klatt", "espeak", "es+klatt", 150, 50),
        Voice("esk-klatt2", "espeak", "es-419+klatt2", 185, 40),
        Voice("esk-klatt4", "espeak", "es+klatt4", 130, 60),
        Voice("esv-pablo", "espeak", "es+pablo", 195, 45),
        Voice("esv-miguel", "espeak", "es-419+miguel", 125, 35),
        Voice("esv-antonio", "espeak", "es+antonio", 170, 55),
        Voice("esv-alicia", "espeak", "es-419+Alicia", 145, 70),
        Voice("esv-anika", "espeak", "es+anika", 180, 80),
    ),
}
# A second engine's voices, a set of their own (kokoro.py): Kokoro-82M's five voice styles,
# each at its own speed (percent), speaking Spanish IPA.
SECOND_ENGINE: dict[str, tuple[Voice, ...]] = {
    "es": tuple(
        Voice(f"kokoro-{v}", "kokoro", v, rate, lang="es")
        for v, rate in (
            ("jf_alpha", 100), ("jf_gongitsune", 90), ("jf_nezumi", 110),
            ("jf_tebukuro", 95), ("jm_kumo", 105),
        )
    ),
}  # fmt: skip
# Out-of-domain sentences: the tuning ones are used for fitting the confidence; the held-out
# ones only for measuring it.
TUNING_OOD: dict[str, tuple[str, ...]] = {
    "en": ("banana", "what time is it", "hello there", "open the door please",
           "I like coffee", "the weather is nice today", "seven", "computer",
           "thank you very much", "where is my phone", "music", "yesterday",
           "go to sleep", "do it again", "a cup of tea", "my name is Anna"),
    "es": ("plátano", "qué hora es", "hola amigo", "abre la puerta por favor",
           "me gusta el café", "hace buen tiempo", "siete", "computadora",
           "muchas gracias", "dónde está mi teléfono", "música", "ayer",
           "vamos a comer", "otra vez", "una taza de té", "me llamo Ana"),
}  # fmt: skip
HELD_OUT_OOD: dict[str, tuple[str, ...]] = {
    "en": ("good morning everyone", "please pass the salt", "the train is late",
           "how are you", "I need a new keyboard", "turn on the radio", "it is raining",
           "let me think about it", "where did you park", "the meeting starts at noon",
           "pizza", "wonderful", "elephant", "can you hear me", "okay", "table"),
    "es": ("buenos días a todos", "pásame la sal por favor", "el tren llega tarde",
           "cómo estás", "necesito un teclado nuevo", "enciende la radio", "está lloviendo",
           "déjame pensarlo", "dónde aparcaste", "la reunión empieza a mediodía",
           "pizza", "maravilloso", "elefante", "me oyes", "vale", "mesa"),
}  # fmt: skip
CONDITIONS = ("room", "phone-mic", "pitch-up", "pitch-down")
# Near-domain out-of-domain sentences (issue 15, sixth pass): each shares a word or a sound
# with a command phrase without being one (what made the rescoring accept real human
# sentences). A tuning set only, spoken by the corpus's own speakers (no held-out voice,
# engine or sentence): the rescoring's guards are chosen on it (`near_domain_clips`).
TUNING_NEAR_OOD: dict[str, tuple[str, ...]] = {
    "en": ("all right then", "the left hand", "good night", "up to you", "go to bed",
           "move the chair", "a great idea", "back home", "hold the phone", "spin the bottle",
           "wrong number", "well I do not know", "lower the price", "the right answer",
           "turn the page", "stop by later", "nine", "fine", "right now", "see you later"),
    "es": ("la mano derecha", "buenas noches", "para mañana", "gira de conciertos",
           "alto voltaje", "muy bonito", "bien temprano", "sube el volumen", "atrás del coche",
           "no sé", "mal tiempo", "la casa de abajo", "adelante de mí", "cinco", "sí",
           "perfectamente claro", "gracias", "quieto perro", "baja la voz", "voy a la tienda"),
}  # fmt: skip


def _seed(*parts: object) -> int:
    return int.from_bytes(hashlib.sha256(repr(parts).encode()).digest()[:8], "little")


def engine_available(engine: str) -> bool:
    if engine == "espeak":
        return True
    if engine == "kokoro":
        from dronecoach.speech import kokoro

        return kokoro.available()
    return shutil.which("flite" if engine == "flite" else "text2wave") is not None


def speak(text: str, voice: Voice) -> np.ndarray:
    """Float samples at 16 kHz, at int16 scale (+-32768), of `text` spoken by `voice` of any
    engine. Not `synthesize`: `espeak.synthesize` gives int16 and its own rate,
    `kokoro.synthesize` floats in [-1, 1] at 24 kHz; this one puts every engine on one."""
    import soundfile as sf

    if voice.engine == "espeak":
        from dronecoach.speech import espeak

        raw, sr = espeak.synthesize(text, voice.voice, voice.rate, voice.pitch)
        return resample(raw.astype(np.float64), sr)
    if voice.engine == "kokoro":
        from dronecoach.speech import kokoro

        raw, sr = kokoro.synthesize(text, voice.voice, voice.rate / 100, voice.lang)
        return resample(raw * 32768.0, sr)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "x.wav"
        if voice.engine == "flite":
            cmd = ["flite", "-voice", voice.voice, "-t", text, "-o", str(out)]
            subprocess.run(cmd, check=True, capture_output=True, timeout=60)
        else:
            cmd = ["text2wave", "-eval", f"(voice_{voice.voice})", "-o", str(out)]
            subprocess.run(cmd, input=text.encode(), check=True, capture_output=True, timeout=60)
        data, sr = sf.read(out, dtype="float64", always_2d=True)
    return resample(data.mean(axis=1) * 32768.0, sr)


def _pad(x: np.ndarray, rng: np.random.Generator, snr_db: float = 40.0) -> np.ndarray:
    """Lead-in, tail and a background noise floor, as the corpus's clips have."""
    x = x * (10 ** (rng.uniform(-6, 0) / 20)) * (8000.0 / (np.abs(x).max() + 1e-9))
    lead, tail = int(SAMPLE_RATE * rng.uniform(0.3, 0.5)), int(SAMPLE_RATE * 0.3)
    return add_noise(np.concatenate([np.zeros(lead), x, np.zeros(tail)]), snr_db, rng)


def held_out_clips(
    dictionary: Dictionary, lang: str, seed: int = 0, voices: tuple[Voice, ...] | None = None
) -> tuple[list[Clip], list[str]]:
    """(clips, names of voices skipped because their engine is missing). Every held-out voice
    says every phrasing of every command once."""
    clips, skipped = [], []
    for v in voices or HELD_OUT.get(lang, ()):
        if not engine_available(v.engine):
            skipped.append(v.name)
            continue
        for cmd in COMMANDS:
            for i, phrase in enumerate(dictionary.phrases[lang][cmd]):
                rng = np.random.default_rng(_seed(seed, lang, v.name, phrase))
                x = round_int16(_pad(speak(phrase, v), rng))
                clips.append(
                    Clip(Path(f"held-out/{lang}/{cmd}/{v.name}-p{i + 1}.wav"), lang, cmd, x)
                )
    return clips, skipped


def second_engine_clips(
    dictionary: Dictionary, lang: str, seed: int = 0
) -> tuple[list[Clip], list[str]]:
    """The second engine's held-out clips (`SECOND_ENGINE`; none for a language without
    one), as `held_out_clips` makes them: (clips, voices skipped). Kept in the cache folder
    (about 1 s of CPU per clip to synthesise), keyed by model, voices, phrases and seed."""
    from dronecoach.speech import kokoro
    from dronecoach.speech.config import default_cache_dir

    voices = SECOND_ENGINE.get(lang, ())
    if not voices:
        return [], []
    if not engine_available("kokoro"):
        return [], [v.name for v in voices]
    key = hashlib.sha256(
        repr((kokoro.MODEL_SHA256, voices, dictionary.digest(), lang, seed)).encode()
    ).hexdigest()[:16]
    path = default_cache_dir() / f"held-out-second-engine-{lang}-{key}.npz"
    if path.is_file():
        with np.load(path) as z:
            names = [str(n) for n in z["names"]]
            commands = [str(c) for c in z["commands"]]
            return [
                Clip(Path(n), lang, c, z[f"x{i}"]) for i, (n, c) in enumerate(zip(names, commands, strict=True))
            ], []  # fmt: skip
    clips, skipped = held_out_clips(dictionary, lang, seed, voices)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
    np.savez(
        tmp, names=np.array([str(c.path) for c in clips]),
        commands=np.array([c.command for c in clips]),
        **{f"x{i}": c.samples for i, c in enumerate(clips)},
    )  # fmt: skip
    os.replace(tmp, path)
    return clips, skipped


def apply_condition(x: np.ndarray, condition: str, rng: np.random.Generator) -> np.ndarray:
    """int16 samples as heard in a room / through a phone-band mic / from another speaker."""
    from scipy.signal import butter, fftconvolve, sosfilt

    y = x.astype(np.float64)
    if condition == "room":
        t = np.arange(int(0.5 * SAMPLE_RATE)) / SAMPLE_RATE
        rir = rng.standard_normal(t.size) * np.exp(-6.9 * t / 0.4)  # RT60 0.4 s
        rir[0] = 8.0  # direct path stronger than the tail
        out = fftconvolve(y, rir)[: y.size]
        out *= np.abs(y).max() / (np.abs(out).max() + 1e-9)
    elif condition == "phone-mic":
        sos = butter(4, [300, 3400], btype="bandpass", fs=SAMPLE_RATE, output="sos")
        out = sosfilt(sos, y)
    elif condition in ("pitch-up", "pitch-down"):
        from scipy.signal import resample_poly

        up, down = (17, 16) if condition == "pitch-down" else (15, 16)  # about +-1 semitone
        out = resample_poly(y, up, down)  # played back at 16 kHz: pitch and tempo shift
    else:
        raise ValueError(f"unknown condition {condition!r}; use one of {CONDITIONS}")
    return round_int16(add_noise(out, 40.0, rng))


def condition_clips(clips: list[Clip], seed: int = 0) -> dict[str, list[Clip]]:
    """The held-out clips under each of CONDITIONS."""
    out: dict[str, list[Clip]] = {}
    for cond in CONDITIONS:
        out[cond] = []
        for c in clips:
            rng = np.random.default_rng(_seed(seed, cond, str(c.path)))
            path = Path(str(c.path).replace("held-out/", f"{cond}/"))
            out[cond].append(Clip(path, c.lang, c.command, apply_condition(c.samples, cond, rng)))
    return out


def _colour(n: int, colour: str, rng: np.random.Generator) -> np.ndarray:
    """Unit-power noise: white, pink (1/f) or brown (1/f^2)."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.maximum(np.fft.rfftfreq(n), 1.0 / n)
    spec *= {"white": 1.0, "pink": f**-0.5, "brown": f**-1.0}[colour]
    x = np.fft.irfft(spec, n)
    return x / (x.std() + 1e-12)


def non_speech(lang: str, seed: int) -> list[Clip]:
    """Noise of three colours at three levels, hum, clicks and claps, near-silence."""
    out = []
    rng = np.random.default_rng(_seed(seed, lang, "non-speech"))
    n = int(1.5 * SAMPLE_RATE)
    for colour in ("white", "pink", "brown"):
        for level in (300.0, 1500.0, 6000.0):
            out.append((f"{colour}-noise-{level:g}", _colour(n, colour, rng) * level))
    t = np.arange(n) / SAMPLE_RATE
    for mains in (50, 60):
        hum = sum(np.sin(2 * np.pi * mains * k * t) / k for k in (1, 2, 3, 5))
        out.append((f"hum-{mains}", hum * 3000 + noise(n, rng) * 30))
    for kind in ("clicks", "claps"):
        x = noise(n, rng) * 30
        for start in rng.integers(0, n - 2000, 4 if kind == "clicks" else 3):
            length = 80 if kind == "clicks" else 1600
            env = np.exp(-np.arange(length) / (length / 6))
            x[start : start + length] += rng.standard_normal(length) * env * 12000
        out.append((kind, x))
    for level in (3.0, 15.0):
        out.append((f"near-silence-{level:g}", noise(n, rng) * level))
    return [
        Clip(Path(f"rejection/{lang}/noise/{name}.wav"), lang, "", round_int16(x))
        for name, x in out
    ]


def rejection_clips(lang: str, which: str, seed: int = 0) -> tuple[list[Clip], list[str]]:
    """(clips, skipped voices) of the tuning or held-out rejection set (command "")."""
    if which == "tuning":
        texts, voices = (
            TUNING_OOD[lang],
            [Voice(s.name, "espeak", s.voice, s.rate, s.pitch) for s in SPEAKERS[lang]],
        )
        seed += 1000
    elif which == "held-out":
        texts, voices = HELD_OUT_OOD[lang], list(HELD_OUT[lang])
    else:
        raise ValueError("which must be 'tuning' or 'held-out'")
    skipped = sorted({v.name for v in voices if not engine_available(v.engine)})
    voices = [v for v in voices if engine_available(v.engine)]
    clips = []
    for i, text in enumerate(texts):
        for v in voices[i % max(1, len(voices)) :][:2] if voices else ():
            rng = np.random.default_rng(_seed(seed, lang, v.name, text))
            x = round_int16(_pad(speak(text, v), rng))
            clips.append(Clip(Path(f"rejection/{lang}/speech/{v.name}-{i + 1}.wav"), lang, "", x))
    return clips + non_speech(lang, seed), skipped


def near_domain_clips(lang: str, seed: int = 0) -> list[Clip]:
    """The tuning near-domain rejection clips (`TUNING_NEAR_OOD` by the corpus speakers, two
    speakers a sentence, padded as the rejection set; command "")."""
    voices = [Voice(s.name, "espeak", s.voice, s.rate, s.pitch) for s in SPEAKERS[lang]]
    clips = []
    for i, text in enumerate(TUNING_NEAR_OOD.get(lang, ())):
        for v in voices[i % len(voices) :][:2]:
            rng = np.random.default_rng(_seed(seed + 2000, lang, v.name, text))
            x = round_int16(_pad(speak(text, v), rng))
            clips.append(Clip(Path(f"rejection/{lang}/near/{v.name}-{i + 1}.wav"), lang, "", x))
    return clips


# The obvious clips (issue 15): what a new user makes first to try `listen`: espeak-ng's stock
# voices saying the paper's command names (each command's first phrase) at three rates, as the
# `espeak-ng -w` command line writes them (22 kHz, no silence around the word, no noise).
STOCK_VOICES: dict[str, tuple[str, ...]] = {"en": ("en", "en-us"), "es": ("es", "es-419")}
STOCK_RATES = (130, 175, 230)
# Out-of-domain sentences never used before, by those stock voices (new speakers for every
# rejection set; some near the domain's words).
NEW_OOD: dict[str, tuple[str, ...]] = {
    "en": ("where is the kitchen", "I am hungry", "call my mother", "the dog is sleeping",
           "turn off the lights", "it is cold outside", "read me a story",
           "what is your name", "see you tomorrow", "happy birthday"),
    "es": ("dónde está la cocina", "tengo hambre", "llama a mi madre", "el perro duerme",
           "apaga la luz", "hace frío afuera", "léeme un cuento", "cómo te llamas",
           "hasta mañana", "feliz cumpleaños"),
}  # fmt: skip


def cut_to_speech(clips: list[Clip]) -> list[Clip]:
    """The clips cut to their sound: from the first to the last 10 ms frame within
    `whisper.LEAD_DB` of the loudest (the obvious clips' tuning analogue: a word with no
    silence around it, as `espeak-ng -w` writes it)."""
    from dronecoach.speech.whisper import sound_span

    def cut(x: np.ndarray) -> np.ndarray:
        span = sound_span(x)
        return x if span is None else x[span[0] : span[1]]

    return [replace(c, samples=cut(c.samples)) for c in clips]


def stock_espeak(text: str, voice: str, rate: int = 175) -> np.ndarray:
    """int16 16 kHz samples of the `espeak-ng -v VOICE -s RATE -w x.wav TEXT` file, read back
    as `listen` reads any file (UserError-free: the command line's own output)."""
    from dronecoach.speech.audio import decode_audio

    exe = shutil.which("espeak-ng")
    if exe is None:
        raise FileNotFoundError("espeak-ng")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "x.wav"
        subprocess.run([exe, "-v", voice, "-s", str(rate), "-w", str(out), text], check=True,
                       capture_output=True, timeout=60)  # fmt: skip
        return round_int16(decode_audio(out, 30.0) * 32768.0)


def obvious_clips(dictionary: Dictionary, lang: str) -> tuple[list[Clip], list[str]]:
    """(clips, skipped): each stock voice says each command's first phrase at each rate."""
    if shutil.which("espeak-ng") is None or lang not in STOCK_VOICES:
        return [], [f"espeak-ng CLI ({lang})"]
    clips = []
    for v in STOCK_VOICES[lang]:
        for rate in STOCK_RATES:
            for cmd in COMMANDS:
                phrase = dictionary.phrases[lang][cmd][0]
                x = stock_espeak(phrase, v, rate)
                clips.append(Clip(Path(f"obvious/{lang}/{cmd}/{v}-s{rate}.wav"), lang, cmd, x))
    return clips, []


def new_voice_rejection_clips(lang: str) -> tuple[list[Clip], list[str]]:
    """Out-of-domain sentences (`NEW_OOD`) by the stock voices, as the CLI writes them."""
    if shutil.which("espeak-ng") is None or lang not in STOCK_VOICES:
        return [], [f"espeak-ng CLI ({lang})"]
    clips = [
        Clip(Path(f"rejection/{lang}/new/{v}-{i + 1}.wav"), lang, "", stock_espeak(t, v))
        for i, t in enumerate(NEW_OOD[lang])
        for v in STOCK_VOICES[lang]
    ]
    return clips, []


# Real human speakers (issue 15): the telephony prompts Debian ships, recorded by people, none
# of them a command. Not installed by the project and not used by any test or tuning step:
# `apt-get install asterisk-core-sounds-en-wav asterisk-core-sounds-es-wav
# asterisk-prompt-es-co`, then `speech-report`/`bench_whisper.py --human
# /usr/share/asterisk/sounds`. (folder below the root, file pattern, language, set name,
# licence of the recordings, from /usr/share/doc/PACKAGE/copyright).
HUMAN_SETS: tuple[tuple[str, str, str, str, str], ...] = (
    ("en_US_f_Allison", "*.wav", "en", "real human en-US (Allison Smith)", "CC-BY-SA-3.0"),
    ("es_MX_f_Allison", "*.wav", "es", "real human es-MX (Allison Smith)", "CC-BY-SA-3.0"),
    ("es", "*.gsm", "es", "real human es-CO (July E. Jiménez)", "GPL-2"),
)
# Files of those sets that are exactly one dictionary phrase: a small real-human in-domain
# check instead of rejection clips (file -> command). Asterisk's vm-no is the word "no";
# vm-for is "for", in Spanish "para" (es-CO's was heard as "para,": it is `stop`'s phrase).
HUMAN_COMMANDS: dict[str, str] = {
    "es_MX_f_Allison/vm-no.wav": "bad",
    "es/vm-no.gsm": "bad",
    "es_MX_f_Allison/vm-for.wav": "stop",
    "es/vm-for.gsm": "stop",
}
HUMAN_SKIP = ("silence",)  # folders of digital silence, not speech


def _read_any(path: Path) -> np.ndarray:
    """A wav, or a raw GSM 06.10 file (Asterisk's .gsm, no header: through the sox CLI)."""
    from dronecoach.errors import UserError
    from dronecoach.speech.audio import DEFAULT_MAX_SECONDS, decode_audio

    if path.suffix != ".gsm":
        return decode_audio(path)
    if shutil.which("sox") is None:
        raise FileNotFoundError("sox is needed to read .gsm prompts")
    raw = subprocess.run(
        ["sox", "-t", "gsm", str(path), "-t", "raw", "-e", "signed", "-b", "16", "-"],
        capture_output=True,
        check=True,
    ).stdout
    if len(raw) > 2 * 8000 * DEFAULT_MAX_SECONDS:  # GSM 06.10 is 8 kHz
        raise UserError(f"{path} is {len(raw) / 16000:.1f} s long (over {DEFAULT_MAX_SECONDS:g} s)")
    return resample(np.frombuffer(raw, "<i2") / 32768.0, 8000)


def human_clips(
    root: Path, lang: str, every: int = 1, offset: int = 0
) -> tuple[dict[str, tuple[list[Clip], list[Clip]]], list[str]]:
    """{set name: (rejection clips, in-domain clips)} of the real human sets of `lang`
    found below `root` (every N-th file from the `offset`-th, sorted by path; the command
    words whatever the offset), and what was skipped (a missing package, files over 10 s:
    one utterance may last at most that). Up to the fifteenth pass every figure used offset
    0 of every 3rd file: offsets 1 and 2 are prompts no run had heard (docs/voice.md)."""
    from dronecoach.errors import UserError

    if not 0 <= offset < every:
        raise ValueError(f"offset must be in 0..{every - 1} (every {every}), not {offset}")
    sets: dict[str, tuple[list[Clip], list[Clip]]] = {}
    skipped: list[str] = []
    for folder, pattern, lg, name, _licence in HUMAN_SETS:
        base = Path(root) / folder
        if lg != lang:
            continue
        if not base.is_dir():
            skipped.append(f"{name} (not installed: {base})")
            continue
        files = sorted(
            p for p in base.rglob(pattern) if not set(p.relative_to(base).parts) & set(HUMAN_SKIP)
        )
        ood: list[Clip] = []
        ind: list[Clip] = []
        long = 0
        for i, p in enumerate(files):
            rel = f"{folder}/{p.relative_to(base).as_posix()}"
            command = HUMAN_COMMANDS.get(rel, "")
            if not command and i % every != offset:
                continue
            try:
                x = round_int16(_read_any(p) * 32768.0)  # corpus's round_int16 takes int16 scale
            except UserError:
                long += 1
                continue
            (ind if command else ood).append(Clip(Path("human") / rel, lang, command, x))
        if long:
            skipped.append(f"{name}: {long} files unreadable or over 10 s")
        sets[name] = (ood, ind)
    return sets, skipped
