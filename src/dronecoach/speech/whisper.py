"""Whisper base (multilingual, CTranslate2 via faster-whisper) as a free recogniser.

The paper's route: the recogniser transcribes freely (it knows nothing of the domain; the
language is forced to the dictionary language), and the domain matcher turns its words into
phonemes and a command (`pipeline`). What is kept per clip (`Hypothesis`): the best text, the
other beams' texts (n-best: `num_hypotheses` of CTranslate2's beam search), the length-
normalised log-probability of the best text and the no-speech probability.

Decoding is greedy-bounded: temperature 0 (no sampling fallback: with it a few clips looped,
"bien, bien, bien", for 6-13 s) and at most MAX_NEW_TOKENS tokens (a command is 1-4 tokens).
Clips are decoded in batches (`decode_many`): one beam search for up to BATCH clips, their
encoder and align calls ENCODE_ROWS / ALIGN_ROWS rows at a time (memory reused, same
results). The encoder sees the clip padded to `window` seconds of mel frames; Whisper was
trained on 30 s windows, so the window (`TUNED_WINDOW` per language, else `WINDOW_SECONDS`)
is what decides cost and quality (measured in docs/voice.md). faster_whisper / ctranslate2
are imported only when a clip is decoded.

Domain-constrained rescoring (`rescore=True`): for a clip whose free decoding is unsure, the
pipeline shortlists the phrases closest to its beams (`SpeechPipeline.shortlist`), and each
is scored under the clip's own encoder output with CTranslate2's `Whisper.align`: the sum of
its tokens' log-probabilities after the start tokens, minus the same phrase's sum under a
silent clip (a log-likelihood ratio: what the audio adds to the phrase, the language prior
cancelled). Scored without the initial prompt: with it every listed phrase is copied almost
for free and each candidate re-reads 140-200 prompt tokens (1.3 s per clip for 5 candidates
against 0.14 s without, docs/voice.md).
"""

from __future__ import annotations

import hashlib
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from dronecoach.speech.dictionary import Dictionary
from dronecoach.speech.recognizer import Hypothesis

