"""Whisper's domain-constrained rescoring (a likelihood ratio against silence): the judging
rule on hand-made hypotheses (no model), the cache key, and the real model on a few clips."""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronecoach.speech import confidence as conf
from dronecoach.speech import whisper as wh
from dronecoach.speech.dictionary import load_dictionary
from dronecoach.speech.pipeline import PipelineOptions, SpeechPipeline
from dronecoach.speech.recognizer import Hypothesis


@pytest.fixture(scope="module")
def d():
    return load_dictionary()


@pytest.fixture(scope="module")
def lr(d):
    return {lg: SpeechPipeline(d, lg, PipelineOptions(recognizer="whisper", rescore="lr"))
            for lg in ("en", "es")}  # fmt: skip


@pytest.fixture(scope="module")
def off(d):
    return SpeechPipeline(d, "es", PipelineOptions(recognizer="whisper", rescore="off"))


def misheard(rescored):
    """A Spanish "atrás" as Whisper base mis-hears it: the free route rejects it."""
    return Hypothesis("Gracias.", ("gracias,", "Las."), "es", frames=90, logprob=-1.4,
                      no_speech=0.5, rescored=tuple(rescored))  # fmt: skip


def test_a_misheard_command_with_a_clear_ratio_is_rescued_and_says_so(lr, off):
    h = misheard([("atrás", 12.0), ("hacia atrás", 1.0), ("gracias", -8.0)])
    free = off.judge(h, "action")
    assert free.command is None  # the free route alone rejects it
    u = lr["es"].judge(h, "action")
    assert u.command == "back" and u.phrase == "atrás" and u.confidence >= 0.5, u
    # judged with rescoring off, the stored ratios are ignored
    assert off.judge(h, "action") == free


def test_a_weak_ratio_leaves_the_rejection_standing(lr):
    h = misheard([("atrás", 0.5), ("ve atrás", 0.2), ("alto", 0.4)])
    u = lr["es"].judge(h, "action")
    assert u.command is None and "confidence" in u.reason


def test_far_speech_is_not_rescored_in_english_and_stays_rejected(lr):
    h = Hypothesis("Where is my grandmother's kitchen?", (), "en", frames=200, logprob=-0.3,
                   no_speech=0.1)  # fmt: skip
    assert lr["en"].shortlist(h) == []  # far from every phrase: nothing to score
    assert lr["en"].judge(h, "action").command is None


def test_far_spanish_speech_is_scored_against_the_whole_shortlist_and_a_weak_ratio_fails(lr):
    """Spanish has no distance limit (whisper.TUNED_SHORTLIST): far speech is scored against
    its kind's closest phrases, and weak ratios leave it rejected."""
    h = Hypothesis("¿Dónde está la cocina de mi abuela?", (), "es", frames=200, logprob=-0.3,
                   no_speech=0.1)  # fmt: skip
    per_kind, far = lr["es"].recognizer.shortlist_size
    got = lr["es"].shortlist(h)
    assert far == float("inf") and 0 < len(got) <= 2 * per_kind
    weak = Hypothesis(h.text, (), "es", frames=200, logprob=-0.3, no_speech=0.1,
                      rescored=tuple((p, -3.0) for p in got))  # fmt: skip
    assert lr["es"].judge(weak, "action").command is None


def left_hand(rescored):
    """English near-domain speech ("the left hand") with a big ratio for a long phrase."""
    return Hypothesis("for left hand,", ("the left hand,", "left, hand,"), "en", frames=90,
                      logprob=-0.9, no_speech=0.3, rescored=tuple(rescored))  # fmt: skip


def test_one_shared_word_does_not_carry_a_long_phrase_in_english(lr, monkeypatch):
    h = left_hand([("rotate right", 9.0), ("very bad", 0.9), ("turn right", -4.6)])
    assert lr["en"].coverage(h, "rotate right") == 0.0  # no word of it was heard
    assert lr["en"].judge(h, "action").command is None
    monkeypatch.setitem(conf.LR_COVER, "en", 0.0)  # without the guard it was delivered
    assert lr["en"].judge(h, "action").command == "turn_right"


