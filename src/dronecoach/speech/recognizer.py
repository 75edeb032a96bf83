"""Offline speech recognition with pocketsphinx 5 (US-English acoustic model from the wheel).

Modes:
- "grammar": a JSGF grammar of the dictionary's phrases of the expected kind (the recogniser
  can only say a domain phrase; fast and accurate). Spanish uses the generated lexicon.
- "free": the wheel's general English language model and full CMU dictionary (the paper's
  setting: the recogniser knows nothing of the domain; matching does the work). For Spanish
  the hypothesis comes out in English words, which the phoneme matcher reads as English.

Every mode also runs an unconstrained phone loop (pocketsphinx's `allphone` search with the
wheel's `en-us-phone.lm.bin`) over the same audio: its phone string is the phoneme hypothesis
the matcher compares with every dictionary phrase, and its acoustic score is the reference
of the likelihood-ratio confidence (`confidence.py`). Scores come back from pocketsphinx 5 as
probabilities (`logmath_exp` of the integer log score); they are stored as natural logs, or
None where the exponential underflowed.

Determinism: `reinit_feat()` before every utterance (NOTES pitfall 2), so a clip's hypothesis
does not depend on what was decoded before it. Leading/trailing background is trimmed to a
short margin by an energy detector before decoding (cuts CPU, and cepstral mean normalisation
sees mostly speech).
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Literal

import numpy as np

from dronecoach.speech import lexicon
from dronecoach.speech.dictionary import KINDS, Dictionary

Mode = Literal["grammar", "free"]
MODES: tuple[str, ...] = ("grammar", "free")
FRAME = 160  # 10 ms at 16 kHz
MARGIN_FRAMES = 25
LEVEL = 0.35  # share of the clip's energy range (dB) above its floor that counts as speech
# Per-language trimming (margin frames, level). English: a tighter speech region with a wider
# margin, chosen on 4 corpus seeds x 40/20 dB (+0.5-1 point at 40 dB, +3 at 20 dB on average);
# Spanish keeps the defaults (the English setting left its mean unchanged: no reason to move).
TRIM: dict[str, tuple[int, float]] = {"en": (35, 0.5)}
# Decoder settings of grammar mode (see docs/voice.md for how they were chosen).
# topn 8 (Gaussians scored per frame, default 4) gained 2-3 points at 20 dB for ~1 ms per clip;
# wider beams, insertion penalties, noise removal and VTLN warps did not help (docs/voice.md).
DECODER_OPTIONS: dict = {"topn": 8}
# When the grammar search ends outside a final state its best path is a phrase prefix ("go",
# "move"); the n-best list often holds the complete phrase, which is then preferred.
NBEST_RESCUE = 10
RESCUE_VERSION = 2  # bump when the choice among hypotheses changes (invalidates caches)
# The phone loop: search name, phone bigram file of the wheel, what it records (bump on change).
PHONE_LOOP = "phones"
PHONE_LM = "en-us-phone.lm.bin"
PHONE_LOOP_VERSION = 2
# The phone loop hears only the speech core: 8 frames of margin instead of the grammar's 25-35
# (it scores every senone in every frame: 55 -> 35 ms per clip, same phones on the corpus).
LOOP_MARGIN_FRAMES = 8
NBEST_KEEP = 5  # unused by decoding (an n-best fusion was not kept); part of the fingerprint


@dataclass(frozen=True)
class Hypothesis:
    """What the recogniser heard: best text, the n-best texts, their words' language, and
    the acoustic evidence: the phone loop's phones, the number of frames decoded, and natural
    log scores (acoustic and total) of the best path and of the phone loop."""

    text: str
    nbest: tuple[str, ...]
    text_lang: str
    phones: tuple[str, ...] = ()
    frames: int = 0
    path_ascore: float | None = None
    path_score: float | None = None
    loop_ascore: float | None = None
    loop_score: float | None = None
    loop_frames: int = 0
    # A neural recogniser's own evidence (Whisper; None for pocketsphinx): length-normalised
    # log-probability of the best text, and the probability that the clip holds no speech.
    logprob: float | None = None
    no_speech: float | None = None
    # Domain-constrained rescoring (Whisper with `rescore`): (phrase, log-likelihood ratio)
    # of the shortlisted phrases, i.e. the phrase's summed token log-probability given the
    # clip minus the same given silence; empty where the free decoding was sure or far from
    # every phrase (`WhisperRecognizer.gate`, `whisper.RESCORE_FAR`).
    rescored: tuple[tuple[str, float], ...] = ()
    # The clip decoded again without the prompt (text, n-best, log-probability, no-speech
    # probability), where the second check refused its decoded phrase as copied from the
    # prompt (`pipeline.SpeechPipeline.hear_many`, `whisper.UNPROMPTED`); None elsewhere.
    unprompted: tuple[str, tuple[str, ...], float | None, float | None] | None = None
    # The kinds ("action", "evaluation", "any" for no kind) whose judgements decided the
    # clip's re-decodes (the copy check's decoding without the prompt, the second look): a
    # cached hypothesis judged as another kind gets them then (`pipeline.SpeechPipeline.
    # complete`). None: not recorded (a decoding without those routes, or one from before
    # kinds were recorded, when every kind was looked at).
    checked: tuple[str, ...] | None = None
    # The second look: the clip slowed (`whisper.slowed`) and heard again, where the first
    # hearing delivers no sure command as a kind it is judged as (`pipeline`); None elsewhere.
    # Its own `slowed` is the next look's hearing, where it is unsure too (`whisper.SLOW`).
    slowed: Hypothesis | None = None

    def to_json(self) -> list:
        out = [self.text, list(self.nbest), self.text_lang, list(self.phones), self.frames,
               self.path_ascore, self.path_score, self.loop_ascore, self.loop_score,
               self.loop_frames]  # fmt: skip
        checked = self.checked is not None or self.slowed is not None
        extra = self.unprompted is not None or checked
        if self.logprob is not None or self.no_speech is not None or self.rescored or extra:
            out += [self.logprob, self.no_speech]
        if self.rescored or extra:
            out.append([[p, r] for p, r in self.rescored])
        if extra:
            if self.unprompted is None:
                out.append(None)
            else:
                text, nbest, logprob, no_speech = self.unprompted
                out.append([text, list(nbest), logprob, no_speech])
        if checked:
            out.append(None if self.checked is None else list(self.checked))
        if self.slowed is not None:
            out.append(self.slowed.to_json())
        return out

    @classmethod
    def from_json(cls, v: list) -> Hypothesis:
        rescored = tuple((str(p), float(r)) for p, r in v[12]) if len(v) > 12 else ()
        u = v[13] if len(v) > 13 else None
        unprompted = None if u is None else (u[0], tuple(u[1]), u[2], u[3])
        checked = tuple(str(k) for k in v[14]) if len(v) > 14 and v[14] is not None else None
        slowed = cls.from_json(v[15]) if len(v) > 15 else None
        return cls(v[0], tuple(v[1]), v[2], tuple(v[3]), *v[4:12], rescored=rescored,
                   unprompted=unprompted, checked=checked, slowed=slowed)  # fmt: skip


def _ln(p: float) -> float | None:
    """Natural log of a pocketsphinx probability (None where `logmath_exp` underflowed)."""
    return math.log(p) if p > 0 else None


def _sum_ln(values) -> float | None:
    out = 0.0
    for v in values:
        if v is None:
            return None
        out += v
    return out


def trim(samples: np.ndarray, margin: int = MARGIN_FRAMES, level: float = LEVEL) -> np.ndarray:
    """Cut leading/trailing background to `margin` frames around the loud part (frames more
    than `level` of the way from the energy floor to the peak, in dB)."""
    n = len(samples) // FRAME
    if n < 3:
        return samples
    e = (samples[: n * FRAME].astype(np.float64).reshape(n, FRAME) ** 2).mean(axis=1)
    e = 10 * np.log10(e + 1e-9)
    floor, peak = np.percentile(e, 10), e.max()
    if peak - floor < 6:  # no clear speech: leave it to the recogniser
        return samples
    loud = np.flatnonzero(e > floor + level * (peak - floor))
    lo, hi = max(0, loud[0] - margin), min(n, loud[-1] + 1 + margin)
    return samples[lo * FRAME : hi * FRAME]


def model_dir() -> Path:
    import pocketsphinx

    return Path(pocketsphinx.get_model_path()) / "en-us"


def jsgf(phrases: list[str]) -> str:
    """A JSGF grammar accepting exactly one of the phrases."""
    body = " | ".join(sorted(set(phrases)))
    return f"#JSGF V1.0;\ngrammar commands;\npublic <command> = {body} ;\n"


class Recognizer:
    """One decoder for one language and mode; `decode` is deterministic per clip."""

    def __init__(
        self,
        dictionary: Dictionary,
        lang: str,
        mode: str = "grammar",
        trim: bool = True,
        options: dict | None = None,
    ):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}")
        dictionary.require(lang)
        self.dictionary, self.lang, self.mode, self.use_trim = dictionary, lang, mode, trim
        self.text_lang = lang if mode == "grammar" else "en"
        self.options = dict(DECODER_OPTIONS if options is None else options)
        self.trim_params = TRIM.get(lang, (MARGIN_FRAMES, LEVEL))

    @cached_property
    def _decoder(self):
        import pocketsphinx as ps

        if self.mode == "free":
            return _free_decoder()[0]
        d = self.dictionary
        prons = lexicon.pronunciations(d.words(self.lang), self.lang, d.voices[self.lang])
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "domain.dict"
            path.write_text(lexicon.format_lexicon(prons), encoding="utf-8")
            dec = ps.Decoder(
                hmm=str(model_dir() / "en-us"), dict=str(path), lm=None, loglevel="FATAL",
                **self.options,
            )  # fmt: skip
        for kind in (*KINDS, "any"):
            entries = d.entries(self.lang, None if kind == "any" else kind)
            dec.add_jsgf_string(kind, jsgf([p for _, p in entries]))
        dec.add_allphone_file(PHONE_LOOP, str(model_dir() / PHONE_LM))
        return dec

    @cached_property
    def fingerprint(self) -> str:
        """Identifies everything that decides a hypothesis except the audio (cache keys)."""
        import pocketsphinx

        h = hashlib.sha256()
        version = getattr(pocketsphinx, "__version__", "")
        h.update(
            f"pocketsphinx {version} {self.mode} trim={self.use_trim} {self.trim_params} "
            f"{sorted(self.options.items())} loop-v{PHONE_LOOP_VERSION} nbest{NBEST_KEEP}".encode()
        )
        files = ["en-us/mdef", "en-us/means", "en-us/variances", "en-us/transition_matrices"]
        files.append(PHONE_LM)
        files += ["en-us.lm.bin", "cmudict-en-us.dict"] if self.mode == "free" else []
        for name in files:
            p = model_dir() / name
            h.update(f"{name}:{p.stat().st_size if p.exists() else 0}".encode())
        if self.mode == "grammar":
            h.update(f"{self.lang} {self.dictionary.digest()} rescue-v{RESCUE_VERSION}".encode())
            if self.lang == "en":
                h.update(str(lexicon.cmudict_path().stat().st_size).encode())
            elif (p := lexicon.lexicon_path(self.lang)) is not None:
                h.update(p.read_bytes())
        return h.hexdigest()[:24]

    def decode(self, samples: np.ndarray, kind: str | None = None, nbest: int = 0) -> Hypothesis:
        """Hypothesis for 16 kHz mono int16 samples; grammar mode restricts to `kind`.

        In grammar mode a prefix-only best path ("go", "move") is replaced by the first
        complete phrase of the n-best list (`NBEST_RESCUE` entries), if any; an empty best
        path stays empty (background noise must not become advice). The phone loop then
        decodes the same audio."""
        dec = self._decoder
        dec.activate_search((kind or "any") if self.mode == "grammar" else _free_decoder()[1])
        x = trim(samples, *self.trim_params) if self.use_trim else samples
        raw = np.ascontiguousarray(x, dtype=np.int16).tobytes()
        _run(dec, raw)
        hyp = dec.hyp()
        text = _clean(hyp.hypstr if hyp is not None else "")
        path_score = _ln(hyp.score) if hyp is not None else None
        path_ascore = _sum_ln(_ln(s.ascore) for s in dec.seg()) if hyp is not None else None
        frames = dec.n_frames()
        phrases = set()
        if self.mode == "grammar" and text:  # empty: nothing heard, nothing to rescue
            phrases = self._phrases[kind or "any"]
        want = max(nbest, NBEST_RESCUE if phrases and text not in phrases else 0)
        alts: list[str] = []
        if want > 0:
            for i, nb in enumerate(dec.nbest()):
                if i >= want:
                    break
                t = _clean(getattr(nb, "hypstr", "") or "")
                if t not in alts:
                    alts.append(t)
        if phrases and text not in phrases:
            text = next((a for a in alts if a in phrases), text)
        dec.activate_search(PHONE_LOOP)
        if self.use_trim:
            core = trim(samples, LOOP_MARGIN_FRAMES, self.trim_params[1])
            raw = np.ascontiguousarray(core, dtype=np.int16).tobytes()
        _run(dec, raw)
        segs = list(dec.seg() or ()) if dec.hyp() is not None else []
        loop = dec.hyp()
        phones = tuple(s.word for s in segs if s.word != "SIL" and not s.word.startswith("+"))
        return Hypothesis(
            text, tuple(alts[:nbest]), self.text_lang, phones, frames, path_ascore, path_score,
            _sum_ln(_ln(s.ascore) for s in segs) if segs else None,
            _ln(loop.score) if loop is not None else None, dec.n_frames(),
        )  # fmt: skip

    @cached_property
    def _phrases(self) -> dict[str, set[str]]:
        d = self.dictionary
        out = {k: {p for _, p in d.entries(self.lang, k)} for k in KINDS}
        out["any"] = {p for _, p in d.entries(self.lang)}
        return out


@lru_cache(maxsize=1)
def _free_decoder():
    """(decoder, name of its LM search): the general-LM decoder (loads the 130k-word
    dictionary: seconds), shared by languages."""
    import pocketsphinx as ps

    dec = ps.Decoder(
        hmm=str(model_dir() / "en-us"),
        lm=str(model_dir() / "en-us.lm.bin"),
        dict=str(lexicon.cmudict_path()),
        loglevel="FATAL",
    )
    name = dec.current_search()
    dec.add_allphone_file(PHONE_LOOP, str(model_dir() / PHONE_LM))
    return dec, name


def _run(dec, raw: bytes) -> None:
    """One utterance through the active search (feature state reset first: NOTES pitfall 2)."""
    dec.reinit_feat()
    dec.start_utt()
    dec.process_raw(raw, full_utt=True)
    dec.end_utt()


def _clean(text: str) -> str:
    """Drop filler/noise tokens and pronunciation-variant suffixes."""
    words = [w.split("(")[0] for w in text.split() if not w.startswith(("<", "[", "++"))]
    return " ".join(words)
