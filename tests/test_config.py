"""Experiment files: the paper preset and clear errors for every kind of mistake."""

import pytest

from dronecoach.experiment.config import ConfigError, load_config, parse_config


def test_paper_preset_is_the_paper_protocol():
    cfg = load_config("paper")
    assert cfg.scenarios == ["open", "pillars"]
    assert (cfg.agents, cfg.episodes) == (20, 20)
    assert (cfg.agent.alpha, cfg.agent.gamma, cfg.agent.epsilon) == (0.1, 0.95, 0.1)
    assert [(c.name, c.policy_shaping, c.reward_shaping) for c in cfg.conditions] == [
        ("autonomous", 0.0, 0.0),
        ("policy_shaping", 0.15, 0.0),
        ("reward_shaping", 0.0, 0.15),
        ("policy_and_reward_shaping", 0.15, 0.15),
    ]
    assert (cfg.rewards.collision, cfg.rewards.further, cfg.rewards.closer, cfg.rewards.target) == (
        -20,
        -1,
        1.5,
        1000,
    )
    assert (cfg.shaping.very_bad, cfg.shaping.bad, cfg.shaping.well, cfg.shaping.perfect) == (
        -10,
        -0.5,
        1,
        800,
    )


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"agent": {"alhpa": 0.2}},
            "unknown key 'agent.alhpa'; allowed here: alpha, epsilon, gamma, q_init",
        ),
        ({"sed": 1}, "unknown key 'sed'; allowed here: "),
        ({"agents": "many"}, "agents must be a whole number (got 'many')"),
        (
            {"trainer": {"accuracy": 1.5}},
            "trainer.accuracy must be at most 1 (a probability) (got 1.5)",
        ),
        ({"conditions": [{"name": "x", "policy_shaping": -0.1}]}, "conditions.0.policy_shaping"),
        ({"scenarios": ["mars"]}, "scenarios: unknown scenario 'mars'; use one of open, pillars"),
        (
            {"channel": {"kind": "telepathy"}},
            "channel.kind = 'telepathy' is not one of direct, voice",
        ),
        ({"trainer": {"judge": "mood"}}, "trainer.judge = 'mood' is not one of outcome, q_values"),
        (
            {"conditions": [{"name": "ps", "policy_shaping": 0.2}]},
            "needs a condition without advice",
        ),
        ({"trainer": {"source": "files"}}, "[trainer.files] has no entry for open, pillars"),
        ({"conditions": [{"name": "a"}, {"name": "a"}]}, "condition names must be unique"),
        ({"backend": "coppelia"}, "backend = 'coppelia' is not one of grid, physics"),
    ],
)
def test_config_errors_name_the_field(data, message):
    with pytest.raises(ConfigError) as info:
        parse_config(data, source="exp.toml")
    assert str(info.value).startswith("exp.toml: invalid experiment config")
    assert message in str(info.value)


def test_relative_paths_resolve_against_the_file(tmp_path):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "tiny.txt").write_text("S.T\n")
    (tmp_path / "exp.toml").write_text('scenarios = ["maps/tiny.txt"]\nagents = 1\n')
    cfg = load_config(tmp_path / "exp.toml")
    assert cfg.scenarios == [str(tmp_path / "maps" / "tiny.txt")]


def test_bad_toml_and_missing_file(tmp_path):
    (tmp_path / "bad.toml").write_text("agents = = 3\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(tmp_path / "bad.toml")
    with pytest.raises(ConfigError, match="no such experiment file"):
        load_config(tmp_path / "none.toml")
    (tmp_path / "runs").mkdir()
    with pytest.raises(ConfigError, match="is a folder"):
        load_config(tmp_path / "runs")


def test_trainer_files_keys_resolve_like_scenarios(tmp_path):
    (tmp_path / "tiny.txt").write_text("S.T\n")
    (tmp_path / "exp.toml").write_text(
        'scenarios = ["tiny.txt"]\n[trainer]\nsource = "files"\n'
        '[trainer.files]\n"tiny.txt" = "t.npz"\n'
        '[[conditions]]\nname = "ps"\npolicy_shaping = 0.5\n'
    )
    cfg = load_config(tmp_path / "exp.toml")
    assert cfg.trainer.files == {str(tmp_path / "tiny.txt"): tmp_path / "t.npz"}


def test_voice_channel_paths_resolve_against_the_file(tmp_path):
    (tmp_path / "exp.toml").write_text(
        '[channel]\nkind = "voice"\ncorpus = "clips"\ndictionary = "words.toml"\n'
    )
    cfg = load_config(tmp_path / "exp.toml")
    assert cfg.channel.corpus == tmp_path / "clips"
    assert cfg.channel.dictionary == tmp_path / "words.toml"
    assert cfg.channel.cache_dir is None


def test_a_map_file_edited_between_two_configs_is_read_again(tmp_path):
    """Validation parses a map file once per version (a sweep validates thousands of configs
    naming it), so an edit that breaks the file must still be caught."""
    path = tmp_path / "arena.txt"
    path.write_text("S.T\n")
    assert parse_config({"scenarios": [str(path)]}).scenarios == [str(path)]
    path.write_text("S.T.\nXYZ!\n")  # another size: a new version
    with pytest.raises(ConfigError, match=r"arena\.txt"):
        parse_config({"scenarios": [str(path)]})
    path.unlink()
    with pytest.raises(ConfigError, match="does not exist"):
        parse_config({"scenarios": [str(path)]})


def test_two_maps_with_one_name_are_refused(tmp_path):
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "arena.txt").write_text("S.T\n")
    with pytest.raises(ConfigError, match="names repeat: \\['arena', 'arena'\\]"):
        parse_config(
            {"scenarios": [str(tmp_path / "a" / "arena.txt"), str(tmp_path / "b" / "arena.txt")]}
        )


def test_typo_in_the_voice_channel_names_the_path_in_the_file():
    """pydantic's location holds the union tag (`channel.voice.languge`), not a key of the file."""
    with pytest.raises(ConfigError) as info:
        parse_config({"channel": {"kind": "voice", "languge": "en"}})
    message = str(info.value)
    assert "unknown key 'channel.languge'; allowed here: " in message
    assert "language" in message.split("allowed here:")[1] and "channel.voice" not in message
    with pytest.raises(ConfigError, match=r"unknown key 'channel\.x'; allowed here: kind$"):
        parse_config({"channel": {"kind": "direct", "x": 1}})


@pytest.mark.parametrize(
    "data, message",
    [
        (
            {"agent": 5},
            "agent must be a table ([agent] with its own keys); did you mean `agents = 5`?",
        ),
        ({"channel": {"kind": "dirct"}}, "did you mean 'direct'?"),
        ({"trainer": {"judge": "outcom"}}, "did you mean 'outcome'?"),
        ({"trainer": {"source": "best"}}, "did you mean 'best_autonomous'?"),
        ({"agent": {"alfa": 0.1}}, "did you mean 'alpha'?"),
        (
            {"scenarios": ["opne"]},
            "unknown scenario 'opne'; use one of open, pillars, house or a map file path; did you mean 'open'?",
        ),
        (
            {"conditions": [{"name": "a", "policy_shaping": 1.5}]},
            "conditions.0.policy_shaping must be at most 1",
        ),
    ],
)
def test_config_errors_in_plain_words_with_did_you_mean(tmp_path, data, message):
    with pytest.raises(ConfigError) as info:
        parse_config(data, source="exp.toml", base_dir=tmp_path)
    text = str(info.value)
    assert message in text
    assert "Input should" not in text and "Input tag" not in text and str(tmp_path) not in text