FASTER_WHISPER = "1.2.1"  # the version pinned in pyproject (part of the fingerprint)
MAX_NEW_TOKENS = 12
NO_REPEAT_NGRAM = 0  # > 0: no n-gram of new tokens repeats (CTranslate2's; 0: off)
BEAM = 3  # beams (and n-best kept): agreement of the beams is confidence evidence
BATCH = 8
WINDOW_SECONDS = 10.0  # 30 s (Whisper's training window) cost ~4x the CPU per clip
# The window per language, chosen on the tuning sets only (every 4th clip of the 40 dB corpus
# + the tuning rejection set, prompt "phrases"; `benchmarks/bench_whisper.py --window 4 6 10
# --fit`, docs/voice.md): closest-phrase accuracy / false rejection + false acceptance at the
# fitted threshold, en 91.5 / 16.9 (4 s), 96.6 / 9.0 (6 s), 98.3 / 5.6 % (10 s); es 88.1 / 3.9,
# 94.9 / 4.4, 93.2 / 5.6 %. English keeps 10 s; Spanish takes 6 s (as good, and cheaper).
TUNED_WINDOW: dict[str, float] = {"en": 10.0, "es": 6.0}
THREADS = 2
# Rows per CTranslate2 call inside a batch (eighth pass, docs/voice.md). CTranslate2 takes
# each call's tensors from malloc; a call over a whole batch (8 clips through the encoder, or
# every shortlisted phrase of 8 clips through `align`: up to 76 copies of the encoder output,
# ~600 MB a call) needs blocks so large that glibc maps them (or its worker thread's arena
# heaps) afresh and hands them back on free, so the kernel zeroes ~110,000 fresh pages a clip:
# that kernel (sys) time was 60 % of what rescoring cost. Calls of these many rows reuse their
# memory. On the eighth pass's AVX-512 machine the results were bit for bit those of one call;
# on oneDNN's AVX2 kernels (the pinned path, ninth pass) the encoder's still are, but an align
# call's token probabilities depend in the last bits on its rows (up to 0.26 in a ratio), so a
# clip's phrases are aligned in calls of their own (batched = one by one), silence scores in
# fixed groups, and ALIGN_ROWS is part of a rescoring recogniser's fingerprint.
ENCODE_ROWS = 4
ALIGN_ROWS = 8
# Silence before the speech (twelfth pass, docs/voice.md): a clip whose speech starts at its
# first sample (what `espeak-ng -w x.wav` writes, a recording cut tight) is heard far worse
# than the same words after a pause; on the tuning corpus cut to its speech (40 dB, every 2nd
# clip) correct fell 93.2 -> 84.6 % (en) and 92.3 -> 83.8 % (es), and 0.15-0.6 s of digital
# silence before it gave most of that back. LEAD_MODE "top-up" adds what a clip lacks of
# LEAD_SECONDS before its first frame within LEAD_DB of its loudest; "always" adds
# LEAD_SECONDS to every clip; "off" adds nothing. Never past the window; a clip longer than
# the window is first cut to its sound and LEAD_SECONDS around it (`lead_in`).
LEAD_SECONDS = 0.3
LEAD_MODE = "top-up"
LEAD_DB = 30.0
DECODE_VERSION = 2  # bump when what is decoded or stored changes (invalidates caches); 2: log_mel
# Initial prompt: None (plain transcription), "phrases" (the dictionary's phrases of the
# language listed before the clip, which primes the model towards them), "names" (only each
# command's first phrase, the paper's names: a quarter of the tokens, so a cheaper decoder
# pass) or "context" (a sentence in the language saying what is spoken, no command list:
# no phrase to copy).
PROMPTS = (None, "phrases", "names", "context")
CONTEXT = {"en": "Short spoken commands to a drone.", "es": "Órdenes cortas habladas a un dron."}
# Chosen on the tuning sets only (false rejection + false acceptance, docs/voice.md): the
# phrases prompt helps both languages (tuning 40 dB every 4th + tuning rejection, false
# rejection + false acceptance: en 3.4 + 2.2 % against 11.9 + 1.1 % without, es 3.4 + 2.2 %
# against 6.8 + 8.9 %).
TUNED_PROMPT: dict[str, str | None] = {"en": "phrases", "es": "phrases"}
# Rescoring (above): which clips and phrases get scored is decided by the pipeline at decode
# time, so these are part of the fingerprint of a rescoring recogniser.
RESCORE_VERSION = 5  # 2: per-language shortlist, coverage guard; 3: check of sure kinds;
# 4: one clip's phrases per align call; 5: a clip refused as a prompt copy decoded unprompted
# Languages whose clips the second check refuses as copied from the prompt are decoded again
# without the prompt (`Hypothesis.unprompted`; judged by `confidence.UNPROMPTED_FAR`). Chosen on
# the tuning sets only (40 + 20 dB every 2nd, tuning rejection + near-domain; docs/voice.md,
# tenth pass): Spanish cost (not right + false acceptance) 14.6 -> 11.7 %, 7 clips; English
# 15.3 -> 14.8, 1 clip, within the 2-3 clips a last-bit change of the features moves: left off.
UNPROMPTED: frozenset[str] = frozenset({"es"})
RESCORE_PER_KIND = 3  # phrases of each kind shortlisted (closest to any beam)
# Rescored only where the free confidence of that kind is below the gate: the language's
# `confidence.LR_BELOW`, the only clips the judging rule consults (None), or a wider one to
# explore the rule on the tuning sets (`bench_whisper.py --rescore` sets 0.8). A gate of 0.8
# scored 82 % of the Spanish protocol's clips; LR_BELOW gives the same judgements for less.
RESCORE_BELOW: float | None = None
RESCORE_FAR = 0.9  # ... and its closest phrase is at most this far (normalised phonemes)
# Per language (PER_KIND, FAR) instead of the two above, chosen on the tuning sets only
# (sixth pass: `benchmarks/bench_whisper.py --guards --per-kind 6 --far 99 --shortlists ...`,
# docs/voice.md): Spanish scores 6 phrases a kind with no distance limit (its unsure clips are
# often far from every phrase: prompt copies, "muy bien" for "ve atrás"), cost 20.4 against
# 22.3 for (3, 0.9) refitted; English keeps (3, 0.9) (no shortlist beat it under its guard).
TUNED_SHORTLIST: dict[str, tuple[int, float]] = {"es": (6, float("inf"))}
LR_SILENCE_SECONDS = 1.0  # the reference clip: digital silence
# Second check of confident decodings (seventh pass): Whisper copies phrases from its prompt
# ("good job, good job" from noise, "perfecto" for "correcto"), and the rescoring only sees
# unsure kinds. For a kind whose free confidence reaches the gate, its decoded phrase and the
# phrases closest to the beams, this many in all, are scored too, without the prompt, so the
# judge can check the decoded phrase against silence and against its best rival
# (`confidence.CHECK_*`). Per language, chosen on the tuning sets only
# (`benchmarks/bench_whisper.py --check --every 2 --snr 40 20`, docs/voice.md "Seventh
# pass"): English needs only its decoded phrase against silence (no margin changed a
# judgement; 2 a kind cost 90 ms a clip under load), Spanish 3 (its rival replaces a copied
# phrase: cost 12.5 against 13.8 with 2, 15.1 with 1). A language without an entry aligns nothing more.
CHECK_PER_KIND: dict[str, int] = {"en": 1, "es": 3}


