"""`listen`, `corpus build` and `speech-report` from the command line."""

from __future__ import annotations

import json

import numpy as np
import soundfile as sf
from speech_helpers import run_cli, small_corpus


def test_listen_json_one_object_per_file(capsys):
    root = small_corpus()
    files = [root / "en" / "turn_left" / "en1-t1.wav", root / "en" / "perfect" / "en2-t2.wav"]
    assert run_cli(["listen", "--recognizer", "pocketsphinx", *map(str, files), "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["path"] for r in rows] == [str(f) for f in files]
    for r in rows:
        assert list(r) == ["path", "lang", "text", "phonemes", "phrase", "command", "kind",
                           "distance", "confidence", "reason", "slowed"]  # fmt: skip
    assert rows[0]["command"] == "turn_left" and rows[0]["kind"] == "action"
    assert rows[1]["command"] == "perfect" and rows[1]["kind"] == "evaluation"
    assert rows[0]["text"] in ("turn left", "rotate left", "spin left")
    assert rows[0]["phrase"] == rows[0]["text"] and rows[0]["reason"] is None
    # the phone loop's own hypothesis: ARPAbet phones, near (not equal to) the phrase
    assert len(rows[0]["phonemes"].split()) >= 3 and 0.0 <= rows[0]["distance"] < 1.0
    assert 0.5 <= rows[0]["confidence"] <= 1.0


def test_listen_kind_and_language(capsys):
    f = small_corpus() / "es" / "very_bad" / "es1-t1.wav"
    assert (
        run_cli(
            [
                "listen",
                "--recognizer",
                "pocketsphinx",
                str(f),
                "--lang",
                "es",
                "--kind",
                "evaluation",
                "--json",
            ]
        )
        == 0
    )
    row = json.loads(capsys.readouterr().out)
    assert row["command"] == "very_bad" and row["text"] == "muy mal"


def test_listen_takes_the_language_from_the_corpus_layout(capsys):
    """Without --lang, a clip under es/COMMAND/ is heard as Spanish, one under en/ as English."""
    root = small_corpus()
    es, en = root / "es" / "very_bad" / "es1-t1.wav", root / "en" / "turn_left" / "en1-t1.wav"
    assert run_cli(["listen", "--recognizer", "pocketsphinx", str(es), str(en), "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert (rows[0]["text"], rows[0]["command"]) == ("muy mal", "very_bad")
    assert rows[1]["command"] == "turn_left"


def test_listen_rejected_noise_prints_null(tmp_path, capsys):
    f = tmp_path / "hum.wav"
    sf.write(f, np.random.default_rng(0).standard_normal(16000) * 0.001, 16000)
    assert run_cli(["listen", "--recognizer", "pocketsphinx", str(f), "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["command"] is None and row["kind"] is None
    assert row["confidence"] < 0.5 and row["reason"]


def _bad_files(tmp_path):
    garbage = tmp_path / "garbage.wav"
    garbage.write_bytes(b"RIFF1234WAVEnot really")
    empty = tmp_path / "empty.wav"
    empty.write_bytes(b"")
    no_samples = tmp_path / "nosamples.wav"
    sf.write(no_samples, np.zeros(0), 16000)
    silent = tmp_path / "silent.flac"
    sf.write(silent, np.zeros(8000), 16000)
    long = tmp_path / "long.wav"
    sf.write(long, np.random.default_rng(0).standard_normal(16000 * 11) * 0.1, 16000)
    return {garbage: "is not audio", empty: "empty (0 bytes)", no_samples: "empty",
            silent: "silent", long: "at most 10 s"}  # fmt: skip


def test_listen_bad_audio_files_are_each_reported_and_the_rest_heard(tmp_path, capsys):
    bad = _bad_files(tmp_path)
    good = small_corpus() / "en" / "stop" / "en1-t1.wav"
    ogg = tmp_path / "good.ogg"  # folder scans take every format the reader decodes
    sf.write(ogg, sf.read(good)[0], 16000, format="OGG")
    assert (
        run_cli(["listen", "--recognizer", "pocketsphinx", str(tmp_path), str(good), "--json"]) == 1
    )
    out, err = capsys.readouterr()
    rows = {json.loads(line)["path"]: json.loads(line) for line in out.splitlines()}
    assert set(rows) == {str(p) for p in [*bad, ogg, good]}
    for path, what in bad.items():
        assert what in rows[str(path)]["error"] and rows[str(path)]["command"] is None
        assert str(path) in "".join(err.split()) or path.name in err
    assert rows[str(good)]["command"] == "stop" and rows[str(ogg)]["command"] == "stop"
    assert "5 of 7 file(s) could not be used" in err and "Traceback" not in err


def test_listen_strict_stops_at_the_first_bad_file_and_length_is_configurable(tmp_path, capsys):
    bad = _bad_files(tmp_path)
    long = next(p for p in bad if p.name == "long.wav")
    assert run_cli(["listen", "--recognizer", "pocketsphinx", str(long), "--strict"]) == 2
    assert "atmost10s" in "".join(capsys.readouterr().err.split())
    assert (
        run_cli(
            ["listen", "--recognizer", "pocketsphinx", str(long), "--max-seconds", "12", "--json"]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["path"] == str(long)
    assert (
        run_cli(["listen", "--recognizer", "pocketsphinx", str(tmp_path / "nope.wav")]) == 2
    )  # a missing file: nothing to do
    assert "doesnotexist" in "".join(capsys.readouterr().err.split())


def test_listen_unknown_language(capsys):
    f = small_corpus() / "en" / "up" / "en1-t1.wav"
    assert run_cli(["listen", "--recognizer", "pocketsphinx", str(f), "--lang", "fr"]) == 2
    assert "unknownlanguage'fr'" in "".join(capsys.readouterr().err.split())


def test_corpus_build_and_speech_report(tmp_path, capsys):
    out = tmp_path / "corpus"
    argv = ["corpus", "build", "--out", str(out), "--snr", "40", "10", "--lang", "es"]
    assert run_cli([*argv, "--speakers", "1"]) == 0
    assert len(list((out / "snr10" / "es").rglob("*.wav"))) == 13 * 3
    capsys.readouterr()
    rep = tmp_path / "report"
    argv = ["speech-report", "--recognizer", "pocketsphinx", "--corpus", str(out), "--out", str(rep), "--modes", "grammar",
            "--lang", "es", "--cache-dir", str(tmp_path / "cache"), "--no-protocol"]  # fmt: skip
    assert run_cli(argv) == 0
    text = (rep / "report.md").read_text()
    rows = json.loads((rep / "results.json").read_text())["rows"]
    assert {(r["noise"], r["matcher"]) for r in rows} == {
        (n, m) for n in ("40 dB", "10 dB") for m in ("text", "phoneme")
    }
    assert all(r["clips"] == 39 for r in rows)
    # never rejecting can only turn rejections into hits or misses, never lose a hit
    assert all(r["accuracy_no_rejection"] >= r["accuracy"] for r in rows)
    acc = {(r["noise"], r["matcher"]): r["accuracy"] for r in rows}
    assert acc[("40 dB", "phoneme")] > acc[("10 dB", "phoneme")]
    assert "Contreras et al. 2020" in text and "97.0" in text
    assert "dronecoach speech-report --out" in text and "--modes grammar --lang es" in text
    assert (rep / "confusion-es-40dB-grammar-phoneme-action.png").stat().st_size > 1000
    # every figure is embedded in the report, and no file name has a space
    pngs = sorted(p.name for p in rep.glob("confusion-*.png"))
    assert pngs and not any(" " in n for n in pngs)
    assert all(f"]({n})" in text for n in pngs)
