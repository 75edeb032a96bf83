"""Acoustic confidence of a decoded utterance: how sure the audio makes us of the phrase.

Computed from the audio evidence, not from the text (the grammar always outputs a domain
phrase, so a text distance is always 0 there). Features of one decoded clip:

- `path_ascore`: natural-log acoustic score of the best path per frame. pocketsphinx scores
  each frame relative to the best-scoring senone of that frame, so this is already a
  likelihood ratio against an unconstrained senone loop (0 = the path is the best possible).
- `path_vs_loop`: best path total score per frame - phone loop total score per frame (the
  loop hears a tighter cut of the same audio): the likelihood ratio of the grammar (or LM)
  path against the free phone loop, language weights included.
- `phone_distance`: normalised phoneme distance of the phone loop's hypothesis to the chosen
  phrase (the paper's Levenshtein matching, on a hypothesis the grammar did not force).
- `phone_margin`: that distance minus the distance to the closest phrase of any command
  (0 when the phone loop agrees with the grammar; > 0 when another phrase is closer).
- `length_mismatch`: |ln((phones heard + 1) / (phones of the phrase + 1))|, broad phonemes:
  a sentence decoded as a two-word command is much longer than the command.

confidence = logistic(w . features + b), with one weight vector per language fitted on the
tuning set only (`fit`; `benchmarks/bench_speech.py --fit` prints the values below). In free
mode the pipeline multiplies it by the text matcher's confidence (the text is not a phrase).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

FEATURES: tuple[str, ...] = (
    "path_ascore", "path_vs_loop", "phone_distance", "phone_margin", "length_mismatch",
)  # fmt: skip
MISSING_SCORE = -8.0  # per-frame log score where pocketsphinx's probability underflowed
# Fitted on the tuning sets only (project corpus seed 0 at 40 and 20 dB + the tuning rejection
# set; `speech.protocol.fit_weights`), see docs/voice.md. Each bias is then shifted by
# -logit(t), t = the threshold minimising false rejection + false acceptance on the tuning
# sets (en 0.60, es 0.63: `protocol.choose_threshold`), so that the default threshold 0.5
# is that tuned operating point in every language. Confidence is computed at judging time
# (re-run on every build), so a change here needs no decoding.
WEIGHTS: dict[str, tuple[float, ...]] = {
    "en": (1.7885, 1.3868, -3.8518, 0.6722, 0.2411, 10.2309 - 0.4055),
    "es": (1.7408, -0.315, -4.2273, -1.1697, -0.8649, 12.6561 - 0.5322),
}
DEFAULT_WEIGHTS = WEIGHTS["en"]


def features(
    frames: int,
    path_ascore: float | None,
    path_score: float | None,
    loop_score: float | None,
    loop_frames: int,
    phone_distance: float,
    best_phone_distance: float,
    heard_length: int,
    phrase_length: int,
) -> np.ndarray:
    """The feature vector (order of FEATURES) of one decoded clip."""
    n = max(1, frames)
    a = MISSING_SCORE if path_ascore is None else max(MISSING_SCORE, path_ascore / n)
    if path_score is None or loop_score is None:
        r = MISSING_SCORE
    else:
        r = path_score / n - loop_score / max(1, loop_frames)
        r = float(np.clip(r, MISSING_SCORE, -MISSING_SCORE))
    d = min(2.0, phone_distance)
    m = abs(math.log((heard_length + 1) / (phrase_length + 1)))
    return np.array([a, r, d, min(2.0, phone_distance - best_phone_distance), min(3.0, m)])


def confidence(x: np.ndarray, lang: str) -> float:
    """logistic(w . x + b) with the language's fitted weights."""
    w = WEIGHTS.get(lang, DEFAULT_WEIGHTS)
    z = float(np.dot(w[:-1], x) + w[-1])
    return 1.0 / (1.0 + math.exp(-max(-50.0, min(50.0, z))))


def fit(
    x: Sequence[np.ndarray],
    y: Sequence[bool],
    l2: float = 1e-2,
    signs: Sequence[int] | None = None,
) -> tuple[float, ...]:
    """Logistic regression (Newton steps, L2 on the weights, not the bias): the weights and
    bias separating accepted (y True: in-domain, correctly decoded) from rejected clips.
    `signs` (+1 / -1 / 0 = free, per feature) constrains each weight's sign: a weight that
    the fit would push across zero is held at 0 and the rest refitted (active set), so the
    confidence stays monotone in each feature whatever the tuning data."""
    a = np.column_stack([np.asarray(x, float), np.ones(len(x))])
    t = np.asarray(y, float)
    k = a.shape[1]
    s = np.zeros(k) if signs is None else np.array([*signs, 0], float)
    fixed = np.zeros(k, bool)
    reg = np.full(k, l2)
    reg[-1] = 0.0
    while True:
        w = np.zeros(k)
        free = ~fixed
        for _ in range(100):
            p = 1.0 / (1.0 + np.exp(-np.clip(a @ w, -50, 50)))
            grad = (a.T @ (p - t) + reg * w)[free]
            af = a[:, free]
            hess = (af * (p * (1 - p))[:, None]).T @ af + np.diag(reg[free] + 1e-9)
            step = np.linalg.solve(hess, grad)
            w[free] -= step
            if np.abs(step).max() < 1e-8:
                break
        bad = (s * w < 0) & free
        if not bad.any():
            return tuple(round(float(v), 4) + 0.0 for v in w)
        fixed[np.argmax(np.where(bad, -s * w, -np.inf))] = True