def test_a_rescue_whose_words_were_heard_passes_the_guard(lr):
    h = Hypothesis("Lime.", ("I'm.", "Lime"), "en", frames=60, logprob=-1.6, no_speech=0.6,
                   rescored=(("climb", 20.0), ("higher", -3.0)))  # fmt: skip
    assert lr["en"].coverage(h, "climb") == 1.0  # "lime" is one phoneme from "climb"
    u = lr["en"].judge(h, "action")
    assert u.command == "up" and "rescored" not in (u.reason or ""), u


@settings(max_examples=80, deadline=None)
@given(st.lists(st.sampled_from(["go", "left", "the", "hand", "up", "right", "turn", "gum"]),
                min_size=1, max_size=4),
       st.lists(st.sampled_from(["back", "rotate", "right", "for", "dog"]), max_size=3),
       st.sampled_from(["go up", "rotate right", "left", "turn left", "go backward"]))  # fmt: skip
def test_coverage_is_a_share_and_more_beams_never_lower_it(lr, words, extra, phrase):
    p = lr["en"]
    one = Hypothesis(" ".join(words), (), "en", frames=50)
    more = Hypothesis(" ".join(words), (" ".join(extra),) if extra else (), "en", frames=50)
    a, b = p.coverage(one, phrase), p.coverage(more, phrase)
    assert 0.0 <= a <= b <= 1.0
    assert p.coverage(Hypothesis(phrase, (), "en", frames=50), phrase) == 1.0


def test_only_the_kind_asked_for_is_considered(lr):
    h = misheard([("atrás", 12.0), ("muy bien", 15.0)])
    assert lr["es"].judge(h, "action").command == "back"
    u = lr["es"].judge(h, "evaluation")
    assert (u.command in (None, "well") and u.phrase in ("muy bien", None)) or u.command is None


def test_a_sure_free_decoding_is_left_alone(lr):
    h = Hypothesis("gira a la izquierda", ("gira a la izquierda,",) * 2, "es", frames=100,
                   logprob=-0.1, no_speech=0.05, rescored=(("ve a la derecha", 30.0),))  # fmt: skip
    u = lr["es"].judge(h, "action")
    assert u.command == "turn_left"


def test_the_shortlist_is_per_unsure_kind_and_short(lr):
    h = misheard([])
    got = lr["es"].shortlist(h)
    per_kind, _ = lr["es"].recognizer.shortlist_size
    assert 0 < len(got) <= 2 * per_kind and len(set(got)) == len(got)
    assert "atrás" in got or "hacia atrás" in got


def test_rescored_hypotheses_survive_the_cache_layout():
    h = misheard([("atrás", 12.25), ("ve atrás", -1.5)])
    assert Hypothesis.from_json(json.loads(json.dumps(h.to_json()))) == h
    for rescored in ((), (("atrás", 1.0),)):  # an unprompted decoding, with or without ratios
        u = dataclasses.replace(misheard(rescored), unprompted=("Atrás.", ("atrás",), -0.3, 0.1))
        assert Hypothesis.from_json(json.loads(json.dumps(u.to_json()))) == u
    old = Hypothesis("x", (), "en", frames=3)  # pocketsphinx's layout, no Whisper fields
    assert Hypothesis.from_json(json.loads(json.dumps(old.to_json()))) == old


def test_the_cache_key_names_the_rescoring_and_its_gate(d, monkeypatch):
    a = wh.WhisperRecognizer(d, "es", "phrases").fingerprint
    b = wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint
    assert a != b
    monkeypatch.setitem(conf.FREE_WEIGHTS, "es", (0.0,) * 6)  # the gate uses the weights
    assert wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint != b
    monkeypatch.setitem(conf.LR_BELOW, "es", 0.3)  # the gate follows the rule's LR_BELOW
    assert wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint != b
    b2 = wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint
    monkeypatch.setitem(conf.LR_COVER, "es", 0.5)  # a judging guard is part of the key
    c = wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint
    assert c != b2
    monkeypatch.setitem(wh.TUNED_SHORTLIST, "es", (3, 0.9))  # so is the shortlist
    assert wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint != c
    monkeypatch.setattr(wh, "RESCORE_BELOW", 0.3)
    assert wh.WhisperRecognizer(d, "es", "phrases").fingerprint == a  # off: unchanged


