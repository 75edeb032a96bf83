"""The advice channel of a deep experiment file (`[channel]`, as a tabular file takes it): a
channel that delivers nothing leaves a shaped agent the autonomous one; the voice channel
end to end on a small synthesised corpus with the default recogniser, one agent per task."""

from __future__ import annotations

import json

import pytest

from dronecoach.cli import main
from dronecoach.deep.config import parse_deep_config
from dronecoach.experiment.config import ConfigError

TINY = {
    "name": "deep-voice",
    "seed": 4,
    "scenarios": ["tiny"],
    "agents": 1,
    "conditions": ["autonomous", "policy_shaping", "reward_shaping"],
    "deep": {
        "steps": 240,
        "eval_every": 120,
        "eval_episodes": 2,
        "test_episodes": 0,
        "time_limit": 4.0,
        "trainer_agents": 2,
        "trainer_episodes": 5,
    },
}


class Mute:
    """A channel through which nothing arrives (a recogniser rejecting every utterance)."""

    name = "mute"

    def deliver_action(self, intended, u):
        return None

    def deliver_evaluation(self, intended, u):
        return None

    def table(self):
        return None


def _runs(out) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}


def test_advice_that_never_arrives_leaves_the_autonomous_agent(tmp_path):
    """Same seed, nothing delivered: every shaped agent learns exactly what the autonomous
    one did (the wrapper's draws are its own), and each piece of advice counts as rejected."""
    pytest.importorskip("torch", reason="the deep extra (PyTorch) is not installed")
    from dronecoach.deep.experiment import run_experiment

    config = parse_deep_config(TINY)
    out = tmp_path / "mute"
    run_experiment(config, out, echo=lambda line: None, channel=Mute())
    runs = _runs(out)
    auto = runs["tiny_autonomous_0"]
    for name in ("tiny_policy_shaping_0", "tiny_reward_shaping_0"):
        shaped = runs[name]
        advice = sum(e["advice"] for e in shaped["episodes"])
        assert advice > 0 and advice == sum(e["rejected"] for e in shaped["episodes"])
        for e in shaped["episodes"]:
            for k in ("advice", "misheard", "rejected"):
                e[k] = 0
        for x in (auto, shaped):
            for ev in x["evaluations"]:
                ev.pop("wall_s", None)
        assert shaped["episodes"] == auto["episodes"]
        assert shaped["evaluations"] == auto["evaluations"]
    assert "mute channel" in (out / "report.md").read_text()


def test_the_channel_table_is_the_tabular_files_and_is_checked():
    config = parse_deep_config({**TINY, "channel": {"kind": "voice", "language": "es"}})
    assert config.channel.kind == "voice" and config.channel.language == "es"
    again = parse_deep_config(__import__("tomllib").loads(config.to_toml()))
    assert again == config
    assert parse_deep_config(TINY).channel.kind == "direct"
    with pytest.raises(ConfigError, match=r"unknown key 'channel.voice.langauge'.*language"):
        parse_deep_config({**TINY, "channel": {"kind": "voice", "langauge": "es"}})
    with pytest.raises(ConfigError, match=r"deep.channel.*top-level \[channel\]"):
        parse_deep_config({**TINY, "deep": {**TINY["deep"], "channel": "direct"}})


@pytest.fixture(scope="module")
def one_voice_corpus(tmp_path_factory):
    """One synthesised speaker x 3 takes of each English command (39 clips): small enough for
    the default recogniser (Whisper, about half a second of CPU a clip) in CI."""
    from dronecoach.speech.corpus import build_corpus
    from dronecoach.speech.dictionary import load_dictionary

    root = tmp_path_factory.mktemp("voice")
    build_corpus(root, load_dictionary(), ["en"], (40.0,), seed=7, speakers=1)
    return root / "snr40"


def test_a_deep_run_through_the_voice_channel_end_to_end(tmp_path, one_voice_corpus):
    """`dronecoach run` of a [deep] file with `[channel] kind = "voice"`: real synthesised
    recordings, the default recogniser (`recognizer = "auto"`: Whisper today) and matcher;
    the channel built once, shipped to two local workers, one agent per task; the advice
    heard, misheard and rejected counted."""
    pytest.importorskip("torch", reason="the deep extra (PyTorch) is not installed")
    import shutil

    import tomli_w

    if shutil.which("espeak-ng") is None:
        pytest.skip("the espeak-ng command line makes the clips")
    data = {
        **TINY,
        "agents": 2,
        "channel": {
            "kind": "voice",
            "language": "en",
            "corpus": str(one_voice_corpus),
            "cache_dir": str(tmp_path / "cache"),
        },
    }
    exp = tmp_path / "voice.toml"
    exp.write_text(tomli_w.dumps(data))
    out = tmp_path / "run"
    argv = ["run", str(exp), "--out", str(out), "--quiet", "--executor", "process"]
    assert main([*argv, "--workers", "2"]) == 0
    from dronecoach.speech.pipeline import PipelineOptions

    recognizer = PipelineOptions(recognizer="auto").resolved
    runs = _runs(out)
    shaped = [r for k, r in runs.items() if "shaping" in k]
    advice = sum(e["advice"] for r in shaped for e in r["episodes"])
    lost = sum(e["misheard"] + e["rejected"] for r in shaped for e in r["episodes"])
    assert advice > 20 and lost < advice / 2  # heard mostly right
    report = (out / "report.md").read_text()
    name = "voice-en-grammar-phoneme" if recognizer == "pocketsphinx" else f"voice-en-{recognizer}"
    assert f"{name} channel" in report and "misheard" in report
    assert 'kind = "voice"' in (out / "config.toml").read_text()
    summary = (out / "summary.csv").read_text().splitlines()
    assert summary[0].count("misheard") == 1 and len(summary) == 4
