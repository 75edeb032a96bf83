"""The domain dictionary and the generated lexicon load, and bad entries are named."""

from __future__ import annotations

import pytest
from speech_helpers import run_cli

from dronecoach.errors import UserError
from dronecoach.speech import lexicon
from dronecoach.speech.dictionary import COMMANDS, load_dictionary


def test_builtin_dictionary_has_every_command_in_both_languages():
    d = load_dictionary()
    assert d.languages == ("en", "es")
    for lang in d.languages:
        assert tuple(d.phrases[lang]) == COMMANDS
        assert all(len(d.phrases[lang][c]) >= 3 for c in COMMANDS)
    assert "gira a la derecha" in d.phrases["es"]["turn_right"]
    assert "very bad" in d.phrases["en"]["very_bad"]


def test_shipped_spanish_lexicon_spells_every_spanish_word_in_model_phones():
    d = load_dictionary()
    lex = lexicon.read_lexicon(lexicon.lexicon_path("es"))
    assert set(d.words("es")) <= set(lex)
    model_phones = {ph for prons in lexicon._cmudict().values() for p in prons for ph in p.split()}
    for word, prons in lex.items():
        for p in prons:
            assert set(p.split()) <= model_phones, (word, p)
    assert lex["gira"][0] == "HH IY R AA"


def test_english_words_come_from_cmudict():
    d = load_dictionary()
    prons = lexicon.pronunciations(d.words("en"), "en", "en-us")
    assert prons["stop"][0] == "S T AA P"
    assert all(prons[w] for w in d.words("en"))


def test_user_file_adds_phrasings_and_languages(tmp_path):
    f = tmp_path / "extra.toml"
    f.write_text('[commands.up]\nen = ["ascend", "go up"]\n', "utf-8")
    d = load_dictionary(f)
    assert d.phrases["en"]["up"][-1] == "ascend"
    assert d.phrases["en"]["up"].count("go up") == 1
    assert d.phrases["es"]["up"] == load_dictionary().phrases["es"]["up"]


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ('[commands.jump]\nen = ["jump"]\n', "commands.jump"),
        ('[commands.up]\nen = ["go up", ""]\n', "commands.up.en[1]"),
        ('[commands.up]\nen = "go up"\n', "commands.up.en"),
        ('[commands.up]\nfr = ["monte"]\n', "commands.up.fr"),
        ('[commands.down]\nen = ["go up"]\n', "commands.down.en"),
        ('[languages.fr]\nespeak = "fr"\n', "commands.*.fr"),
        ('[languages.fr]\nvoice = "fr"\n', "languages.fr"),
        ("colour = 3\n", "colour"),
    ],
)
def test_bad_entries_are_named(tmp_path, text, named):
    f = tmp_path / "bad.toml"
    f.write_text(text, "utf-8")
    with pytest.raises(UserError) as err:
        load_dictionary(f)
    assert named in str(err.value)
    assert str(f) in str(err.value)


def test_invalid_toml_and_missing_file(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("[commands.up\n", "utf-8")
    with pytest.raises(UserError, match="not valid TOML"):
        load_dictionary(f)
    with pytest.raises(UserError, match="does not exist"):
        load_dictionary(tmp_path / "nope.toml")


def test_cli_reports_bad_dictionary_entry(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('[commands.hover]\nen = ["hover"]\n', "utf-8")
    wav = tmp_path / "x.wav"
    wav.write_bytes(b"")
    assert (
        run_cli(["listen", "--recognizer", "pocketsphinx", str(wav), "--dictionary", str(f)]) == 2
    )
    err = "".join(capsys.readouterr().err.split())  # rich wraps long lines
    assert "commands.hover" in err and "unknowncommand" in err
    assert "Traceback" not in err
