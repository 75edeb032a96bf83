"""The protocol's figures: metrics add up, the threshold curve is monotone, the report and
curve are written (a small set: one speaker's clips and the non-speech rejection clips)."""

from __future__ import annotations

import json

import numpy as np
import pytest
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