# A free neural recogniser (Whisper) on the paper's route: its own evidence with the phoneme
# distance of its words to the matched phrase. The rule is monotone by construction: each
# weight has a fixed sign (FREE_SIGNS, enforced by `fit(signs=...)`), so a hypothesis closer
# to its phrase, further from every other command, with more beams agreeing, a higher
# log-probability or a lower no-speech probability never gets a lower confidence. The first
# fit (issue 15, unconstrained, with a length feature) gave Spanish a negative log-prob
# weight and a no-speech weight of -9, so an exact "muy mal." got 0.16: Whisper's no-speech
# probability is 0.3-0.7 on short clips that are speech (the clip is padded to 10 s), and a
# free fit on ~150 clips of one voice family learned that accident.
FREE_FEATURES: tuple[str, ...] = (
    "phone_distance", "phone_margin", "nbest_agreement", "logprob", "no_speech",
)  # fmt: skip
FREE_SIGNS: tuple[int, ...] = (-1, 1, 1, 1, -1)
FREE_L2 = 1.0  # a few hundred tuning clips: shrink towards "the phoneme distance decides"
# Fitted on the tuning sets only (every 4th clip of the project corpus at 40 dB + the tuning
# rejection set; `benchmarks/bench_whisper.py --protocol`), see docs/voice.md; each bias is
# shifted like WEIGHTS' so that 0.5 is the operating point chosen on those sets (en 0.34,
# es 0.27), each with the language's tuned prompt and window (`whisper.TUNED_PROMPT`,
# `TUNED_WINDOW`: en 10 s, es 6 s).
FREE_WEIGHTS: dict[str, tuple[float, ...]] = {
    "en": (-3.8106, 1.2864, 0.0, 1.1521, -2.6818, 1.9822 + 0.6633),  # prompt "phrases"
    "es": (-3.9428, 1.5452, 0.4778, 1.1354, -1.0484, 1.6437 + 0.9946),  # "phrases", 6 s
}


def free_features(
    logprob: float | None,
    no_speech: float | None,
    phone_distance: float,
    agreement: float,
    margin: float,
) -> np.ndarray:
    """The feature vector (order of FREE_FEATURES) of one freely transcribed clip: distance
    capped at 1.5, margin (normalised distance to the closest phrase of another command minus
    `phone_distance`) clipped to [0, 1], log-probability floored at -5."""
    lp = -5.0 if logprob is None or not math.isfinite(logprob) else min(0.0, max(-5.0, logprob))
    ns = 1.0 if no_speech is None or not math.isfinite(no_speech) else float(no_speech)
    d = 1.5 if not math.isfinite(phone_distance) else min(1.5, max(0.0, phone_distance))
    mg = 0.0 if not math.isfinite(margin) else min(1.0, max(0.0, margin))
    ag = 0.0 if not math.isfinite(agreement) else min(1.0, max(0.0, agreement))
    return np.array([d, mg, ag, lp, min(1.0, max(0.0, ns))])


def free_confidence(x: np.ndarray, lang: str) -> float:
    """logistic(w . x + b) with the language's fitted free-recogniser weights."""
    w = FREE_WEIGHTS.get(lang, FREE_WEIGHTS["en"])
    z = float(np.dot(w[:-1], x) + w[-1])
    return 1.0 / (1.0 + math.exp(-max(-50.0, min(50.0, z))))


# Domain-constrained rescoring (Whisper with `rescore`, `whisper.py`): where the free route
# is unsure (its confidence below LR_BELOW), the best-scoring shortlisted phrase gets its own
# confidence from the constrained evidence, and is taken when that is the higher one. Its
# features: the log-likelihood ratio of the phrase against silence (/ LR_SCALE), its margin
# over the best phrase of another command (/ LR_SCALE; LR_NO_RIVAL when no other command was
# shortlisted) and the phoneme distance of the closest beam to the phrase. Monotone by
# construction, like FREE_WEIGHTS (signs LR_SIGNS), fitted on the tuning sets only.
LR_FEATURES: tuple[str, ...] = ("log_likelihood_ratio", "lr_margin", "phone_distance")
LR_SIGNS: tuple[int, ...] = (1, 1, -1)
LR_SCALE = 10.0
LR_NO_RIVAL = 1.0  # margin (scaled) when no phrase of another command was shortlisted
# Fitted on the tuning sets only: the project corpus at 40 and 20 dB, every 2nd clip (234 per
# language), and the tuning rejection set (45 clips, each as both kinds), decoded with the
# shipped FREE_WEIGHTS' gate; LR_BELOW (0.5 / 0.65 / 0.8) and the bias shift chosen there to
# minimise (in-domain clips not delivered right + false acceptance) of the combined rule
# (`benchmarks/bench_whisper.py --every 2 --snr 40 20 --rescore`, docs/voice.md).
# Refitted in the sixth pass on the same corpus clips + the tuning rejection set + the tuning
# near-domain set (`evaluation.near_domain_clips`), each language with its shortlist
# (`whisper.TUNED_SHORTLIST`) and English with its coverage guard (LR_COVER below):
# `benchmarks/bench_whisper.py --guards --every 2 --snr 40 20 --per-kind 6 --far 99
# --refit-guard 0.5:0.5 --shortlists 3:0.9 6:0.9 6:99 4:99`.
LR_BELOW: dict[str, float] = {"en": 0.5, "es": 0.5}  # free confidence under which it is used
LR_WEIGHTS: dict[str, tuple[float, ...]] = {
    "en": (1.9064, 1.1974, -0.0618, -3.3032 + 1.5),
    "es": (2.7348, 1.6999, 0.0, -3.3458 + 1.25),
}