def test_every_rescoring_weight_has_its_sign():
    for w in conf.LR_WEIGHTS.values():
        assert all(s * v >= 0 for s, v in zip(conf.LR_SIGNS, w[:-1], strict=True))


@settings(max_examples=150, deadline=None)
@given(st.floats(-40, 40), st.floats(0, 30), st.one_of(st.none(), st.floats(-20, 20)),
       st.floats(0, 2), st.sampled_from(["en", "es"]))  # fmt: skip
def test_lr_confidence_is_monotone_in_the_ratio(r, up, margin, dist, lang):
    """A phrase the audio supports more (same margin and distance) never gets less."""
    lo = conf.lr_confidence(conf.lr_features(r, margin, dist), lang)
    hi = conf.lr_confidence(conf.lr_features(r + up, margin, dist), lang)
    assert hi >= lo - 1e-12 and 0.0 <= lo <= 1.0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["atrás", "alto", "muy bien", "nada", ""]),
                          st.floats(-50, 50)), max_size=6),
       st.sampled_from([None, "action", "evaluation"]))  # fmt: skip
def test_any_rescoring_gives_a_command_or_a_reason(lr, rescored, kind):
    u = lr["es"].judge(misheard(rescored), kind)
    assert 0.0 <= u.confidence <= 1.0 and (u.command is None) == (u.reason is not None)
    assert kind is None or u.command is None or u.kind == kind


needs_espeak = pytest.mark.skipif(
    subprocess.run(["which", "espeak-ng"], capture_output=True).returncode != 0,
    reason="the espeak-ng command line makes the clips",
)


@needs_espeak
def test_the_real_model_rescores_unsure_clips_batched_as_one_by_one(lr):
    """Whisper base itself: an unsure clip gets ratios for exactly its shortlist (the best
    for what was said where it is shortlisted); batched decoding gives the same ratios as
    one by one."""
    from dronecoach.speech.evaluation import stock_espeak

    p = lr["es"]
    xs = [stock_espeak("atrás", "es", 230), stock_espeak("sube", "es"), np.zeros(8000, np.int16)]
    batch = p.hear_many(xs, [None] * 3)
    assert batch == [p.hear(x) for x in xs]
    assert batch[2].rescored == ()  # silence is not decoded at all
    scored = [h for h in batch[:2] if h.rescored]
    assert scored, batch
    for h in scored:
        assert set(dict(h.rescored)) == set(p.shortlist(h))
        assert all(np.isfinite(v) for _, v in h.rescored)
    fast = dict(batch[0].rescored) if batch[0].rescored else {}
    if "atrás" in fast:  # what was said is more likely under the clip than under silence
        assert fast["atrás"] > 0 and fast["atrás"] == max(fast.values())
    u = p.judge(batch[0], "action")  # "Gracias." for a fast "atrás": rescued or not, said why
    assert u.command in (None, "back") and (u.command is None) == (u.reason is not None)


# The second check of sure decodings (seventh pass): Whisper copies phrases of its prompt.
def copied(rescored, text="perfecto,"):
    """A Spanish "correcto" that Whisper base, primed by the prompt, writes "perfecto": the
    free route is sure of it."""
    return Hypothesis(text, ("perfecto.", "perfecto"), "es", frames=60, logprob=-0.15,
                      no_speech=0.02, rescored=tuple(rescored))  # fmt: skip


def test_a_copied_phrase_the_audio_does_not_support_is_refused(lr, off, monkeypatch):
    h = copied([("perfecto", conf.CHECK_SILENCE["es"] - 3.0), ("correcto", -9.0)])
    u = lr["es"].judge(h, "evaluation")
    assert u.command is None and "copied from the prompt" in u.reason, u
    assert off.judge(h, "evaluation").command == "perfect"  # the free route alone: unchecked
    monkeypatch.setitem(wh.CHECK_PER_KIND, "es", 0)  # without the check it was delivered
    assert lr["es"].judge(h, "evaluation").command == "perfect"


