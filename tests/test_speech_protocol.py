"""The protocol's figures: metrics add up, the threshold curve is monotone, the report and
curve are written (a small set: one speaker's clips and the non-speech rejection clips)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from speech_helpers import small_corpus

from dronecoach.speech import evaluation as ev
from dronecoach.speech import protocol as pr
from dronecoach.speech.corpus import load_clip_set
from dronecoach.speech.dictionary import kind_of, load_dictionary
from dronecoach.speech.harness import recognize_clips
from dronecoach.speech.pipeline import PipelineOptions
from dronecoach.speech.recognizer import Hypothesis
from dronecoach.speech.report import write_protocol_report

D = load_dictionary()


def _decoded(tmp_path):
    clips = [c for c in load_clip_set(small_corpus(), D, ["en"]).clips if c.speaker == "en1"]
    noise = ev.non_speech("en", 0)[::2]
    sets = [
        pr.Decoded(
            "tuning 40 dB", "en", True, clips[::3], [kind_of(c.command) for c in clips[::3]]
        ),
        pr.Decoded("rejection (tuning)", "en", False, noise, ["action"] * len(noise)),
    ]
    for s in sets:
        out = recognize_clips(s.clips, D, PipelineOptions(), tmp_path / "cache", kinds=s.kinds)
        s.hyps, s.seconds = [h for h, _ in out], [t for _, t in out]
    return sets


@pytest.mark.slow
def test_metrics_curve_and_report(tmp_path):
    sets = _decoded(tmp_path)
    inside, reject = sets
    judged = pr.judge(inside, D)
    fr = [pr.metrics(inside, judged, t)["false_rejection"] for t in pr.THRESHOLDS]
    fa = [pr.metrics(reject, pr.judge(reject, D), t)["false_acceptance"] for t in pr.THRESHOLDS]
    assert fr == sorted(fr) and fa == sorted(fa, reverse=True)  # a higher bar rejects more
    assert fa[-1] == 0.0 and fr[0] < 20.0
    m = pr.metrics(inside, judged, 0.5)
    accepted = 100.0 - m["false_rejection"]
    assert np.isclose(m["correct"], m["accuracy_on_accepted"] * accepted / 100.0)
    lines = write_protocol_report(sets, D, tmp_path / "rep", 0.5)
    assert any(line.startswith("| en | pocketsphinx | tuning 40 dB |") for line in lines)
    assert (tmp_path / "rep" / "threshold-curve-en-pocketsphinx.png").stat().st_size > 5000
    saved = json.loads((tmp_path / "rep" / "protocol.json").read_text())
    assert 0.0 <= saved["chosen"]["en pocketsphinx"] <= 1.0 and len(saved["rows"]) == 2
    assert saved["whisper_cpu_path"] is None  # Whisper heard nothing here
    # pocketsphinx decodes with the kind's grammar: no figure as no kind
    assert all(r["no_kind"] == {} for r in saved["rows"])
    assert not any("Whisper's CPU path" in line for line in lines)


def test_a_report_of_whisper_sets_names_its_cpu_path(tmp_path):
    """Figures heard by Whisper depend on its kernels: the report says which path heard them."""
    from dronecoach.speech.whisper import cpu_path

    clips = [c for c in load_clip_set(small_corpus(), D, ["en"]).clips if c.speaker == "en1"]
    noise = ev.non_speech("en", 0)[:2]
    sets = [
        pr.Decoded("tuning 40 dB", "en", True, clips[:2], ["action"] * 2, recognizer="whisper"),
        pr.Decoded("rejection (tuning)", "en", False, noise, ["action"] * 2, recognizer="whisper"),
    ]
    for s in sets:  # what Whisper hears in silence: nothing, unsure
        s.hyps = [Hypothesis("", (), "en", logprob=-9.0, no_speech=0.9)] * 2
        s.seconds = [0.0, 0.0]
    lines = write_protocol_report(sets, D, tmp_path / "rep", 0.5)
    assert f"Whisper's CPU path: `{cpu_path()}`" in "\n".join(lines)
    saved = json.loads((tmp_path / "rep" / "protocol.json").read_text())
    assert saved["whisper_cpu_path"] == cpu_path()


def test_the_report_gives_each_set_as_no_kind_too(tmp_path):
    """An evaluation heard in a set judged as actions is no action; as no kind (listen, teach)
    it is the evaluation: the report's "as no kind" column counts it as accepted."""
    noise = ev.non_speech("en", 0)[:2]
    s = pr.Decoded("rejection (tuning)", "en", False, noise, ["action"] * 2, recognizer="whisper")
    s.hyps = [Hypothesis("perfect", ("perfect",), "en", logprob=-0.02, no_speech=0.01)] * 2
    s.seconds = [0.0, 0.0]
    assert all(u.command is None for u in pr.judge(s, D, 0.5))
    assert all(u.command == "perfect" for u in pr.judge(s, D, 0.5, as_kind=False))
    lines = write_protocol_report([s], D, tmp_path / "rep", 0.5)
    row = next(line for line in lines if line.startswith("| en | whisper | rejection (tuning) |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[7].startswith("0.0 (") and cells[8].startswith("100.0 (")
    saved = json.loads((tmp_path / "rep" / "protocol.json").read_text())
    assert saved["rows"][0]["no_kind"]["false_acceptance"] == 100.0


@given(st.integers(0, 500), st.integers(1, 500))
def test_the_wilson_interval_is_scipys_and_holds_the_share(k, n):
    """The interval of a proportion is scipy's Wilson interval, holds the observed share and
    narrows as the clips grow (the same share of four times the clips)."""
    from scipy.stats import binomtest

    k = min(k, n)
    lo, hi = pr.wilson(k, n)
    ref = binomtest(k, n).proportion_ci(0.95, method="wilson")
    assert np.allclose([lo, hi], [100 * ref.low, 100 * ref.high], atol=1e-6)
    assert lo <= 100 * k / n <= hi
    lo4, hi4 = pr.wilson(4 * k, 4 * n)
    assert hi4 - lo4 < hi - lo


def test_a_rejection_clip_judged_twice_counts_once_in_the_interval():
    """A rejection set judges each clip as both kinds: its interval is over clips, so 10
    clips twice are as uncertain as 10 clips, not as 20."""
    from pathlib import Path

    from dronecoach.speech.corpus import Clip
    from dronecoach.speech.pipeline import Understanding

    clips = [Clip(Path(f"rejection/en/speech/x-{i}.wav"), "en", "", np.zeros(10, np.int16))
             for i in range(10)]  # fmt: skip
    both = [c for c in clips for _ in (0, 1)]
    s = pr.Decoded("rejection (tuning)", "en", False, both, ["action", "evaluation"] * 10)
    heard = Understanding("go up", "", "go up", "up", "action", 0.0, 0.9, None)
    none = Understanding("", "", None, None, None, None, 0.0, "no speech heard")
    us = [heard if i < 2 else none for i in range(20)]  # one clip accepted as both kinds
    m = pr.metrics(s, us, 0.5)
    assert m["false_acceptance"] == 10.0
    assert np.allclose(m["false_acceptance_ci"], pr.wilson(1, 10))
    assert m["false_acceptance_ci"][1] - m["false_acceptance_ci"][0] > np.subtract(
        *pr.wilson(2, 20)[::-1]
    )
