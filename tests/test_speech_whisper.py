"""Whisper on the paper's route, with the real model from the default install. Few clips on
purpose (each costs about half a second of CPU)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from dronecoach.speech import confidence as conf
from dronecoach.speech.dictionary import load_dictionary
from dronecoach.speech.evaluation import stock_espeak
from dronecoach.speech.harness import RecognitionCache, recognize_clips
from dronecoach.speech.pipeline import PipelineOptions, SpeechPipeline
from dronecoach.speech.recognizer import Hypothesis

pytestmark = pytest.mark.skipif(
    subprocess.run(["which", "espeak-ng"], capture_output=True).returncode != 0,
    reason="the espeak-ng command line makes the clips",
)


@pytest.fixture(scope="module")
def d():
    return load_dictionary()


@pytest.fixture(scope="module")
def pipelines(d):
    return {lg: SpeechPipeline(d, lg, PipelineOptions(recognizer="whisper")) for lg in ("en", "es")}


def test_the_obvious_clip_is_heard_in_both_languages(pipelines):
    """`espeak-ng -w x.wav "go back"`: 22 kHz, no padding (pocketsphinx heard nothing).
    Rates 150/200: not those of the reported "obvious" set (130/175/230)."""
    en = [stock_espeak("go back", "en-us", 150), stock_espeak("turn left", "en", 200)]
    es = [stock_espeak("izquierda", "es", 150), stock_espeak("muy mal", "es-419", 200)]
    got = [pipelines["en"].understand(x) for x in en]
    assert [u.command for u in got] == ["back", "turn_left"], got
    assert all(u.confidence >= 0.5 and u.reason is None for u in got)
    assert got[0].kind == "action" and got[0].distance is not None
    got = [pipelines["es"].understand(x) for x in es]
    assert [u.phrase for u in got] == ["izquierda", "muy mal"], got
    assert [u.command for u in got] == ["left", "very_bad"], got


def test_a_clip_cut_tight_is_heard_after_its_lead_in(d, monkeypatch):
    """espeak-ng's file starts with the word; Whisper hears it after LEAD_SECONDS of
    silence (twelfth pass). Rates 150/200, not the reported obvious set's. Without the
    lead-in these clips are heard worse (rejected here on the pinned path)."""
    from dronecoach.speech import whisper

    said = {"en": [("up", "en-us", 150, "up"), ("bad", "en", 200, "bad")],
            "es": [("abajo", "es-419", 200, "down")]}  # fmt: skip
    clips = {lg: [(stock_espeak(w, v, r), c) for w, v, r, c in xs] for lg, xs in said.items()}

    def heard(mode):
        monkeypatch.setattr(whisper, "LEAD_MODE", mode)
        return [
            SpeechPipeline(d, lg, PipelineOptions(recognizer="auto")).understand(x).command == c
            for lg, xs in clips.items()
            for x, c in xs
        ]

    assert heard("top-up") == [True, True, True]
    assert not all(heard("off"))


@settings(max_examples=80, deadline=None)
@given(
    st.integers(0, 9000),  # digital silence before the sound
    st.integers(0, 40000),  # the sound's length
    st.sampled_from(["top-up", "always", "off"]),
    st.sampled_from([np.int16, np.float32]),
    st.floats(1.0, 10.0),
)
def test_the_lead_in_only_adds_silence_before_the_clip_within_the_window(
    before, n, mode, dtype, window
):
    from dronecoach.speech import whisper

    rng = np.random.default_rng(n)
    sound = (rng.uniform(-1, 1, n) * (3000 if dtype == np.int16 else 0.1)).astype(dtype)
    x = np.concatenate([np.zeros(before, dtype), sound])
    assume(len(x) <= window * 16000)  # a longer clip is cut first: the next test
    old = whisper.LEAD_MODE
    whisper.LEAD_MODE = mode
    try:
        y = whisper.lead_in(x, window)
    finally:
        whisper.LEAD_MODE = old
    added = len(y) - len(x)
    assert y.dtype == x.dtype and added >= 0
    assert np.array_equal(y[added:], x) and not y[:added].any()
    assert len(y) <= max(len(x), int(window * 16000))
    want = int(whisper.LEAD_SECONDS * 16000)
    if mode == "off" or (mode == "top-up" and before >= want) or len(x) == int(window * 16000):
        assert added == 0  # a padded clip is heard exactly as before
    elif mode == "top-up" and n >= 160 and before % 160 == 0:
        # the sound starts on a frame: it is topped up to LEAD_SECONDS (or to the window)
        assert added == min(want - before, int(window * 16000) - len(x))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 150000), st.integers(1, 60), st.integers(0, 80000), st.floats(2.0, 10.0))
def test_a_long_clip_keeps_its_sound_within_the_window(before, frames, after, window):
    """A word after a long pause in a clip longer than the window: the quiet around it is cut
    to LEAD_SECONDS, so the whole sound is in the window (where it fits) and nothing else of
    the clip is lost."""
    from dronecoach.speech import whisper

    sound = (np.random.default_rng(frames).uniform(-1, 1, frames * 160) * 3000).astype(np.int16)
    sound[:160] = sound[-160:] = 3000  # loud first and last frames: the sound's exact edges
    x = np.concatenate([np.zeros(before, np.int16), sound, np.zeros(after, np.int16)])
    y = whisper.lead_in(x, window)
    size, lead = int(window * 16000), int(whisper.LEAD_SECONDS * 16000)
    at = int(np.argmax(y != 0))  # the sound's first sample (its first frame is loud)
    assert np.array_equal(y[at : at + len(sound)], sound)  # the sound whole, in one piece
    assert not y[:at].any() and not y[at + len(sound) :].any()  # only silence around it
    tail = len(y) - at - len(sound)
    if len(x) <= size:
        assert at >= min(before, lead) and len(y) <= max(len(x), size)
    else:  # cut to LEAD_SECONDS around the sound (to within the frame its edge is in)
        assert lead <= at < lead + 160 and min(after, lead) <= tail < min(after, lead) + 160
    if len(sound) + 2 * lead <= size:
        assert at + len(sound) <= size  # the sound is heard whole


def test_a_word_after_a_long_pause_is_heard_in_spanish(pipelines):
    """7 s of silence, then "derecha": Spanish's window is 6 s, so before the clip was cut to
    its sound the word fell outside what the encoder hears."""
    x = np.concatenate([np.zeros(7 * 16000, np.int16), stock_espeak("derecha", "es", 150)])
    u = pipelines["es"].understand(x)
    assert u.command == "right" and u.confidence >= 0.5, u


def test_out_of_domain_speech_is_rejected_with_a_reason(pipelines):
    u = pipelines["en"].understand(stock_espeak("where is the kitchen", "en-us"))
    assert u.command is None and "confidence" in u.reason and u.text


def test_batched_decoding_equals_one_by_one_and_is_cached(pipelines, d, tmp_path):
    from dronecoach.speech.corpus import Clip

    p = pipelines["es"]
    xs = [stock_espeak(w, "es") for w in ("bien", "atrás", "sube")]
    xs.append(np.zeros(8000, np.int16))  # silence: not decoded at all
    batch = p.hear_many(xs, [None] * 4)
    assert batch == [p.hear(x) for x in xs]
    assert batch[-1].text == "" and p.judge(batch[-1]).reason.startswith("too quiet")
    clips = [Clip(Path(f"{i}.wav"), "es", "well", x) for i, x in enumerate(xs)]
    opts = PipelineOptions(recognizer="whisper")
    first = recognize_clips(clips, d, opts, tmp_path)
    again = recognize_clips(clips, d, opts, tmp_path)
    assert [h for h, _ in again] == [h for h, _ in first] and all(s == 0.0 for _, s in again)
    # the cache is keyed by recogniser + model: pocketsphinx's file is another one
    fp = p.fingerprint
    assert RecognitionCache(tmp_path, fp).path.is_file()
    assert SpeechPipeline(d, "es").fingerprint != fp


def test_the_same_pass_unprompted_decoding_is_a_recogniser_without_the_prompt(d):
    """decode_many(again=...) decodes the clips it names once more without the prompt from
    the same encoder output: the hypotheses of a recogniser without the prompt decoding
    just those clips, to the bit (the encoder's rows do not depend on the batch)."""
    from dronecoach.speech.whisper import WhisperRecognizer

    rec = WhisperRecognizer(d, "es", "phrases", rescore=True)
    bare = WhisperRecognizer(d, "es", None, rec.window)
    xs = [stock_espeak(w, v) for w, v in (("bien", "es"), ("atrás", "es-419"), ("sube", "es"))]
    got = rec.decode_many(xs, None, again=lambda j, h: j != 1)
    want = bare.decode_many([xs[0], xs[2]])
    assert [g.unprompted for g in got] == [
        (w.text, w.nbest, w.logprob, w.no_speech) if w is not None else None
        for w in (want[0], None, want[1])
    ]
    plain = rec.decode_many(xs, None)
    assert [dataclasses.replace(g, unprompted=None) for g in got] == plain


def test_listen_cli_names_the_command_with_a_confidence(tmp_path):
    wav = tmp_path / "x.wav"
    subprocess.run(["espeak-ng", "-v", "es", "-s", "150", "-w", str(wav), "derecha"], check=True)
    out = subprocess.run(
        [sys.executable, "-m", "dronecoach", "listen", "--recognizer", "whisper", "--lang", "es",
         "--json", str(wav)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    row = json.loads(out.stdout)
    assert row["command"] == "right" and row["confidence"] >= 0.5 and row["text"]


@settings(max_examples=60, deadline=None)
@given(
    st.text(max_size=40),
    st.one_of(st.none(), st.floats(allow_nan=False, allow_infinity=True)),
    st.one_of(st.none(), st.floats(0, 1)),
    st.lists(st.text(max_size=20), max_size=3),
)
def test_judging_any_hypothesis_gives_a_command_or_a_reason(
    pipelines, text, logprob, no_speech, nbest
):
    p = pipelines["en"]
    h = Hypothesis(text, tuple(nbest), "en", frames=100, logprob=logprob, no_speech=no_speech)
    u = p.judge(h)
    assert 0.0 <= u.confidence <= 1.0
    assert (u.command is None) == (u.reason is not None)
    assert Hypothesis.from_json(json.loads(json.dumps(h.to_json()))) == h


def test_free_features_are_bounded():
    x = conf.free_features(float("nan"), None, 9.0, float("nan"), -3.0)
    assert np.isfinite(x).all() and x[0] == 1.5 and x[1] == 0.0 and x[4] == 1.0


@pytest.mark.parametrize("lang,text", [("es", "muy mal."), ("es", "mal."), ("en", "Go back!")])
def test_an_exact_phoneme_match_is_accepted_with_high_confidence(pipelines, lang, text):
    """The first fit gave an exact "muy mal." 0.16 (its no-speech weight was -9): with the
    no-speech probability Whisper gives short speech clips (0.1-0.5) an exact match of a
    phrase with agreeing beams must still be delivered."""
    h = Hypothesis(text, (text, text), lang, frames=100, logprob=-1.0, no_speech=0.4)
    u = pipelines[lang].judge(h)
    assert u.distance == 0.0 and u.command is not None and u.confidence >= 0.7, u


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from(["en", "es"]),
    st.floats(0, 2), st.floats(0, 2), st.floats(-1, 2), st.floats(0, 1),
    st.floats(-6, 0), st.floats(0, 1),
)  # fmt: skip
def test_free_confidence_is_monotone_in_the_phoneme_distance(lang, d1, d2, margin, ag, lp, ns):
    """A better-matching hypothesis (smaller distance, same other evidence; its margin to
    the other commands grows by as much) never gets a lower confidence."""
    lo, hi = sorted((d1, d2))
    near = conf.free_confidence(conf.free_features(lp, ns, lo, ag, margin + (hi - lo)), lang)
    far = conf.free_confidence(conf.free_features(lp, ns, hi, ag, margin), lang)
    assert near >= far - 1e-12


def test_every_fitted_weight_has_its_sign():
    for w in conf.FREE_WEIGHTS.values():
        assert all(s * v >= 0 for s, v in zip(conf.FREE_SIGNS, w[:-1], strict=True))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_constrained_fit_keeps_the_signs_whatever_the_data(seed):
    """Random (adversarial) tuning data: the unconstrained fit may flip a sign, the
    constrained one never does, and it still separates what it can."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(80, len(conf.FREE_SIGNS)))
    y = rng.random(80) < 0.5
    w = conf.fit(list(x), list(y), conf.FREE_L2, conf.FREE_SIGNS)
    assert len(w) == len(conf.FREE_SIGNS) + 1 and np.isfinite(w).all()
    assert all(s * v >= 0 for s, v in zip(conf.FREE_SIGNS, w[:-1], strict=True))


def test_the_prompt_options_list_what_they_say(d):
    from dronecoach.speech.whisper import CONTEXT, WhisperRecognizer

    names = WhisperRecognizer(d, "es", "names")._prompt_text
    assert names.split(", ")[:3] == ["sube", "baja", "derecha"]
    assert len(names.split(", ")) == len(d.phrases["es"])  # one phrase per command
    assert WhisperRecognizer(d, "en", "context")._prompt_text == CONTEXT["en"]
    full = WhisperRecognizer(d, "en", "phrases")._prompt_text
    assert len(full.split(", ")) == len({p for ps in d.phrases["en"].values() for p in ps})
    for prompt in ("names", "context"):
        assert PipelineOptions(recognizer="whisper", prompt=prompt).prompt == prompt
    from dronecoach.errors import UserError

    with pytest.raises(UserError, match="prompt"):
        PipelineOptions(prompt="everything")


# The CPU path (ninth pass, docs/voice.md): features and kernels that do not depend on it.
_FEATURES = """
import hashlib, sys
import numpy as np
from dronecoach.speech.evaluation import stock_espeak
from dronecoach.speech.whisper import HOP, log_mel
from faster_whisper.feature_extractor import FeatureExtractor
x = stock_espeak("gira a la izquierda", "es", 175).astype(np.float32) / 32768.0
x = np.pad(x, (0, 600 * HOP - len(x)))
for f in (log_mel(x, 600), FeatureExtractor(80)(x, padding=0)[:, :600]):
    print(hashlib.sha256(np.ascontiguousarray(f).tobytes()).hexdigest())
"""


def _no_dispatch() -> str:
    """NPY_DISABLE_CPU_FEATURES naming the dispatched features this CPU has (NumPy 2.4+
    groups them as X86_V3 / X86_V4, older NumPy by name)."""
    from numpy._core._multiarray_umath import __cpu_features__ as cpu

    names = ("X86_V4", "X86_V3") if "X86_V3" in cpu else ("AVX512_SKX", "AVX512F", "AVX2", "FMA3")
    return " ".join(n for n in names if cpu.get(n))


def test_the_features_do_not_depend_on_numpys_or_the_blas_dispatch():
    """Whisper's log-mel features, bit for bit, whatever kernels NumPy and OpenBLAS pick
    (faster-whisper's own extractor differs in the last bit under these settings)."""
    import os

    envs = [{}, {"OPENBLAS_CORETYPE": "Prescott"}, {"OPENBLAS_NUM_THREADS": "1"}]
    if _no_dispatch():
        envs.append({"NPY_DISABLE_CPU_FEATURES": _no_dispatch()})
    got = []
    for extra in envs:
        env = {**os.environ, **extra}
        out = subprocess.run([sys.executable, "-c", _FEATURES], env=env, capture_output=True,
                             text=True, check=True)  # fmt: skip
        got.append(out.stdout.split())
    assert len({ours for ours, _ in got}) == 1, got
    if len({theirs for _, theirs in got}) == 1:
        pytest.skip("these settings change no kernel here: nothing was compared")


def test_the_features_are_faster_whispers_within_a_float32_step():
    from faster_whisper.feature_extractor import FeatureExtractor

    from dronecoach.speech.whisper import HOP, log_mel

    x = stock_espeak("turn left", "en-us", 150).astype(np.float32) / 32768.0
    x = np.pad(x, (0, 1000 * HOP - len(x)))
    ours, theirs = log_mel(x, 1000), FeatureExtractor(80)(x, padding=0)[:, :1000]
    assert ours.shape == theirs.shape == (80, 1000) and ours.dtype == np.float32
    assert np.abs(ours - theirs).max() <= 2.5e-7


_KERNELS = """
import os, sys
import numpy as np
if sys.argv[1] == "late":
    import ctranslate2  # before the pin: CT2_USE_MKL is read now
from dronecoach.speech import whisper
assert "ctranslate2" in sys.modules or "CT2_USE_MKL" in os.environ  # pinned on import
from dronecoach.speech.dictionary import load_dictionary
r = whisper.WhisperRecognizer(load_dictionary(), "es", "phrases")
r.decode(np.zeros(16000, np.float32) + 0.01)
print("PATH", whisper.cpu_path())
"""


def test_ctranslate2_takes_the_pinned_kernels_unless_the_user_chose():
    """CTranslate2's ISA, its GEMM backend and oneDNN's ISA as pinned (on a CPU with AVX2),
    set when the module is imported; a variable the user set wins, and the cache key names
    it, and a pin too late to take effect (CTranslate2 imported first)."""
    import os

    from dronecoach.speech import whisper

    if not whisper._has_avx2():
        pytest.skip("no AVX2: nothing is pinned")
    base = {k: v for k, v in os.environ.items() if k not in whisper.CPU_PIN}
    base |= {"CT2_VERBOSE": "1", "ONEDNN_VERBOSE": "1"}

    def run(env, *args):
        out = subprocess.run([sys.executable, "-c", _KERNELS, *args], env=env,
                             capture_output=True, text=True, check=True)  # fmt: skip
        return out.stdout + out.stderr

    log = run(base, "")
    assert "Selected ISA: AVX2" in log and "GEMM_S8 backend: DNNL" in log, log
    assert "isa:Intel AVX2" in log, log
    assert "PATH CT2_USE_MKL=0 CT2_FORCE_CPU_ISA=AVX2 ONEDNN_MAX_CPU_ISA=AVX2" in log
    log = run(base | {"CT2_FORCE_CPU_ISA": "AVX", "ONEDNN_MAX_CPU_ISA": "AVX"}, "")
    assert "Selected ISA: AVX\n" in log and "isa:Intel AVX\n" in log, log
    assert "PATH CT2_USE_MKL=0 CT2_FORCE_CPU_ISA=AVX ONEDNN_MAX_CPU_ISA=AVX\n" in log
    assert "PATH CT2_USE_MKL=late CT2_FORCE_CPU_ISA=AVX2 " in run(base, "late")


_NATIVE = """
import os
import numpy as np
from dronecoach.speech import whisper
from dronecoach.speech.dictionary import load_dictionary
r = whisper.WhisperRecognizer(load_dictionary(), "es", "phrases")
r.decode(np.zeros(16000, np.float32) + 0.01)
print("SET", [k for k in whisper.CPU_PIN if k in os.environ])
print("PATH", whisper.cpu_path())
"""


def test_native_kernels_pin_nothing_and_the_cache_key_names_the_cpu():
    """DRONECOACH_WHISPER_KERNELS=native: none of the pin's variables is set, oneDNN takes the
    CPU's own ISA (AVX-512 where the CPU has it; CTranslate2 itself keeps AVX2 on AMD CPUs)
    and the path names the CPU."""
    import os

    from dronecoach.speech import whisper

    base = {k: v for k, v in os.environ.items() if k not in whisper.CPU_PIN}
    env = base | {"DRONECOACH_WHISPER_KERNELS": "native", "ONEDNN_VERBOSE": "1"}
    out = subprocess.run([sys.executable, "-c", _NATIVE], env=env, capture_output=True,
                         text=True, check=True)  # fmt: skip
    log = out.stdout + out.stderr
    assert "SET []" in log, log
    assert "PATH native " in log and "CT2_FORCE_CPU_ISA=-" in log, log
    if _cpu_kind()[2]:
        assert "isa:Intel AVX-512" in log, log


def test_a_bad_kernels_value_is_refused_by_name(d, monkeypatch):
    from dronecoach.errors import UserError
    from dronecoach.speech.whisper import WhisperRecognizer

    pinned = WhisperRecognizer(d, "en", "phrases").fingerprint
    monkeypatch.setenv("DRONECOACH_WHISPER_KERNELS", "fast")
    with pytest.raises(UserError, match=r"DRONECOACH_WHISPER_KERNELS='fast'.*pinned, native"):
        WhisperRecognizer(d, "en", "phrases")
    monkeypatch.setenv("DRONECOACH_WHISPER_KERNELS", "native")
    native = WhisperRecognizer(d, "en", "phrases").fingerprint
    assert native != pinned


def test_the_cache_key_names_the_cpu_path(d, monkeypatch):
    from dronecoach.speech.whisper import WhisperRecognizer

    pinned = WhisperRecognizer(d, "en", "phrases").fingerprint
    monkeypatch.setenv("CT2_FORCE_CPU_ISA", "GENERIC")
    assert WhisperRecognizer(d, "en", "phrases").fingerprint != pinned


_CANARY = """
import hashlib
import numpy as np
from dronecoach.speech import whisper
from dronecoach.speech.dictionary import load_dictionary
whisper.LEAD_MODE = "off"  # the kernels' bytes as recorded (before the lead-in existed)
x = np.random.default_rng(2022).integers(-3000, 3000, 32000).astype(np.int16)
r = whisper.WhisperRecognizer(load_dictionary(), "es", "phrases")
f = r._features(x)
e = r._encode(f[None])
h = r.decode(x)
for v in (f, e):
    print(hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()[:16])
print(repr(h.text), f"{h.logprob:.6f}", whisper.cpu_path())
"""
# What the pinned path gives for the canary clip (noise from a seeded generator), measured on
# an AMD EPYC (Zen 3, AVX2, no AVX-512), per (CTranslate2, NumPy) version, and the same bytes
# on an AMD EPYC Zen 5 (AVX-512 VNNI and BF16; tenth pass). Another CPU with AVX2 should give
# the same bytes: where it does not, the pin does not make the judgements independent of the
# CPU there (docs/voice.md, ninth and tenth passes).
CANARY = {
    ("4.8.5", "2.4.6"): ["8dff8cc4af82f8f4", "0a5bba43270b8347", "'y,'", "-3.663131"],
}


# The kinds of CPU the bytes were measured on: (vendor, family, has AVX-512F).
CANARY_CPUS = {("AuthenticAMD", "25", False), ("AuthenticAMD", "26", True)}


def _cpu_kind() -> tuple[str, str, bool]:
    from dronecoach.speech.whisper import cpu_features, cpuinfo

    info = cpuinfo()
    return (
        info.get("vendor_id", "?"),
        info.get("cpu family", "?"),
        bool(cpu_features().get("AVX512F")),
    )


def test_the_pinned_path_gives_the_recorded_bytes_on_this_cpu():
    """On the kinds of CPU the canary was measured on, the pinned path must give its bytes (a
    change of code or packages that moves them fails here). On another kind it is the first
    check that the pin carries over: a difference is reported (xfail), not a failure, because
    it is a fact about that CPU that no commit can fix; docs/voice.md's figures then may not
    be this machine's."""
    import ctranslate2

    from dronecoach.speech import whisper

    want = CANARY.get((ctranslate2.__version__, np.__version__))
    if want is None or not whisper._has_avx2():
        pytest.skip("no value recorded for these versions, or no AVX2 (nothing pinned)")
    import os

    env = {k: v for k, v in os.environ.items() if k not in whisper.CPU_PIN}  # the pin itself
    out = subprocess.run([sys.executable, "-c", _CANARY], env=env, capture_output=True,
                         text=True, check=True).stdout.split()  # fmt: skip
    if out[:4] != want and _cpu_kind() not in CANARY_CPUS:
        pytest.xfail(
            f"this CPU {_cpu_kind()} decodes the canary otherwise than the recorded ones "
            f"{sorted(CANARY_CPUS)} under the pin ({out[:4]} against {want}): its voice judgements may "
            "differ from docs/voice.md's"
        )
    assert out[:4] == want, (out, whisper.cpu_path())