def test_a_rival_the_audio_supports_more_replaces_the_copied_phrase(lr, monkeypatch):
    top = conf.CHECK_SILENCE["es"] + 1.0
    h = copied([("perfecto", top), ("correcto", top + conf.CHECK_MARGIN["es"] + 4.0),
                ("genial", top - 5.0)])  # fmt: skip
    u = lr["es"].judge(h, "evaluation")
    assert u.command == "well" and u.phrase == "correcto" and u.reason is None, u
    # a rival of the same command, or one within the margin, changes nothing
    h2 = copied([("perfecto", top), ("genial", top + 9.0),
                 ("correcto", top + conf.CHECK_MARGIN["es"] - 1e-3)])  # fmt: skip
    assert lr["es"].judge(h2, "evaluation").command == "perfect"
    monkeypatch.setitem(wh.CHECK_PER_KIND, "es", 0)
    assert lr["es"].judge(h, "evaluation").command == "perfect"


def test_a_refused_copy_heard_near_a_phrase_without_the_prompt_is_delivered(lr, monkeypatch):
    """Tenth pass: where the check refuses a copy, the clip's decoding without the prompt
    gives the command if its closest phrase is within UNPROMPTED_FAR and its free confidence
    reaches the threshold; otherwise the refusal stands and says what it heard."""
    base = copied([("perfecto", conf.CHECK_SILENCE["es"] - 3.0), ("correcto", -9.0)])
    near = dataclasses.replace(base, unprompted=("Correcto.", ("correcto",), -0.3, 0.05))
    u = lr["es"].judge(near, "evaluation")
    assert u.command == "well" and u.phrase == "correcto" and u.reason is None, u
    assert u.text == base.text  # the words heard first, as reported
    # both decodings sure: the lower confidence, so judging at 0 then thresholding agrees
    prompted = lr["es"].judge(base, "evaluation").confidence
    assert 0.5 <= u.confidence <= prompted
    far = dataclasses.replace(base, unprompted=("Me gusta el café.", (), -0.3, 0.05))
    u = lr["es"].judge(far, "evaluation")
    assert u.command is None and "copied from the prompt" in u.reason, u
    assert "without the prompt it heard 'Me gusta el café.'" in u.reason
    assert lr["es"].judge(base, "evaluation").reason_is_copy  # none decoded: refused
    strict = lr["es"].with_options(dataclasses.replace(lr["es"].options, threshold=0.9999))
    assert strict.judge(near, "evaluation").command is None
    monkeypatch.setitem(conf.UNPROMPTED_FAR, "es", -1.0)
    assert lr["es"].judge(near, "evaluation").command is None


@settings(max_examples=200, deadline=None)
@given(st.floats(-30, 30), st.floats(-3.0, -0.05), st.floats(0.0, 0.95),
       st.sampled_from(["Correcto.", "correcta", "Pentecto", "Me gusta el café.", "perfecto", ""]),
       st.floats(-2.0, -0.05), st.floats(0.0, 0.9), st.floats(0.0, 1.0))  # fmt: skip
def test_judging_at_zero_then_thresholding_is_judging_at_the_threshold(
    lr, lr0, plp, pns, text, lp, ns, t
):
    """With an unprompted decoding too, an understanding judged at threshold 0 and kept where
    its confidence reaches t is the one judged at t (the protocol's curves rely on it)."""
    h = dataclasses.replace(
        copied([("perfecto", lr0), ("correcto", -9.0)]), logprob=plp, no_speech=pns,
        unprompted=(text, (text,), lp, ns),
    )  # fmt: skip
    at = lr["es"].with_options(dataclasses.replace(lr["es"].options, threshold=t))
    zero = lr["es"].with_options(dataclasses.replace(lr["es"].options, threshold=0.0))
    u, z = at.judge(h, "evaluation"), zero.judge(h, "evaluation")
    kept = z.command is not None and z.confidence >= t
    assert (u.command is not None) == kept, (u, z)
    if kept:
        assert (u.command, u.phrase, u.confidence) == (z.command, z.phrase, z.confidence)


BARE = Hypothesis("Correcto.", ("correcto",), "es", logprob=-0.3, no_speech=0.05)