def lr_features(lr: float, margin: float | None, phone_distance: float) -> np.ndarray:
    """The feature vector (order of LR_FEATURES): ratio and margin scaled by LR_SCALE and
    clipped to [-3, 3] and [0, 2], distance capped at 1.5."""
    r = 0.0 if not math.isfinite(lr) else min(3.0, max(-3.0, lr / LR_SCALE))
    mg = LR_NO_RIVAL if margin is None else margin / LR_SCALE
    mg = 0.0 if not math.isfinite(mg) else min(2.0, max(0.0, mg))
    d = 1.5 if not math.isfinite(phone_distance) else min(1.5, max(0.0, phone_distance))
    return np.array([r, mg, d])


def lr_confidence(x: np.ndarray, lang: str) -> float:
    """logistic(w . x + b) with the language's fitted rescoring weights."""
    w = LR_WEIGHTS.get(lang, LR_WEIGHTS["en"])
    z = float(np.dot(w[:-1], x) + w[-1])
    return 1.0 / (1.0 + math.exp(-max(-50.0, min(50.0, z))))


# Guards on taking a rescored phrase (sixth pass, issue 15): a summed ratio grows with the
# phrase's length, so audio that shares one word (or one sound) with a long phrase could carry
# it ("the left hand" -> "rotate right", "go to bed" -> "go backward" on the tuning near-domain
# set). The rescored phrase is taken only where the free hypothesis covers enough of it:
# at least LR_COVER of its words each within COVER_WORD_FAR (normalised phonemes) of a word of
# some beam. Chosen on the tuning sets only (`benchmarks/bench_whisper.py --guards`); a
# language without an entry has no guard.
# English: cost 19.6 against 19.1 without the guard (a wider shortlist, refitted): within one
# in-domain clip of the best, with false acceptance 8.5 against 11.0 % (near-domain 12.2
# against 17.6 %), so the guard is taken; Spanish: no guard (the guard cost 21.7 against 20.4).
LR_COVER: dict[str, float] = {"en": 0.5}
COVER_WORD_FAR = 0.5


# Second check of sure free decodings (seventh pass, issue 15; `whisper.CHECK_PER_KIND`
# phrases of the sure kind scored without the prompt): a decoded phrase is refused where its
# log-likelihood ratio against silence is below CHECK_SILENCE, or where a phrase of another
# command of the kind scores more than CHECK_MARGIN above it. Chosen on the tuning sets only
# (`benchmarks/bench_whisper.py --check --every 2 --snr 40 20`: corpus 40 + 20 dB every 2nd,
# tuning rejection + near-domain sets; cost = in-domain not right + false acceptance, ties to
# the lower floor and the wider margin); a language without an entry is not checked on it.
# English: floor 2.5 (2.5-3 tie), no margin (no margin changed anything): cost 19.6 -> 12.1
# (not right 11.1 -> 11.5 %, false acceptance 8.5 -> 0.6 %). Spanish: floor 1.5, margin 1
# (floor 1.5-2.5, margin 0-1 tie): cost 20.4 -> 12.5 (not right 10.7 -> 10.7 %, false
# acceptance 9.8 -> 1.8 %; without the margin 15.1).
CHECK_SILENCE: dict[str, float] = {"en": 2.5, "es": 1.5}
# Where the check refuses a copy, the clip decoded without the prompt (`whisper.UNPROMPTED`)
# gives the command if its closest phrase is at most this far (normalised phonemes) and its
# free confidence reaches the threshold. Chosen on the tuning sets only (tenth pass,
# docs/voice.md): of the Spanish tuning clips refused as copies, unprompted decodings within
# 0.34 named 7 of 17 in-domain clips right and none of 15 rejection decodes; the rejection
# decodes it would have accepted were 0.38-0.7 away.
UNPROMPTED_FAR: dict[str, float] = {"en": 0.34, "es": 0.34}
CHECK_MARGIN: dict[str, float] = {"es": 1.0}
