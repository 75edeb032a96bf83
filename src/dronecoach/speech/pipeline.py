"""One utterance -> what the trainer meant, or a reasoned rejection: the voice pipeline.

    pipeline = SpeechPipeline(load_dictionary(), "es")
    u = pipeline.understand(samples)          # 16 kHz mono float in [-1, 1] (or int16)
    u.command, u.kind, u.confidence, u.reason  # "left", "action", 0.93, None

Steps: (1) the audio is checked (length limit, silence); (2) pocketsphinx decodes it with the
dictionary's grammar (or the free language model) *and* with an unconstrained phone loop
(`recognizer`); (3) the grammar's text is matched to a phrase (`matcher`), and the phone
loop's phonemes are matched by Levenshtein distance to every phrase of the kind (the paper's
phoneme matching, on a hypothesis the grammar did not force); (4) the acoustic confidence
(`confidence`) fuses the path's likelihood ratio against the phone loop with the phoneme
distances; below `threshold` the utterance is rejected with a `reason`.

`listen`, `speech-report` and the voice channel all go through `SpeechPipeline` (decoding is
cached by the channel through `hear`; `judge` is cheap and re-run on every build).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from functools import cached_property

import numpy as np
from rapidfuzz.distance import Levenshtein

from dronecoach.errors import UserError
from dronecoach.speech import confidence as conf
from dronecoach.speech import phonemes
from dronecoach.speech.audio import DEFAULT_MAX_SECONDS, SAMPLE_RATE, decode_audio, to_int16
from dronecoach.speech.dictionary import KINDS, Dictionary, kind_of, normalize_text
from dronecoach.speech.matcher import PhonemeMatcher, make_matcher
from dronecoach.speech.recognizer import MODES, Hypothesis, Recognizer

# The end of the second check's reason for a refused copy (what the fallback looks for).
COPIED = "a phrase copied from the prompt"
ANY = "any"  # a judgement as no kind, in Hypothesis.checked

DEFAULT_THRESHOLD = 0.5
# The recognisers behind the seam; "auto" is the one the measurements chose (`AUTO`,
# docs/voice.md). The options' `mode` and `decoder` are pocketsphinx's; Whisper is free.
RECOGNIZERS: tuple[str, ...] = ("pocketsphinx", "whisper", "auto")
RESCORES: tuple[str, ...] = ("off", "lr", "tuned")
AUTO = "whisper"
QUIET_DBFS = -65.0  # loudest 10 ms below this: nothing to decode (a quiet room, a muted mic)
MIN_PHONES = 2  # a phone loop that hears fewer phones heard noise, claps or a click

__all__ = [
    "DEFAULT_THRESHOLD",
    "PipelineOptions",
    "SpeechPipeline",
    "Understanding",
    "decode_audio_bytes",
]


@dataclass(frozen=True)
class PipelineOptions:
    """How utterances are decoded and judged.

    mode: "grammar" (JSGF of the phrases) or "free" (general English LM, the paper's setting);
    matcher: "phoneme" or "text" matching of the recognised text; threshold: minimum
    acoustic confidence to accept; max_seconds: longest utterance accepted;
    decoder: pocketsphinx options (None: the tuned defaults of `recognizer.DECODER_OPTIONS`);
    recognizer: "pocketsphinx", "whisper" or "auto" (resolved to `AUTO`; see `resolved`);
    prompt: Whisper's initial prompt: None, "phrases" (the dictionary's phrases of the
    language), "names" (each command's first phrase), "context" (a sentence, no phrases)
    or "tuned" (the one chosen per language on the tuning sets,
    `whisper.TUNED_PROMPT`); rescore: Whisper's domain-constrained rescoring where the free
    decoding is unsure, "lr" (likelihood ratio against silence, `whisper.py`), "off" or
    "tuned" (`whisper.TUNED_RESCORE` of the language).
    """

    mode: str = "grammar"
    matcher: str = "phoneme"
    threshold: float = DEFAULT_THRESHOLD
    max_seconds: float = DEFAULT_MAX_SECONDS
    decoder: dict | None = field(default=None, hash=False)
    recognizer: str = "pocketsphinx"
    prompt: str | None = "tuned"
    rescore: str = "tuned"

    def __post_init__(self) -> None:
        if self.rescore not in RESCORES:
            raise UserError(f"rescore {self.rescore!r} must be one of {', '.join(RESCORES)}")
        if self.prompt not in (None, "phrases", "names", "context", "tuned"):
            raise UserError(
                f"prompt {self.prompt!r} must be None, 'phrases', 'names', 'context' or 'tuned'"
            )
        if self.recognizer not in RECOGNIZERS:
            raise UserError(
                f"recognizer {self.recognizer!r} must be one of {', '.join(RECOGNIZERS)}"
            )
        if self.mode not in MODES:
            raise UserError(f"decoding mode {self.mode!r} must be one of {', '.join(MODES)}")
        if self.matcher not in ("phoneme", "text"):
            raise UserError(f"matcher {self.matcher!r} must be 'phoneme' or 'text'")
        if not 0.0 <= self.threshold <= 1.0:
            raise UserError(f"threshold {self.threshold} must be within 0..1")
        if not self.max_seconds > 0:
            raise UserError(f"max_seconds {self.max_seconds} must be positive")

    @property
    def resolved(self) -> str:
        """The recogniser that decodes: "pocketsphinx" or "whisper"."""
        return AUTO if self.recognizer == "auto" else self.recognizer

    @property
    def decoding_key(self) -> tuple:
        """What decides decoding (pipelines equal in it share a loaded recogniser)."""
        if self.resolved == "whisper":
            return ("whisper", self.prompt, self.rescore)
        return ("pocketsphinx", self.mode, repr(sorted((self.decoder or {}).items())))


@dataclass(frozen=True)
class Understanding:
    """What one utterance was taken for. `command` None = rejected, and `reason` says why.

    text: the recogniser's words; phonemes: the phone loop's ARPAbet phones; phrase: the
    dictionary phrase the text matched; distance: normalised phoneme distance of the phone
    hypothesis to that phrase (0 = identical); confidence: acoustic confidence in [0, 1];
    slowed: taken from Whisper's second look (the clip slowed and heard again)."""

    text: str
    phonemes: str
    phrase: str | None
    command: str | None
    kind: str | None
    distance: float | None
    confidence: float
    reason: str | None
    slowed: bool = False

    @property
    def reason_is_copy(self) -> bool:
        """Refused by the second check as a phrase copied from Whisper's prompt."""
        return self.command is None and bool(self.reason) and self.reason.endswith(COPIED)

    def to_json(self) -> dict:
        d = asdict(self)
        d["confidence"] = round(self.confidence, 4)
        d["distance"] = None if self.distance is None else round(self.distance, 4)
        return d


def _checked_names(kinds: frozenset[str | None]) -> set[str]:
    """Kinds as `Hypothesis.checked` names them (`ANY` for no kind)."""
    return {ANY if k is None else k for k in kinds}


def decode_audio_bytes(data: bytes, max_seconds: float = DEFAULT_MAX_SECONDS) -> np.ndarray:
    """Bytes of a sound file (WAV, FLAC, OGG, MP3, ...) -> 16 kHz mono float in [-1, 1].

    UserError with a clear message for empty, non-audio, too long or silent input."""
    return decode_audio(bytes(data), max_seconds, "audio data")


def loudest_dbfs(x: np.ndarray) -> float:
    """Level of the loudest 10 ms of int16 samples, dB relative to full scale."""
    n = len(x) // 160
    if n == 0:
        return -120.0
    e = (x[: n * 160].astype(np.float64).reshape(n, 160) ** 2).mean(axis=1).max()
    return float(10 * np.log10(e / 32768.0**2 + 1e-12))


class SpeechPipeline:
    """Recogniser + matchers + confidence for one dictionary language."""

    def __init__(self, dictionary: Dictionary, lang: str, options: PipelineOptions | None = None):
        dictionary.require(lang)
        self.dictionary, self.lang = dictionary, lang
        self.options = options or PipelineOptions()
        if self.options.resolved == "whisper":
            from dronecoach.speech.whisper import TUNED_PROMPT, TUNED_RESCORE, WhisperRecognizer

            prompt = self.options.prompt
            prompt = TUNED_PROMPT.get(lang) if prompt == "tuned" else prompt
            rescore = self.options.rescore
            rescore = TUNED_RESCORE.get(lang, "off") if rescore == "tuned" else rescore
            self.recognizer = WhisperRecognizer(dictionary, lang, prompt, rescore=rescore == "lr")
        else:
            self.recognizer = Recognizer(
                dictionary, lang, self.options.mode, options=self.options.decoder
            )

    def with_options(self, options: PipelineOptions) -> SpeechPipeline:
        """The same pipeline judging with other options (shares the loaded decoder when the
        mode and decoder options are the same)."""
        if options == self.options:
            return self
        if options.decoding_key != self.options.decoding_key:
            return SpeechPipeline(self.dictionary, self.lang, options)
        p = SpeechPipeline.__new__(SpeechPipeline)
        p.dictionary, p.lang, p.options, p.recognizer = (
            self.dictionary, self.lang, options, self.recognizer,
        )  # fmt: skip
        return p

    @property
    def fingerprint(self) -> str:
        """What decides `hear`'s output besides the audio (the recognition cache key)."""
        return self.recognizer.fingerprint

    @cached_property
    def _text_matcher(self):
        # In free mode the text is not a phrase: its match must be close enough on its own.
        t = 0.5 if self.options.mode == "free" else 0.0
        return make_matcher(self.options.matcher, self.dictionary, self.lang, t)

    @cached_property
    def _phone_matcher(self) -> PhonemeMatcher:
        return PhonemeMatcher(self.dictionary, self.lang, 0.0)

    def check(self, samples: np.ndarray) -> np.ndarray:
        """int16 samples of an utterance; UserError if it is longer than `max_seconds`."""
        x = to_int16(np.asarray(samples))
        if x.ndim != 1:
            raise UserError(f"audio must be mono samples (got an array of shape {x.shape})")
        if len(x) > self.options.max_seconds * SAMPLE_RATE:
            raise UserError(
                f"utterance is {len(x) / SAMPLE_RATE:.1f} s long; at most "
                f"{self.options.max_seconds:g} s are accepted"
            )
        return x

    def hear(self, samples: np.ndarray, kind: str | None = None) -> Hypothesis:
        """Decode (the expensive part, cached by the voice channel). Nothing is decoded from
        audio quieter than QUIET_DBFS: an empty hypothesis with 0 frames."""
        return self.hear_many([samples], [kind])[0]

    def hear_many(
        self,
        clips: list[np.ndarray],
        kinds: list[str | None],
        judged: list[frozenset[str | None]] | None = None,
    ) -> list[Hypothesis]:
        """`hear` of many clips (Whisper decodes them in batches; same results as one by
        one). `judged[i]`: the kinds (None: no kind) clip i will be judged as, for which a
        refused copy is decoded again without the prompt (default: `kinds[i]` alone)."""
        xs = [self.check(c) for c in clips]
        judged = judged if judged is not None else [frozenset([k]) for k in kinds]
        out: list[Hypothesis | None] = [None] * len(xs)
        loud = []
        for i, x in enumerate(xs):
            if loudest_dbfs(x) < QUIET_DBFS:
                out[i] = Hypothesis("", (), self.recognizer.text_lang)
            else:
                loud.append(i)
        if self.options.resolved == "whisper":
            kinds_of = [_checked_names(judged[i]) for i in loud]
            got = self._decode_whisper([xs[i] for i in loud], kinds_of)
            if self._unprompted_route or self._second_look:
                got = [replace(h, checked=tuple(sorted(kinds_of[j]))) for j, h in enumerate(got)]
            for i, h in zip(loud, got, strict=True):
                out[i] = h
        else:
            for i in loud:
                out[i] = self.recognizer.decode(xs[i], kinds[i])
        return [h for h in out if h is not None]

    def _decode_whisper(self, xs: list[np.ndarray], kinds_of: list[set[str]]) -> list[Hypothesis]:
        """Whisper's hypotheses of int16 clips `xs` to be judged as `kinds_of[j]`: a copy it
        refuses decoded again without the prompt in the same pass, and the clips it is unsure
        of heard again slowed (`_unsure`, `Hypothesis.slowed`; that hearing with the same
        route, and where it is unsure too, the next look's: `whisper.SLOW`)."""
        got = self._decode_whisper_once(xs, kinds_of)
        rows = [j for j, h in enumerate(got) if self._second_look and self._unsure(h, kinds_of[j])]
        if rows:
            slow = self._heard_slowed([xs[j] for j in rows], [kinds_of[j] for j in rows], 0)
            for j, h in zip(rows, slow, strict=True):
                got[j] = replace(got[j], slowed=h)
        return got

    def _heard_slowed(self, xs: list[np.ndarray], kinds_of: list[set[str]], look: int):
        """The hearings of clips `xs` at look `look` (`whisper.slowed`), each with the
        hearing of the next look where it is itself unsure, as `Hypothesis.slowed`."""
        from dronecoach.speech.whisper import SLOW, slowed

        got = self._decode_whisper_once([slowed(x, self.lang, look) for x in xs], kinds_of)
        got = [replace(h, checked=tuple(sorted(k))) for h, k in zip(got, kinds_of, strict=True)]
        if look + 1 < len(SLOW[self.lang]):
            rows = [j for j, h in enumerate(got) if self._unsure(h, kinds_of[j])]
            if rows:
                nxt = self._heard_slowed([xs[j] for j in rows], [kinds_of[j] for j in rows],
                                         look + 1)  # fmt: skip
                for j, h in zip(rows, nxt, strict=True):
                    got[j] = replace(got[j], slowed=h)
        return got

    def _decode_whisper_once(self, xs: list[np.ndarray], kinds_of: list[set[str]]):
        """`_decode_whisper` without the second look."""
        again = None
        if self._unprompted_route:
            again = lambda j, h: self._refused_as_copy(h, kinds_of[j])  # noqa: E731
        return self.recognizer.decode_many(xs, self.shortlist, again)

    @cached_property
    def _second_look(self) -> bool:
        """Whether clips Whisper is unsure of are heard again slowed (languages in
        `whisper.SLOW`, with the rescoring: the `auto` route)."""
        from dronecoach.speech.whisper import SLOW

        return self.lang in SLOW and bool(getattr(self.recognizer, "rescore", False))

    def _unsure(self, h: Hypothesis, kinds: set[str]) -> bool:
        """Whether the first hearing `h`, judged as one of `kinds` at threshold 0, delivers no
        command or one below `whisper.SLOW_BELOW`: the clips the second look hears again."""
        from dronecoach.speech.whisper import SLOW_BELOW

        judge = self._at_threshold_zero
        for k in kinds:
            u = judge._judge_free(h, None if k == ANY else k)
            if u.command is None or u.confidence < SLOW_BELOW:
                return True
        return False

    def judge(self, hyp: Hypothesis, kind: str | None = None) -> Understanding:
        """Match and score a decoded utterance (cheap: re-run whenever options change)."""
        if kind is not None and kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS} or None")
        if self.options.resolved == "whisper":
            if hyp.slowed is not None and self._second_look:
                return self._judge_second_look(hyp, kind)
            return self._judge_free(hyp, kind)
        phones = " ".join(hyp.phones)
        if not hyp.text:
            why = "too quiet: no sound to decode" if hyp.frames == 0 else "no speech heard"
            return Understanding(hyp.text, phones, None, None, None, None, 0.0, why)
        m, x = self.evidence(hyp, kind)
        if m.phrase is None:
            return Understanding(hyp.text, phones, None, None, None, None, 0.0, "no words heard")
        if len(hyp.phones) < MIN_PHONES:
            return Understanding(
                hyp.text, phones, m.phrase, None, None, None, 0.0,
                f"no speech sounds: the phone loop heard {len(hyp.phones)} phone(s)",
            )  # fmt: skip
        d_phrase = float(x[conf.FEATURES.index("phone_distance")])
        c = conf.confidence(x, self.lang)
        if self.options.mode == "free":
            c *= m.confidence
        if m.command is None:
            return Understanding(
                hyp.text, phones, m.phrase, None, None, d_phrase, c,
                f"words far from every phrase (text match {m.confidence:.2f} < 0.5)",
            )  # fmt: skip
        if c < self.options.threshold:
            return Understanding(
                hyp.text, phones, m.phrase, None, None, d_phrase, c,
                f"low confidence {c:.2f} < threshold {self.options.threshold:g}",
            )  # fmt: skip
        return Understanding(
            hyp.text, phones, m.phrase, m.command, kind_of(m.command), d_phrase, c, None
        )

    def _judge_second_look(self, hyp: Hypothesis, kind: str | None) -> Understanding:
        """A clip heard more than once: the first hearing where it delivers a command at
        SLOW_BELOW or more, else the surest slowed hearing (the second look, and those after
        it) where that delivers a command more surely than the first, else the first (its
        reason followed by each slowed hearing's). The choice is made on all judged at
        threshold 0, and a free judgement at a threshold is the one at 0 thresholded, so the
        judgement at any threshold is this one thresholded."""
        from dronecoach.speech.whisper import SLOW_BELOW, SLOW_FLOOR

        zero = self._at_threshold_zero
        first = zero._judge_free(hyp, kind)
        if first.command is not None and first.confidence >= SLOW_BELOW:
            return self._judge_free(hyp, kind)
        looks, h = [], hyp.slowed
        while h is not None:
            looks.append(h)
            h = h.slowed
        best, bar = None, first.confidence if first.command is not None else -1.0
        for h in looks:
            u = zero._judge_free(h, kind)
            surer = u.command is not None and u.confidence > bar
            if surer and u.confidence >= SLOW_FLOOR.get(self.lang, 0.0):
                best, bar = h, u.confidence
        if best is not None:
            return replace(self._judge_free(best, kind), slowed=True)
        u = self._judge_free(hyp, kind)
        if u.command is None:
            whys = []
            for h in looks:
                s = self._judge_free(h, kind)
                whys.append(s.reason or f"heard {s.text!r}, confidence {s.confidence:.2f}")
            u = replace(u, reason=f"{u.reason}; slowed: " + "; slowed more: ".join(whys))
        return u

    @cached_property
    def _free_matcher(self) -> PhonemeMatcher:
        return PhonemeMatcher(self.dictionary, self.lang, 0.0)

    def _judge_free(
        self, hyp: Hypothesis, kind: str | None, fallback: bool = True
    ) -> Understanding:
        """The paper's route for a free recogniser: its words -> phonemes -> Levenshtein to
        every phrase -> the closest command, accepted if the confidence (the recogniser's
        evidence with the phoneme distance, `confidence.free_confidence`) reaches the
        threshold."""
        voice = self.dictionary.voices[self.lang]
        phones = " ".join(phonemes.arpabet(normalize_text(hyp.text), voice)) if hyp.text else ""
        if not normalize_text(hyp.text):
            why = "too quiet: no sound to decode" if hyp.frames == 0 else "no speech heard"
            return Understanding(hyp.text, phones, None, None, None, None, 0.0, why)
        m, x = self.free_evidence(hyp, kind)
        if m.phrase is None:
            return Understanding(hyp.text, phones, None, None, None, None, 0.0, "no words heard")
        d = float(x[conf.FREE_FEATURES.index("phone_distance")])
        c = conf.free_confidence(x, self.lang)
        phrase, command, how = m.phrase, m.command, ""
        if (
            hyp.rescored
            and c < conf.LR_BELOW.get(self.lang, 0.5)
            and getattr(self.recognizer, "rescore", False)
        ):
            got = self.rescored_evidence(hyp, kind)
            if got is not None and self.coverage(hyp, got[0][0]) < conf.LR_COVER.get(self.lang, 0):
                got = None  # the free words hold too little of the rescored phrase
            if got is not None:
                (p_lr, cmd_lr), xr = got
                c_lr = conf.lr_confidence(xr, self.lang)
                if c_lr > c:  # the constrained score is surer than the free route
                    phrase, command, c = p_lr, cmd_lr, c_lr
                    d = float(xr[conf.LR_FEATURES.index("phone_distance")])
                    how = f", rescored: log-likelihood ratio {xr[0] * conf.LR_SCALE:.1f}"
        if c < self.options.threshold:
            return Understanding(
                hyp.text, phones, phrase, None, None, d, c,
                f"low confidence {c:.2f} < threshold {self.options.threshold:g} "
                f"(heard {hyp.text!r}, phoneme distance {d:.2f} to {phrase!r}{how})",
            )  # fmt: skip
        if not how and getattr(self.recognizer, "rescore", False) and self.recognizer.check_size:
            phrase, command, why = self.second_check(hyp, kind, phrase, command)
            if why:
                refused = Understanding(hyp.text, phones, phrase, None, None, d, c, why)
                if fallback and hyp.unprompted is not None and why.endswith(COPIED):
                    return self._unprompted_judgement(hyp, kind, phones, refused)
                return refused
            d = next((dd for dd, _, q in self._beam_distances(hyp) if q == phrase), d)
        return Understanding(hyp.text, phones, phrase, command, kind_of(command), d, c, None)

    def complete(
        self,
        clips: list[np.ndarray],
        hyps: list[Hypothesis],
        judged: list[frozenset[str | None]],
        look: int = -1,
    ) -> list[Hypothesis]:
        """Cached hypotheses of these clips made ready to be judged as `judged[i]`: a clip
        whose re-decodes had not looked at one of those kinds gets them now (where it refuses
        a copy, its decoding without the prompt; where it is unsure, the second look, itself
        completed so), as `hear_many` would have. Unchanged where nothing is missing (a
        hypothesis that records no checked kinds is complete). `look`: which hearing of the
        clips `hyps` are (-1: the first; k: the k-th slowed look, `whisper.slowed`)."""
        if not (self._unprompted_route or self._second_look):
            return hyps
        from dronecoach.speech.whisper import SLOW, slowed

        out, todo = list(hyps), {}
        for j, h in enumerate(hyps):
            if h.checked is None:
                continue  # recorded before kinds were: every kind was looked at
            missing = _checked_names(judged[j]) - set(h.checked)
            if missing:
                todo[j] = missing
                out[j] = replace(h, checked=tuple(sorted({*h.checked, *missing})))
        need = [
            j for j in todo if self._unprompted_route and self._refused_as_copy(out[j], todo[j])
        ]
        if need:  # (a slowed clip may be longer than an utterance may be: not checked)
            xs = [self.check(clips[j]) for j in need]
            if look >= 0:
                xs = [slowed(x, self.lang, look) for x in xs]
            for j, h in zip(need, self._unprompted_recognizer.decode_many(xs), strict=True):
                out[j] = replace(out[j], unprompted=(h.text, h.nbest, h.logprob, h.no_speech))
        if not self._second_look or look + 1 >= len(SLOW[self.lang]):
            return out
        fresh = [j for j in todo if out[j].slowed is None and self._unsure(out[j], todo[j])]
        again = [j for j in todo if out[j].slowed is not None]
        if fresh:
            got = self._heard_slowed([self.check(clips[j]) for j in fresh],
                                     [set(out[j].checked) for j in fresh], look + 1)  # fmt: skip
            for j, h in zip(fresh, got, strict=True):
                out[j] = replace(out[j], slowed=h)
        if again:
            got = self.complete([clips[j] for j in again], [out[j].slowed for j in again],
                                [judged[j] for j in again], look + 1)  # fmt: skip
            for j, h in zip(again, got, strict=True):
                out[j] = replace(out[j], slowed=h)
        return out

    @cached_property
    def _unprompted_route(self) -> bool:
        """Whether a refused copy is decoded again without the prompt (languages in
        `whisper.UNPROMPTED`, with the rescoring and its second check)."""
        from dronecoach.speech.whisper import UNPROMPTED

        rec = self.recognizer
        return self.lang in UNPROMPTED and bool(getattr(rec, "rescore", False) and rec.check_size)

    def _refused_as_copy(self, h: Hypothesis, kinds: set[str]) -> bool:
        """Whether a judgement of `h` as one of `kinds`, at threshold 0 (so at any
        threshold), is the second check's refusal of a copy, with no unprompted decoding yet.
        Only the kinds a clip is judged as: as the other kind most clips look copied at
        threshold 0 (67 of 117 Spanish tuning clips, against 9 as their own kind or none)."""
        judge = self._at_threshold_zero
        return h.unprompted is None and any(
            judge._judge_free(h, None if k == ANY else k, fallback=False).reason_is_copy
            for k in kinds
        )

    @cached_property
    def _at_threshold_zero(self) -> SpeechPipeline:
        return self.with_options(replace(self.options, threshold=0.0))

    @cached_property
    def _unprompted_recognizer(self):
        from dronecoach.speech.whisper import WhisperRecognizer

        rec = self.recognizer
        return WhisperRecognizer(self.dictionary, self.lang, None, rec.window, rescore=False)

    def _unprompted_judgement(self, hyp, kind, phones, refused: Understanding) -> Understanding:
        """Where the check refused a copy: the unprompted decoding's closest phrase if it is
        within `confidence.UNPROMPTED_FAR` and its free confidence reaches the threshold, else
        the refusal (with what the unprompted decoding heard). Its confidence is the lower of
        the two decodings' (both must be sure), so a judgement at threshold 0 thresholded
        later is the judgement at that threshold."""
        text, nbest, logprob, no_speech = hyp.unprompted
        bare = Hypothesis(text, nbest, hyp.text_lang, logprob=logprob, no_speech=no_speech)
        if not normalize_text(text):
            return refused
        m, x = self.free_evidence(bare, kind)
        if m.phrase is None:
            return refused
        d = float(x[conf.FREE_FEATURES.index("phone_distance")])
        c = min(refused.confidence, conf.free_confidence(x, self.lang))
        if d <= conf.UNPROMPTED_FAR.get(self.lang, -1.0) and c >= self.options.threshold:
            return Understanding(hyp.text, phones, m.phrase, m.command, kind_of(m.command), d, c,
                                 None)  # fmt: skip
        return replace(
            refused,
            reason=f"{refused.reason}; without the prompt it heard {text!r} (phoneme distance "
            f"{d:.2f} to {m.phrase!r}, confidence {c:.2f})",
        )

    def second_check(self, hyp: Hypothesis, kind: str | None, phrase: str, command: str):
        """(phrase, command, reason) of a sure free decoding after its prompt-free scores
        (its phrase and the kind's phrases closest to the beams, `shortlist`): refused
        (reason set) where the decoded phrase's log-likelihood ratio against silence is below
        `confidence.CHECK_SILENCE` (noise or a click heard as a phrase of the prompt), and
        replaced by the best-scoring phrase of another command where that scores more than
        `confidence.CHECK_MARGIN` above it (the prompt's phrase copied for a similar one:
        "perfecto" for "correcto"). Unchanged where the decoded phrase was not scored."""
        lrs = self._rescored_of(hyp, kind)
        if phrase not in lrs:
            return phrase, command, None
        lr = lrs[phrase]
        floor = conf.CHECK_SILENCE.get(self.lang, -np.inf)
        if lr < floor:
            return phrase, None, (
                f"heard {hyp.text!r}, but without the prompt the audio adds {lr:.1f} to "
                f"{phrase!r} over silence (< {floor:g}): {COPIED}"
            )  # fmt: skip
        rivals = [(v, p) for p, v in lrs.items() if self._command_of[p] != command]
        if rivals and max(rivals)[0] - lr > conf.CHECK_MARGIN.get(self.lang, np.inf):
            p = max(rivals)[1]
            return p, self._command_of[p], None
        return phrase, command, None

    def _rescored_of(self, hyp: Hypothesis, kind: str | None) -> dict[str, float]:
        """The log-likelihood ratio of each rescored phrase of `kind` (None: any), in the
        order they were rescored."""
        return {
            p: lr
            for p, lr in hyp.rescored
            if p in self._command_of and (kind is None or kind_of(self._command_of[p]) == kind)
        }

    @cached_property
    def _command_of(self) -> dict[str, str]:
        return {p: c for c, p in self.dictionary.entries(self.lang)}

    def _beam_distances(self, hyp: Hypothesis) -> list[tuple[float, str, str]]:
        """(normalised phoneme distance from the closest beam, command, phrase) of every
        phrase of the language."""
        pm = self._free_matcher
        texts = [t for t in (hyp.text, *hyp.nbest) if normalize_text(t)]
        heard = [pm.encode_hypothesis(t, self.lang) for t in texts]
        codes, entries = pm.choices(None)
        return [
            (min(Levenshtein.distance(h, code) / max(1, len(code)) for h in heard), cmd, p)
            for code, (cmd, p) in zip(codes, entries, strict=True)
        ] if heard else []  # fmt: skip

    def coverage(self, hyp: Hypothesis, phrase: str) -> float:
        """Share of `phrase`'s words each within `confidence.COVER_WORD_FAR` (normalised
        phoneme distance) of some word of some beam: how much of the phrase the free
        recogniser heard (1 = every word)."""
        pm = self._free_matcher
        heard = {
            pm.encode_hypothesis(w, self.lang)
            for t in (hyp.text, *hyp.nbest)
            for w in normalize_text(t).split()
        } - {""}
        words = [pm.encode_hypothesis(w, self.lang) for w in normalize_text(phrase).split()]
        words = [w for w in words if w]
        if not words or not heard:
            return 0.0
        near = [
            min(Levenshtein.distance(w, h) / max(1, len(w)) for h in heard) <= conf.COVER_WORD_FAR
            for w in words
        ]
        return sum(near) / len(words)

    def shortlist(self, hyp: Hypothesis) -> list[str]:
        """The phrases to rescore for a decoded clip (Whisper with rescoring): per kind whose
        free confidence is below the recogniser's `gate` and whose closest phrase is within
        the recogniser's distance limit, that many phrases closest to any beam
        (`WhisperRecognizer.shortlist_size`); per kind at or above the gate, its decoded
        phrase and the phrases closest to any beam, `WhisperRecognizer.check_size` in all
        (the second check)."""
        if not normalize_text(hyp.text):
            return []
        per_kind, far = self.recognizer.shortlist_size
        dists = self._beam_distances(hyp)
        out: list[str] = []
        check = self.recognizer.check_size
        for kind in KINDS:
            m, x = self.free_evidence(hyp, kind)
            if x is None:
                continue
            mine = sorted((dd, p) for dd, cmd, p in dists if kind_of(cmd) == kind)
            if conf.free_confidence(x, self.lang) >= self.recognizer.gate:
                if check:  # the second check of a sure kind: its phrase and closest rivals
                    out += [m.phrase, *[p for _, p in mine if p != m.phrase][: check - 1]]
            elif mine and mine[0][0] <= far:
                out += [p for _, p in mine[:per_kind]]
        return out

    def rescored_evidence(self, hyp: Hypothesis, kind: str | None = None):
        """((phrase, command) with the best log-likelihood ratio among the rescored phrases
        of `kind`, `confidence.lr_features`), or None when none was rescored."""
        cands = [(lr, p, self._command_of[p]) for p, lr in self._rescored_of(hyp, kind).items()]
        if not cands:
            return None
        lr, p, cmd = max(cands)
        others = [v for v, _, c in cands if c != cmd]
        dist = {q: dd for dd, _, q in self._beam_distances(hyp)}
        x = conf.lr_features(lr, (lr - max(others)) if others else None, dist.get(p, 1.5))
        return (p, cmd), x

    def free_evidence(self, hyp: Hypothesis, kind: str | None = None):
        """(phoneme match of the closest beam, free-recogniser feature vector) of a non-empty
        hypothesis: normalised phoneme distance, margin to the closest phrase of another
        command, n-best agreement, log-probability and no-speech probability
        (`confidence.FREE_FEATURES`)."""
        pm = self._free_matcher
        texts = [t for t in (hyp.text, *hyp.nbest) if normalize_text(t)] or [hyp.text]
        matches = [pm.match(t, kind, self.lang) for t in texts]
        # n-best: the beam closest to a phrase (ties: the better beam) gives the command;
        # agreement = share of the beams whose closest command is the same.
        dist = [
            x.distance / max(1, len(pm.phrase_code(x.phrase))) if x.phrase else 9.0 for x in matches
        ]
        i = min(range(len(matches)), key=lambda j: (round(dist[j], 6), j))
        m, text = matches[i], texts[i]
        if m.phrase is None:
            return m, None
        heard = pm.encode_hypothesis(text, self.lang)
        others = [
            Levenshtein.distance(heard, c) / max(1, len(c))
            for c, (cmd, _) in zip(*pm.choices(kind), strict=True)
            if cmd != m.command
        ]
        margin = (min(others) if others else 1.0) - dist[i]
        agree = sum(x.command == m.command for x in matches) / len(matches)
        x = conf.free_features(hyp.logprob, hyp.no_speech, dist[i], agree, margin)
        return m, x

    def evidence(self, hyp: Hypothesis, kind: str | None = None):
        """(text match, confidence feature vector or None) of a non-empty hypothesis."""
        m = self._text_matcher.match(hyp.text, kind, hyp.text_lang)
        if m.phrase is None:
            return m, None
        dists = self._phone_matcher.phone_distances(hyp.phones, kind)
        d_phrase = next(d for d, _, p in dists if p == m.phrase)
        heard = len(phonemes.arpabet_to_broad(list(hyp.phones)))
        x = conf.features(
            hyp.frames, hyp.path_ascore, hyp.path_score, hyp.loop_score, hyp.loop_frames,
            d_phrase, min(d for d, _, _ in dists),
            heard, len(self._phone_matcher.phrase_code(m.phrase)),
        )  # fmt: skip
        return m, x

    def understand(self, samples: np.ndarray, kind: str | None = None) -> Understanding:
        """One utterance (16 kHz mono, float in [-1, 1] or int16) -> its Understanding;
        `kind` restricts it to actions or evaluations. UserError if it is too long."""
        return self.judge(self.hear(samples, kind), kind)

    def understand_file(self, path, kind: str | None = None) -> Understanding:
        """A sound file through `understand` (UserError for a bad file, naming it)."""
        from pathlib import Path

        return self.understand(decode_audio(Path(path), self.options.max_seconds), kind)