def mock_decoder(monkeypatch, prompted, asked, second_look=False):
    """WhisperRecognizer.decode_many mocked: `prompted(clip)` is the prompted decoding; a
    clip it is asked to decode `again` (in the same pass), or one a recogniser without the
    prompt decodes, is heard as BARE, and its first sample noted in `asked` (the clip's id).
    The second look is off unless `second_look` (these tests are the copy route's)."""
    words = (BARE.text, BARE.nbest, BARE.logprob, BARE.no_speech)
    if not second_look:
        monkeypatch.setattr(SpeechPipeline, "_second_look", property(lambda self: False))

    def decode_many(self, clips, shortlist=None, again=None):
        if self.prompt is None:
            asked.extend(int(c[0]) for c in clips)
            return [BARE for _ in clips]
        out = [prompted(c) for c in clips]
        for j, h in enumerate(out):
            if again is not None and again(j, h):
                asked.append(int(clips[j][0]))
                out[j] = dataclasses.replace(h, unprompted=words)
        return out

    monkeypatch.setattr(wh.WhisperRecognizer, "decode_many", decode_many)


def clip_with_id(v: int) -> np.ndarray:
    tone = (np.sin(np.arange(16000) / 5) * 8000).astype(np.int16)  # loud enough to decode
    return np.concatenate([[v], tone[1:]]).astype(np.int16)


def test_only_clips_refused_as_copies_are_decoded_again_without_the_prompt(lr, monkeypatch):
    """hear_many decodes again without the prompt exactly the clips the check refuses as
    copies, and keeps the words in Hypothesis.unprompted (decoders mocked)."""
    p = lr["es"]
    refused = copied([("perfecto", conf.CHECK_SILENCE["es"] - 3.0), ("correcto", -9.0)])
    sure = copied([("perfecto", conf.CHECK_SILENCE["es"] + 9.0)])
    asked = []
    mock_decoder(monkeypatch, lambda c: refused if c[0] == 1 else sure, asked)
    clips = [clip_with_id(v) for v in (2, 1, 2)]
    got = p.hear_many(clips, [None] * 3)
    assert asked == [1], asked
    assert got[1].unprompted == ("Correcto.", ("correcto",), -0.3, 0.05)
    assert got[0].unprompted is None and got[2].unprompted is None
    assert p.judge(got[1], "evaluation").command == "well"
    monkeypatch.setattr(wh, "UNPROMPTED", frozenset())
    asked.clear()
    off = SpeechPipeline(p.dictionary, "es", p.options)  # the route is read once a pipeline
    assert all(h.unprompted is None for h in off.hear_many(clips, [None] * 3)) and not asked


def test_a_copy_is_decoded_again_only_for_the_kinds_a_clip_is_judged_as(lr, monkeypatch):
    """A clip refused as a copy only when judged as an evaluation is not decoded again when
    it is judged as an action (most clips look copied as the other kind at threshold 0);
    `complete` adds what a later judgement as another kind needs, and a hypothesis cached
    before the kinds were recorded (every kind looked at) is left as it is."""
    p = lr["es"]
    refused = copied([("perfecto", conf.CHECK_SILENCE["es"] - 3.0), ("correcto", -9.0)])
    assert not p.with_options(dataclasses.replace(p.options, threshold=0.0)).judge(
        refused, "action").reason_is_copy  # fmt: skip
    asked = []
    mock_decoder(monkeypatch, lambda c: refused, asked)
    tone = clip_with_id(3)
    (h,) = p.hear_many([tone], ["action"])
    assert not asked and h.unprompted is None and h.checked == ("action",)
    assert Hypothesis.from_json(json.loads(json.dumps(h.to_json()))) == h  # the cache's form
    assert p.complete([tone], [h], [frozenset(["action"])])[0] is h  # nothing missing
    (g,) = p.complete([tone], [h], [frozenset(["evaluation", None])])
    assert asked == [3] and g.checked == ("action", "any", "evaluation")
    assert p.judge(g, "evaluation").command == "well"
    assert Hypothesis.from_json(json.loads(json.dumps(g.to_json()))) == g
    legacy = dataclasses.replace(h, checked=None)
    assert p.complete([tone], [legacy], [frozenset(["evaluation"])])[0] is legacy
    assert asked == [3]
    (k,) = p.hear_many([tone], ["evaluation"])  # heard as an evaluation: decoded again at once
    assert asked == [3, 3] and k.unprompted is not None


