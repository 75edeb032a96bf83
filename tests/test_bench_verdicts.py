"""`benchmarks/bench_whisper.py --summary`: the README's Whisper figures, from a verdicts file.

A rejection clip is judged twice as its kind (as an action and as an evaluation: half a clip
each) and once as no kind; an in-domain clip's truth is its folder, or for a real human prompt
of a command word `evaluation.HUMAN_COMMANDS`."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_whisper.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_whisper", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _v(name, clip, kind, command, threshold=0.5):
    return {"set": name, "lang": "es", "clip": clip, "kind": kind, "threshold": threshold,
            "command": command, "phrase": None, "confidence": 0.9, "reason": None, "hyp": "0"}  # fmt: skip


def test_summary_counts_kinds_as_halves_and_no_kind_once(bench, tmp_path, capsys):
    from dronecoach.speech.evaluation import HUMAN_COMMANDS

    human, truth = next(iter(HUMAN_COMMANDS.items()))
    rej = "rejection (real human)"
    rows = [
        # an out-of-domain clip accepted as an action, rejected as an evaluation, and
        # accepted as no kind (its no-kind verdict is written once per instance)
        _v(rej, "human/x/a.wav", "action", "stop"),
        _v(rej, "human/x/a.wav", None, "stop"),
        _v(rej, "human/x/a.wav", "evaluation", None),
        _v(rej, "human/x/a.wav", None, "stop"),
        # one rejected every way
        *[_v(rej, "human/x/b.wav", k, None) for k in ("action", None, "evaluation", None)],
        # in-domain: right as its kind, wrong as no kind; the other right both ways
        _v("held-out", "held-out/es/up/v1.wav", "action", "up"),
        _v("held-out", "held-out/es/up/v1.wav", None, "down"),
        _v("held-out", "held-out/es/left/v1.wav", "action", "left"),
        _v("held-out", "held-out/es/left/v1.wav", None, "left"),
        _v("held-out", "held-out/es/left/v1.wav", "action", None, threshold=0.0),  # other t
        _v("command words", f"human/{human}", "action", truth),
        _v("command words", f"human/{human}", None, "up" if truth != "up" else "down"),
    ]
    path = tmp_path / "v.json"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    bench.verdict_summary(str(path))
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"es {rej}: 2 clips, rejected at 0.5 as its kind 75.0 % (")
    assert ", as no kind 50.0 % (" in lines[0]
    assert "; as actions 50.0 % (" in lines[0] and ", as evaluations 100.0 % (" in lines[0]
    assert lines[1].startswith("es held-out: 2 clips, correct at 0.5 as its kind 100.0 % (")
    assert ", as no kind 50.0 % (" in lines[1]
    assert "as its kind 100.0 %" in lines[2] and "as no kind 0.0 %" in lines[2]