# The second look (thirteenth pass): a clip whose first hearing delivers no command at a
# confidence of SLOW_BELOW or more, as a kind it is judged as, is slowed (resampled by up/down
# and played at 16 kHz: pitch, formants and tempo all lower) and heard again with the same
# route; the pipeline takes that hearing where it is surer (`pipeline.SpeechPipeline.judge`).
# Whisper base mishears high formant voices as laughter or singing ("jajaja"). Per language,
# chosen on the tuning sets only (`benchmarks/bench_whisper.py --slow ... --every 2 --snr 40
# 20`, docs/voice.md): English 9/8 (about 2 semitones), Spanish 4/3 (about 5). The looks
# are a sequence: a clip still unsure at one look is heard at the next (each a resampling of
# the clip itself). A Spanish third look at 5/3 wins on the tuning sets (`--slow 4/3,5/3`:
# cost 6.1 -> 5.3) and on the held-out voices (94.3 -> 95.5 %), but lets more real human
# speech through (rejected 95.7 / 95.2 -> 94.8 / 94.1 %; 97.6 / 96.2 -> 96.5 / 95.4 % on the
# prompts no earlier run heard), and of the verdicts it changes as many become wrong advice as
# right: not the default (fourteenth and fifteenth passes); `{"es": ((4, 3), (5, 3))}` turns it
# on.
SLOW: dict[str, tuple[tuple[int, int], ...]] = {"en": ((9, 8),), "es": ((4, 3),)}
SLOW_BELOW = 0.5
# The slowed hearing is taken only at this confidence or more: two hearings are two chances
# to hear a command in noise. Judging only (not in the fingerprint).
SLOW_FLOOR: dict[str, float] = {}

# Whether the pipeline rescores, per language: "lr" or "off", chosen on the tuning sets only
# (`benchmarks/bench_whisper.py --rescore`, docs/voice.md).
TUNED_RESCORE: dict[str, str] = {"en": "lr", "es": "lr"}


def phrase_text(phrase: str) -> str:
    """A phrase as Whisper writes a short utterance: leading space, capitalised, a period."""
    return " " + phrase[:1].upper() + phrase[1:] + "."