def test_the_harness_completes_a_cached_hypothesis_for_a_new_kind(lr, monkeypatch, tmp_path):
    """recognize_clips: a clip cached as heard as an action, asked for as an evaluation,
    gets its unprompted decoding then, and the cache keeps it (decoders mocked)."""
    from dronecoach.speech import harness
    from dronecoach.speech.corpus import Clip

    refused = copied([("perfecto", conf.CHECK_SILENCE["es"] - 3.0), ("correcto", -9.0)])
    asked = []
    mock_decoder(monkeypatch, lambda c: refused, asked)
    monkeypatch.setattr(harness, "pipeline_for", lambda d, lang, o: lr[lang])
    tone = clip_with_id(4)
    clip = Clip(Path("x.wav"), "es", "well", tone)
    d = lr["es"].dictionary
    (h,) = lr["es"].hear_many([tone], ["action"])  # as `hear` of an action writes it
    assert not asked and h.unprompted is None
    cache = harness.RecognitionCache(tmp_path, lr["es"].fingerprint)
    cache.put(f"{clip.digest}:free", h)
    cache.save()
    [(g, secs)] = harness.recognize_clips([clip], d, lr["es"].options, tmp_path,
                                          kinds=["evaluation"])  # fmt: skip
    assert asked == [4] and g.unprompted is not None and secs > 0
    assert g.checked == ("action", "any", "evaluation")
    [(k, secs)] = harness.recognize_clips([clip], d, lr["es"].options, tmp_path,
                                          kinds=["evaluation"])  # fmt: skip
    assert asked == [4] and k == g and secs == 0.0  # from the cache, complete


def test_an_unscored_decoded_phrase_is_not_checked(lr):
    h = copied([("correcto", 30.0), ("muy bien", 25.0)])  # "perfecto" itself not scored
    assert lr["es"].judge(h, "evaluation").command == "perfect"


_ES_EVAL = ["perfecto", "excelente", "genial", "bien", "muy bien", "correcto", "mal", "fatal"]


@settings(max_examples=120, deadline=None)
@given(st.dictionaries(st.sampled_from(_ES_EVAL), st.floats(-30, 30), max_size=6),
       st.sampled_from(["perfecto,", "correcto.", "muy bien", "Me gusta el café."]),
       st.floats(-2.0, -0.05), st.floats(0.0, 0.9))  # fmt: skip
def test_the_check_only_refuses_or_takes_the_best_scored_rival(lr, lrs, text, lp, ns):
    """Whatever the prompt-free scores, the checked judgement is the unchecked one, a
    refusal with a reason, or the best-scored phrase of another command, more than the margin
    above the decoded phrase; it never accepts what the unchecked rule refused."""
    h = Hypothesis(text, (text,), "es", frames=60, logprob=lp, no_speech=ns,
                   rescored=tuple(lrs.items()))  # fmt: skip
    u = lr["es"].judge(h, "evaluation")
    saved = wh.CHECK_PER_KIND.pop("es")
    try:
        base = lr["es"].judge(h, "evaluation")
    finally:
        wh.CHECK_PER_KIND["es"] = saved
    assert (u.command is None) == (u.reason is not None)
    if base.command is None:
        assert u == base
    elif u.command is not None and u.command != base.command:
        cmd = lr["es"]._command_of
        assert lrs[u.phrase] == max(v for q, v in lrs.items() if cmd[q] != base.command)
        assert lrs[u.phrase] - lrs[base.phrase] > conf.CHECK_MARGIN["es"]
    elif u.command is None:
        assert lrs[base.phrase] < conf.CHECK_SILENCE["es"]


def test_a_sure_kind_is_shortlisted_for_the_check(lr):
    p = lr["es"]
    h = copied([])
    got = p.shortlist(h)
    evals = [q for q in got if q in _ES_EVAL or q in ("incorrecto", "bien hecho", "pésimo")]
    assert "perfecto" in got and len(evals) == p.recognizer.check_size, got


