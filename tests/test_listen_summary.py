"""`listen` on a LANG/COMMAND/ folder: accuracy per command; a hint to give --lang when a
clip outside such a folder had speech sounds but no phrase of the default language."""

from __future__ import annotations

import shutil

from speech_helpers import run_cli, small_corpus


def test_listen_prints_accuracy_per_command(capsys):
    root = small_corpus()
    assert run_cli(["listen", str(root / "en" / "turn_left"), str(root / "en" / "perfect")]) == 0
    out = capsys.readouterr().out
    assert "accuracy per command" in out
    lines = {tuple(line.split()[:2]): line.split() for line in out.splitlines()[-3:]}
    assert lines[("en", "turn_left")][2] == "6" and lines[("en", "all")][2] == "12"
    assert lines[("en", "turn_left")][3].endswith("%")


def test_listen_suggests_lang_for_spanish_clips_heard_as_english(tmp_path, capsys):
    root = small_corpus()
    for cmd in ("forward", "turn_left"):  # outside LANG/COMMAND/: heard with the default, en
        shutil.copy(root / "es" / cmd / "es1-t1.wav", tmp_path / f"{cmd}.wav")
    assert run_cli(["listen", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert captured.out.count("rejected") == 2
    assert "--lang es" in captured.err and "2 clip(s)" in captured.err
    assert run_cli(["listen", str(tmp_path), "--lang", "es"]) == 0
    assert "--lang" not in capsys.readouterr().err  # a language given: no hint