# The CPU path (ninth pass, docs/voice.md): CTranslate2 picks its kernels by the CPU it runs
# on (its own ISA: GENERIC, AVX, AVX2, AVX512; int8 and float GEMMs by MKL on Intel CPUs and
# oneDNN elsewhere, oneDNN then by its own ISA, VNNI included), and every choice changes the
# encoder output and so a few judgements (docs/voice.md). Where the CPU has AVX2 the same
# kernels are taken on every such CPU, Intel or AMD, with or without AVX-512: oneDNN (not
# MKL) at AVX2, CTranslate2's AVX2 kernels. Set when this module is imported (CTranslate2
# reads CT2_USE_MKL when it is imported, the other two when it first runs), only where the
# user has not set the variable: a user's choice wins and the fingerprint names it. On CPUs
# without AVX2 (or not x86) nothing is pinned and the fingerprint says so. The pin costs
# CPU where the CPU has faster kernels: 1.6-2.0x on an AVX-512 VNNI CPU (tenth pass).
# DRONECOACH_WHISPER_KERNELS=native pins nothing: the CPU's fastest kernels, judgements that
# are this CPU's own (the fingerprint then names the CPU); "pinned" (the default) pins.
CPU_PIN: dict[str, str] = {
    "CT2_USE_MKL": "0",
    "CT2_FORCE_CPU_ISA": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
KERNELS_VAR = "DRONECOACH_WHISPER_KERNELS"
KERNELS = ("pinned", "native")
_READ_AT_IMPORT = ("CT2_USE_MKL",)
_LATE: set[str] = set()  # pinned after CTranslate2 was imported: not in effect


def cpu_features() -> dict[str, bool]:
    """NumPy's detection of the CPU's features (which NPY_DISABLE_CPU_FEATURES does not
    change); empty where this NumPy does not expose it."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as cpu
    except ImportError:  # NumPy 1.x
        try:
            from numpy.core._multiarray_umath import __cpu_features__ as cpu
        except ImportError:
            return {}
    return dict(cpu)


def cpuinfo() -> dict[str, str]:
    """The first processor's fields in /proc/cpuinfo (empty where there is none)."""
    import contextlib

    info: dict[str, str] = {}
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().split("\n\n")[0].splitlines():
            key, _, value = line.partition(":")
            info[key.strip()] = value.strip()
    return info


def _has_avx2() -> bool:
    """Whether the CPU has AVX2 and FMA (`cpu_features`)."""
    cpu = cpu_features()
    return bool(cpu.get("AVX2")) and bool(cpu.get("FMA3"))


def kernels() -> str:
    """DRONECOACH_WHISPER_KERNELS ("pinned" where unset); UserError naming the variable and
    its values for anything else."""
    import os

    value = os.environ.get(KERNELS_VAR, "pinned")
    if value not in KERNELS:
        from dronecoach.errors import UserError

        raise UserError(
            f"{KERNELS_VAR}={value!r} is not one of {', '.join(KERNELS)} (pinned: the same "
            "judgements on every CPU with AVX2; native: this CPU's fastest kernels)"
        )
    return value


def _cpu_identity() -> str:
    """The CPU as /proc/cpuinfo names it (vendor, family, model) and NumPy's list of its
    features: what a native path's kernels follow."""
    import platform

    info = cpuinfo()
    flags = ",".join(sorted(k for k, v in cpu_features().items() if v))
    ident = " ".join(info.get(k, "?") for k in ("vendor_id", "cpu family", "model"))
    return f"{platform.machine()} {ident} [{flags}]"


def cpu_path() -> str:
    """The CPU path CTranslate2 takes in this process, as the recognition cache names it:
    each CPU_PIN variable's value (pinned or the user's; "late" where it was pinned after
    CTranslate2 had read it), or "unpinned" / "native" and the machine."""
    import os
    import platform

    if os.environ.get(KERNELS_VAR) == "native":
        return f"native {_cpu_identity()} " + " ".join(
            f"{k}={os.environ.get(k, '-')}" for k in CPU_PIN
        )
    if not _has_avx2():
        return f"unpinned {platform.machine()} " + " ".join(
            f"{k}={os.environ.get(k, '-')}" for k in CPU_PIN
        )
    return " ".join(
        f"{k}={'late' if k in _LATE else os.environ.get(k, v)}" for k, v in CPU_PIN.items()
    )


def pin_cpu_path() -> str:
    """Set CPU_PIN's variables the environment lacks (where the CPU has AVX2 and the kernels
    are not "native"); `cpu_path()`. An unknown DRONECOACH_WHISPER_KERNELS pins nothing here
    (an import does not fail): the recogniser refuses it (`kernels()`)."""
    import os
    import sys

    if _has_avx2() and os.environ.get(KERNELS_VAR, "pinned") == "pinned":
        late = "ctranslate2" in sys.modules
        for k, v in CPU_PIN.items():
            if k not in os.environ:
                os.environ[k] = v
                if late and k in _READ_AT_IMPORT:
                    _LATE.add(k)
    return cpu_path()


pin_cpu_path()


@lru_cache(maxsize=2)
def _load(model_dir: str, threads: int):
    kernels()
    pin_cpu_path()  # again: a variable removed since the import (before any model runs)
    from faster_whisper import WhisperModel

    # A local folder only: a model name would mean a hub download.
    return WhisperModel(model_dir, device="cpu", compute_type="int8", cpu_threads=threads)


# Log-mel features (ninth pass): faster-whisper's extractor multiplies by the mel filters with
# a BLAS sgemm (OpenBLAS picks its kernel and blocking by the CPU and thread count) and takes a
# float32 log10 that NumPy dispatches to AVX-512 code where the CPU has it, so the features
# differed in the last bit with OPENBLAS_CORETYPE, OPENBLAS_NUM_THREADS or
# NPY_DISABLE_CPU_FEATURES. The same computation in fixed order: |z|^2 as re * re + im * im,
# each band's filter bins summed one bin at a time (elementwise IEEE operations, the same
# result at any SIMD width), the log10 in float64 rounded to float32 (a float64 log that
# differs in its last bit changes the float32 result only on a rounding tie). Within one
# float32 step (1.2e-7) of faster-whisper's. The filters and window are faster-whisper's.
N_FFT, HOP, N_MELS = 400, 160, 80


@lru_cache(maxsize=1)
def _mel_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Hann window, [band, j] -> FFT bin, [band, j] -> weight): each band's nonzero filter
    bins, the j-th at column j (weight 0 past a band's last bin)."""
    from faster_whisper.feature_extractor import FeatureExtractor

    window = np.hanning(N_FFT + 1)[:-1].astype(np.float32)
    filters = FeatureExtractor.get_mel_filters(16000, N_FFT, N_MELS).astype(np.float32)
    bins = [np.flatnonzero(f) for f in filters]
    width = max(len(b) for b in bins)
    first = np.array([b[0] for b in bins])
    index = np.minimum(first[:, None] + np.arange(width)[None], N_FFT // 2)
    weight = np.zeros((N_MELS, width), np.float32)
    for m, b in enumerate(bins):
        assert (b == np.arange(b[0], b[0] + len(b))).all()  # a band's bins are contiguous
        weight[m, : len(b)] = filters[m, b]
    return window, index, weight


def log_mel(x: np.ndarray, frames: int) -> np.ndarray:
    """Whisper's log-mel features (N_MELS x `frames`) of float32 audio of `frames` * HOP
    samples, computed in an order that does not depend on the CPU (above)."""
    window, index, weight = _mel_tables()
    x = np.pad(np.asarray(x, np.float32), (N_FFT // 2, N_FFT // 2), mode="reflect")
    cols = np.lib.stride_tricks.sliding_window_view(x, N_FFT)[::HOP][:frames]
    z = np.fft.rfft(cols * window, axis=-1)  # complex64 (pocketfft: no run-time dispatch)
    re, im = z.real.T, z.imag.T
    power = re * re + im * im
    mel = np.zeros((N_MELS, power.shape[1]), np.float32)
    for j in range(weight.shape[1]):
        mel += weight[:, j, None] * power[index[:, j]]
    spec = np.log10(np.maximum(mel, 1e-10).astype(np.float64)).astype(np.float32)
    spec = np.maximum(spec, spec.max() - 8.0)
    return (spec + 4.0) / 4.0


def onset(x: np.ndarray) -> int:
    """Samples before the first 10 ms frame within LEAD_DB of the clip's loudest (`len(x)`
    where no frame holds any sound: digital silence or a clip shorter than a frame)."""
    n = len(x) // HOP
    f = np.asarray(x[: n * HOP], np.float64).reshape(n, HOP)
    power = np.mean(f * f, axis=1)
    if n == 0 or power.max() <= 0:
        return len(x)
    return int(np.argmax(power >= power.max() * 10 ** (-LEAD_DB / 10))) * HOP


def sound_span(x: np.ndarray) -> tuple[int, int] | None:
    """(first, end) sample of the clip's sound: its first to its last 10 ms frame within
    LEAD_DB of its loudest (None where it has none)."""
    start = onset(x)
    return None if start == len(x) else (start, len(x) - onset(x[::-1]))


def slowed(x: np.ndarray, lang: str, look: int = 0) -> np.ndarray:
    """int16 samples `x` resampled by the language's SLOW ratio of look `look` (played at
    16 kHz: slower and lower), for the second look and those after it."""
    from scipy.signal import resample_poly

    from dronecoach.speech.audio import to_int16

    up, down = SLOW[lang][look]
    return to_int16(resample_poly(np.asarray(x, np.float64) / 32768.0, up, down))


def lead_in(x: np.ndarray, window: float) -> np.ndarray:
    """`x` with the digital silence before it that LEAD_MODE asks for, within the window. A
    clip longer than the window first loses the quiet before and after its sound beyond
    LEAD_SECONDS each: the encoder hears only the window (Spanish's is 6 s of the 10 s an
    utterance may last), so a word after a long pause would otherwise not be heard at all."""
    if LEAD_MODE == "off":
        return x
    lead, size = int(LEAD_SECONDS * 16000), int(window * 16000)
    span = sound_span(x)
    if span is None:
        return x  # no sound to put anywhere
    start, end = span
    if len(x) > size:
        x = x[max(0, start - lead) : end + lead]
        start = min(start, lead)
    want = lead - start if LEAD_MODE == "top-up" else lead
    want = min(want, size - len(x))
    if want <= 0:
        return x
    return np.concatenate([np.zeros(want, np.asarray(x).dtype), x])


class WhisperRecognizer:
    """One language's free transcription with Whisper base; `decode` is deterministic."""

    def __init__(
        self,
        dictionary: Dictionary,
        lang: str,
        prompt: str | None = None,
        window: float | None = None,
        cache_dir: Path | None = None,
        rescore: bool = False,
    ):
        if prompt not in PROMPTS:
            raise ValueError(f"prompt must be one of {PROMPTS}")
        kernels()  # a bad DRONECOACH_WHISPER_KERNELS is refused before anything is heard
        dictionary.require(lang)
        self.dictionary, self.lang, self.prompt = dictionary, lang, prompt
        self.window = TUNED_WINDOW.get(lang, WINDOW_SECONDS) if window is None else window
        self.text_lang = lang
        self.cache_dir = cache_dir
        self.rescore = rescore
        self._silence_scores: dict[str, float] = {}

    @cached_property
    def fingerprint(self) -> str:
        from dronecoach.speech import model_files

        h = hashlib.sha256()
        h.update(
            f"whisper {model_files.fingerprint()} faster-whisper {FASTER_WHISPER} "
            f"{self.lang} beam{BEAM} max{MAX_NEW_TOKENS} window{self.window:g} "
            f"prompt={self.prompt} v{DECODE_VERSION} {cpu_path()}".encode()
        )
        if NO_REPEAT_NGRAM:
            h.update(f" no-repeat {NO_REPEAT_NGRAM}".encode())
        if LEAD_MODE != "off":
            h.update(f" lead {LEAD_MODE} {LEAD_SECONDS:g} s {LEAD_DB:g} dB fit".encode())
        if self.prompt:
            h.update(self._prompt_text.encode())
        if self.rescore:  # the gate uses the confidence weights: they decide what is scored
            from dronecoach.speech.confidence import (
                CHECK_MARGIN,
                CHECK_SILENCE,
                COVER_WORD_FAR,
                FREE_WEIGHTS,
                LR_COVER,
            )

            per_kind, far = self.shortlist_size
            h.update(
                f" rescore v{RESCORE_VERSION} rows{ALIGN_ROWS} per-kind{per_kind} below{self.gate:g} "
                f"far{far:g} silence{LR_SILENCE_SECONDS:g} "
                f"weights{FREE_WEIGHTS.get(self.lang)} "
                f"cover{LR_COVER.get(self.lang, 0):g}@{COVER_WORD_FAR:g}".encode()
            )
            if self.check_size:  # the second check of sure kinds: what is scored and judged
                h.update(
                    f" check{self.check_size} silence>={CHECK_SILENCE.get(self.lang)} "
                    f"margin<={CHECK_MARGIN.get(self.lang)} "
                    f"unprompted{self.lang in UNPROMPTED}".encode()
                )
            if self.lang in SLOW:  # what is heard again, and the judgement that decides it
                from dronecoach.speech.confidence import LR_BELOW, LR_WEIGHTS, UNPROMPTED_FAR

                looks = SLOW[self.lang][0] if len(SLOW[self.lang]) == 1 else SLOW[self.lang]
                h.update(  # (one look written as before the looks were a sequence)
                    f" slow {looks} below{SLOW_BELOW:g} lr{LR_WEIGHTS.get(self.lang)}"
                    f"@{LR_BELOW.get(self.lang)} far{UNPROMPTED_FAR.get(self.lang)}".encode()
                )
        return h.hexdigest()[:24]

    @cached_property
    def _prompt_text(self) -> str:
        entries = self.dictionary.entries(self.lang)
        if self.prompt == "context":
            return CONTEXT.get(self.lang, "")
        if self.prompt == "names":
            first: dict[str, str] = {}
            for command, phrase in entries:
                first.setdefault(command, phrase)
            entries = list(first.items())
        return ", ".join(dict.fromkeys(p for _, p in entries)) + "."

    @cached_property
    def _model(self):
        from dronecoach.speech import model_files

        return _load(str(model_files.model_dir(self.cache_dir)), THREADS)

    @cached_property
    def _prompt_tokens(self) -> list[int]:
        from faster_whisper.tokenizer import Tokenizer

        m = self._model
        tok = Tokenizer(m.hf_tokenizer, True, task="transcribe", language=self.lang)
        self._tokenizer = tok
        out: list[int] = []
        if self.prompt:
            out += [tok.sot_prev, *tok.encode(" " + self._prompt_text.strip())]
        return [*out, *tok.sot_sequence, tok.no_timestamps]

    @cached_property
    def _start_tokens(self) -> list[int]:
        """The decoder's start without the prompt: sot, language, task, no-timestamps (what
        a recogniser without the prompt starts from)."""
        return self._prompt_tokens[-len(self._tokenizer.sot_sequence) - 1 :]

    def _features(self, samples: np.ndarray) -> np.ndarray:
        """Log-mel frames of the clip zero-padded (in audio) to the window, as Whisper's own
        pre-processing pads a short segment."""
        x = np.asarray(samples)
        x = x.astype(np.float32) / 32768.0 if x.dtype == np.int16 else x.astype(np.float32)
        n = int(self.window * 100)
        x = np.pad(x[: n * HOP], (0, max(0, n * HOP - len(x))))
        return log_mel(x, n)

    def decode(self, samples: np.ndarray, kind: str | None = None) -> Hypothesis:
        """Hypothesis of one clip (16 kHz mono, int16 or float); `kind` is not used (the
        recogniser is free; the matcher restricts)."""
        return self.decode_many([samples])[0]

    @property
    def shortlist_size(self) -> tuple[int, float]:
        """(phrases shortlisted a kind, distance limit of its closest phrase) for rescoring."""
        return TUNED_SHORTLIST.get(self.lang, (RESCORE_PER_KIND, RESCORE_FAR))

    @property
    def check_size(self) -> int:
        """Phrases of each sure kind scored for the second check (0: no check)."""
        return CHECK_PER_KIND.get(self.lang, 0)

    @property
    def gate(self) -> float:
        """The free confidence under which a kind's phrases are rescored."""
        from dronecoach.speech.confidence import LR_BELOW

        return LR_BELOW.get(self.lang, 0.5) if RESCORE_BELOW is None else RESCORE_BELOW

    def _encode(self, feats: np.ndarray) -> np.ndarray:
        """Encoder output of a batch of log-mel frames, ENCODE_ROWS clips a call."""
        import ctranslate2

        model = self._model.model
        parts = []
        for i in range(0, len(feats), ENCODE_ROWS):
            x = ctranslate2.StorageView.from_array(np.ascontiguousarray(feats[i : i + ENCODE_ROWS]))
            parts.append(np.asarray(model.encode(x, to_cpu=True)))
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def _align_scores(
        self, enc: np.ndarray, rows: list[int], phrases: list[str], frames: list[int]
    ) -> list[float]:
        """Summed token log-probability of each phrase (`phrase_text`) after the start tokens
        (no prompt), given the row of the encoder output `enc` it is scored under (`align`,
        ALIGN_ROWS phrases a call)."""
        import ctranslate2

        if not phrases:
            return []
        start = self._start_tokens
        tok = self._tokenizer
        tokens = [tok.encode(phrase_text(p)) for p in phrases]
        out: list[float] = []
        for i in range(0, len(phrases), ALIGN_ROWS):
            part = np.ascontiguousarray(enc[rows[i : i + ALIGN_ROWS]], dtype=np.float32)
            res = self._model.model.align(
                ctranslate2.StorageView.from_array(part), start,
                tokens[i : i + ALIGN_ROWS], frames[i : i + ALIGN_ROWS],
            )  # fmt: skip
            out += [
                float(np.log(np.maximum(1e-12, np.asarray(r.text_token_probs))).sum()) for r in res
            ]
        return out

    @cached_property
    def _silence_groups(self) -> dict[str, tuple[str, ...]]:
        """phrase -> the ALIGN_ROWS phrases its silence score is computed with: the language's
        phrases sorted, cut into fixed groups, so a score never depends on which phrases a
        process needed before (a call's rows change its results in the last bits)."""
        ps = sorted({p for _, p in self.dictionary.entries(self.lang)})
        groups = [tuple(ps[i : i + ALIGN_ROWS]) for i in range(0, len(ps), ALIGN_ROWS)]
        return {p: g for g in groups for p in g}

    def silence_scores(self, phrases: list[str]) -> list[float]:
        """Each phrase's `_align_scores` under LR_SILENCE_SECONDS of digital silence (once
        per phrase and process, with its fixed group: `_silence_groups`)."""
        need = [p for p in dict.fromkeys(phrases) if p not in self._silence_scores]
        groups = list(dict.fromkeys(self._silence_groups.get(p, (p,)) for p in need))
        if groups:
            x = np.zeros(int(LR_SILENCE_SECONDS * 16000), np.float32)
            feats = self._features(x)[None]
            enc = self._encode(feats)
            for g in groups:  # one call a group (at most ALIGN_ROWS phrases)
                got = self._align_scores(enc, [0] * len(g), list(g), [feats.shape[-1]] * len(g))
                self._silence_scores.update(zip(g, got, strict=True))
        return [self._silence_scores[p] for p in phrases]

    def _generate(self, e: np.ndarray, prompt: list[int], chunk: list[np.ndarray]):
        """Hypotheses of encoder rows `e` (one per clip of `chunk`) after `prompt`."""
        import ctranslate2

        tok = self._tokenizer
        res = self._model.model.generate(
            ctranslate2.StorageView.from_array(np.ascontiguousarray(e)), [prompt] * len(chunk),
            beam_size=BEAM, num_hypotheses=BEAM, max_length=len(prompt) + MAX_NEW_TOKENS,
            return_scores=True, return_no_speech_prob=True, suppress_blank=True,
            sampling_temperature=1.0, sampling_topk=1, no_repeat_ngram_size=NO_REPEAT_NGRAM,
        )  # fmt: skip
        hyps = []
        for c, r in zip(chunk, res, strict=True):
            texts = [tok.decode([t for t in s if t < tok.eot]).strip() for s in r.sequences_ids]
            score = float(r.scores[0]) if r.scores else None
            hyps.append(
                Hypothesis(
                    texts[0] if texts else "", tuple(texts[1:]), self.lang,
                    frames=len(c) // 160, logprob=score, no_speech=float(r.no_speech_prob),
                )
            )  # fmt: skip
        return hyps

    def decode_many(self, clips: list[np.ndarray], shortlist=None, again=None) -> list[Hypothesis]:
        """Hypotheses of many clips, BATCH at a time (same results as one by one).
        `shortlist` (with `rescore`): hypothesis -> phrases to rescore (empty: none); their
        log-likelihood ratios go into `Hypothesis.rescored`. `again` (index, hypothesis) ->
        bool: the clips decoded once more without the prompt (`Hypothesis.unprompted`), from
        the same encoder output: the prompt changes only the decoder, and a clip's encoder
        rows are the same bytes in any batch, so this is a recogniser without the prompt's
        decoding of those clips, without a second encoder pass."""
        import dataclasses

        out: list[Hypothesis] = []
        prompt = self._prompt_tokens
        clips = [lead_in(c, self.window) for c in clips]
        for i in range(0, len(clips), BATCH):
            chunk = clips[i : i + BATCH]
            feats = np.stack([self._features(c) for c in chunk])
            e = self._encode(feats)
            hyps = self._generate(e, prompt, chunk)
            if self.rescore and shortlist is not None:
                lists = [list(shortlist(h)) for h in hyps]
                n = feats.shape[-1]
                for j, ph in enumerate(lists):
                    if not ph:
                        continue
                    # One clip's phrases per align call (ninth pass): a call mixing clips gave a
                    # ratio that depended on its neighbours (one of 12 by 0.05: batched was not
                    # one by one), so a clip's calls are the same batched or alone.
                    frames = [min(n, max(1, len(chunk[j]) // 160))] * len(ph)
                    got = self._align_scores(e, [j] * len(ph), ph, frames)
                    sil = self.silence_scores(ph)
                    lr = tuple((p, round(g - z, 4)) for p, g, z in zip(ph, got, sil, strict=True))
                    hyps[j] = dataclasses.replace(hyps[j], rescored=lr)
            rows = [j for j, h in enumerate(hyps) if again is not None and again(i + j, h)]
            if rows:
                got = self._generate(e[rows], self._start_tokens, [chunk[j] for j in rows])
                for j, g in zip(rows, got, strict=True):
                    hyps[j] = dataclasses.replace(
                        hyps[j], unprompted=(g.text, g.nbest, g.logprob, g.no_speech)
                    )
            out += hyps
        return out