def test_the_cache_key_names_the_check(d, monkeypatch):
    a = wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint
    monkeypatch.setitem(conf.CHECK_SILENCE, "es", conf.CHECK_SILENCE["es"] + 0.5)
    b = wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint
    monkeypatch.setitem(conf.CHECK_MARGIN, "es", conf.CHECK_MARGIN["es"] + 0.5)
    c = wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint
    monkeypatch.setitem(wh.CHECK_PER_KIND, "es", wh.CHECK_PER_KIND["es"] + 1)
    e = wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint
    monkeypatch.setattr(wh, "UNPROMPTED", frozenset())
    f = wh.WhisperRecognizer(d, "es", "phrases", rescore=True).fingerprint
    assert len({a, b, c, e, f}) == 5


def test_the_real_model_refuses_noise_it_hears_as_a_phrase_of_its_prompt(lr):
    """Whisper base itself on the tuning set's white noise, clicks and claps (English): the
    prompt makes it write "good job" (sure enough for the free route); scored without the
    prompt the audio adds little to that over silence, so the check refuses it."""
    from dronecoach.speech.evaluation import non_speech

    p = lr["en"]
    clips = [c for c in non_speech("en", 1000) if c.path.stem in
             ("white-noise-300", "clicks", "claps")]  # fmt: skip
    assert len(clips) == 3
    saved = wh.CHECK_PER_KIND.pop("en")
    try:
        unchecked = [p.judge(h, "evaluation") for h in p.hear_many([c.samples for c in clips],
                                                                   [None] * 3)]  # fmt: skip
    finally:
        wh.CHECK_PER_KIND["en"] = saved
    hyps = p.hear_many([c.samples for c in clips], [None] * 3)
    got = [p.judge(h, "evaluation") for h in hyps]
    assert all(u.command is None for u in got), got
    refused = [u for u, v in zip(got, unchecked, strict=True) if v.command is not None]
    assert refused, unchecked  # the free route delivered at least one of them
    assert all("copied from the prompt" in u.reason for u in refused), refused


@needs_espeak
def test_the_real_model_hears_the_same_whatever_the_rows_per_call(lr, monkeypatch):
    """Eighth pass: the encoder and `align` take ENCODE_ROWS / ALIGN_ROWS rows a call (so
    their memory is reused, not faulted in afresh each call). The transcriptions, n-best,
    log-probabilities and no-speech probabilities are bit for bit those of one call a batch;
    the ratios are not on oneDNN's AVX2 kernels (ninth pass: an align call's rows change its
    last bits), so ALIGN_ROWS is in the fingerprint, and a clip's ratios are the same batched
    or alone (its phrases get calls of their own)."""
    import dataclasses

    from dronecoach.speech.evaluation import stock_espeak

    p = lr["es"]
    said = [("atrás", 230), ("sube", 175), ("correcto", 175), ("muy bien", 120), ("baja", 230)]
    xs = [stock_espeak(w, "es", rate) for w, rate in said]
    heard = {}
    prints = set()
    for rows in ((8, 10**6), (2, 3), (1, 1)):
        monkeypatch.setattr(wh, "ENCODE_ROWS", rows[0])
        monkeypatch.setattr(wh, "ALIGN_ROWS", rows[1])
        p.recognizer._silence_scores.clear()
        p.recognizer.__dict__.pop("_silence_groups", None)
        heard[rows] = p.hear_many(xs, [None] * len(xs))
        alone = [p.hear_many([x], [None])[0] for x in xs]
        assert alone == heard[rows]  # batched = one by one, under each ALIGN_ROWS
        prints.add(wh.WhisperRecognizer(p.dictionary, "es", "phrases", rescore=True).fingerprint)
    free = {r: [dataclasses.replace(h, rescored=()) for h in hs] for r, hs in heard.items()}
    assert free[(2, 3)] == free[(8, 10**6)] == free[(1, 1)]
    assert len(prints) == 3
    assert sum(len(h.rescored) for h in heard[(1, 1)]) > 3  # several align calls a batch
