"""The voice channel: its table, its cache, and its effect inside a tiny experiment."""

from __future__ import annotations

import numpy as np
import pytest
from speech_helpers import small_corpus

from dronecoach.channels import NOTHING, voice
from dronecoach.core.grid import load_scenario
from dronecoach.core.transitions import build_table
from dronecoach.errors import UserError
from dronecoach.learning.kernel import run_agent
from dronecoach.learning.qlearning import QLearningConfig
from dronecoach.learning.trainer import Trainer
from dronecoach.speech.config import VoiceChannelConfig
from dronecoach.speech.dictionary import load_dictionary
from dronecoach.speech.recognizer import Recognizer


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory):
    """One small corpus for the module and a recognition cache that has decoded all of it
    (cold builds of en, es and mix, their tables kept): each test starts from a copy, so
    the clips are synthesised and decoded once instead of once per channel built."""
    root = tmp_path_factory.mktemp("warm")
    corpus = small_corpus()
    cfg = {"corpus": corpus, "cache_dir": root / "cache", "recognizer": "pocketsphinx"}
    cold = {
        lang: voice.build_voice_channel(VoiceChannelConfig(language=lang, **cfg), root).table()
        for lang in ("en", "es", "mix")
    }
    return corpus, root / "cache", cold


@pytest.fixture
def channel_cfg(tmp_path, warm_cache):
    """Config of a channel on the module's corpus, its cache a fresh copy of the warm one."""
    import shutil

    corpus, cache, _ = warm_cache
    shutil.copytree(cache, tmp_path / "cache")

    def make(tmp_path, **kw):
        kw.setdefault("recognizer", "pocketsphinx")  # issue 10's pipeline: tests the channel
        return VoiceChannelConfig(corpus=corpus, cache_dir=tmp_path / "cache", **kw)

    return make


def test_table_has_one_entry_per_clip_of_each_command(tmp_path, channel_cfg):
    ch = voice.build_voice_channel(channel_cfg(tmp_path, language="es"), tmp_path)
    t = ch.table()
    assert ch.name == "voice-es-grammar-phoneme"
    assert list(t.action_counts) == [6] * 9 and list(t.evaluation_counts) == [6] * 4
    mix = voice.build_voice_channel(channel_cfg(tmp_path, language="mix"), tmp_path).table()
    assert list(mix.action_counts) == [12] * 9
    a, e = t.confusion()
    assert np.allclose(a.sum(axis=1), 1) and np.allclose(e.sum(axis=1), 1)
    assert np.trace(a[:, :9]) / 9 > 0.7  # mostly heard right, not an identity either
    assert (t.actions[t.actions != NOTHING] >= 0).all()


def test_warm_build_decodes_nothing_and_gives_the_same_table(
    tmp_path, monkeypatch, channel_cfg, warm_cache
):
    cold = warm_cache[2]["en"]  # built on an empty cache by the fixture

    def refuse(*a, **k):
        raise AssertionError("decoded although every clip was cached")

    monkeypatch.setattr(Recognizer, "decode", refuse)
    warm = voice.build_voice_channel(channel_cfg(tmp_path), tmp_path).table()
    assert np.array_equal(cold.actions, warm.actions)
    assert np.array_equal(cold.evaluations, warm.evaluations)
    # a stricter threshold needs no decoding either (matching is re-run), and rejects more
    strict = voice.build_voice_channel(channel_cfg(tmp_path, threshold=1.0), tmp_path).table()
    assert (strict.actions == NOTHING).sum() >= (warm.actions == NOTHING).sum()


def test_cache_is_invalidated_when_the_dictionary_changes(tmp_path, channel_cfg):
    voice.build_voice_channel(channel_cfg(tmp_path), tmp_path)
    extra = tmp_path / "extra.toml"
    extra.write_text('[commands.stop]\nen = ["hold it"]\n', "utf-8")
    calls = []
    orig = Recognizer.decode

    def counting(self, *a, **k):
        calls.append(1)
        return orig(self, *a, **k)

    Recognizer.decode = counting
    try:
        voice.build_voice_channel(channel_cfg(tmp_path, dictionary=extra), tmp_path)
    finally:
        Recognizer.decode = orig
    assert len(calls) == 78  # every English clip decoded again with the new grammar


def test_relative_paths_resolve_against_the_experiment_folder(tmp_path):
    cfg = VoiceChannelConfig(corpus="clips", cache_dir="cache")
    with pytest.raises(UserError, match=str(tmp_path / "clips")):
        voice.build_voice_channel(cfg, tmp_path)


def test_config_rejects_bad_values_clearly():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="threshold"):
        VoiceChannelConfig(threshold=2)
    with pytest.raises(ValidationError, match="language"):
        VoiceChannelConfig(language="English!")
    with pytest.raises(ValidationError, match="extra"):
        VoiceChannelConfig(noise=3)
    assert VoiceChannelConfig.model_validate({"kind": "voice", "snr_db": 20}).snr_db == 20


def test_misheard_and_rejected_advice_arrive_at_the_predicted_rates(tmp_path, channel_cfg):
    """Driven through the engine, the channel mishears as often as its table says."""
    table = voice.build_voice_channel(channel_cfg(tmp_path, language="mix"), tmp_path).table()
    probs, _ = table.confusion()
    transitions = build_table(load_scenario("open"))
    rng = np.random.default_rng(11)
    q = rng.standard_normal((transitions.n_states, transitions.n_actions))
    run = run_agent(
        transitions, rng, 150, 200, QLearningConfig(),
        trainer=Trainer(q), channel=table, policy_shaping=0.5, reward_shaping=0.0,
    )  # fmt: skip
    conf = sum(ep.action_confusion for ep in run.episodes)
    intended = conf.sum(axis=1)
    assert intended.sum() == sum(ep.action_advice_intended for ep in run.episodes) > 2000
    n = len(probs)
    p_wrong = np.array([1 - probs[c, c] - probs[c, n] for c in range(n)])
    p_none = probs[:, n]
    observed_wrong = sum(ep.action_advice_different for ep in run.episodes)
    observed_none = intended.sum() - sum(ep.action_advice_delivered for ep in run.episodes)
    for observed, p in ((observed_wrong, p_wrong), (observed_none, p_none)):
        expected = float(intended @ p)
        sd = float(np.sqrt(intended @ (p * (1 - p))))
        assert abs(observed - expected) <= 4 * sd + 1, (observed, expected, sd)
    assert observed_wrong > 0  # the small corpus does mishear: the test compares real rates
    # per intended action, deliveries follow the table's rows (chi-square, generous bound)
    for c in np.flatnonzero(intended > 100):
        exp = intended[c] * probs[c]
        mask = exp > 0
        chi2 = float((((conf[c] - exp)[mask]) ** 2 / exp[mask]).sum())
        assert chi2 < 40, (c, conf[c], exp)
        assert conf[c][~mask].sum() == 0  # never a delivery the table cannot give


def test_loading_the_config_imports_nothing_heavy():
    """The experiment runner validates configs without paying for the speech stack."""
    import subprocess
    import sys

    code = (
        "import sys, dronecoach.speech.config as c; c.VoiceChannelConfig(language='es');"
        "print(sorted(m for m in ('pocketsphinx', 'scipy', 'rapidfuzz', 'soundfile',"
        " 'matplotlib', 'espeakng_loader', 'dronecoach.channels.voice') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_voice_experiment_end_to_end(tmp_path, channel_cfg):
    """`dronecoach run` with the voice channel: real recordings, recogniser and matcher; the
    per-episode misheard/rejected counts add up to the run's confusion, and the report sets the
    run beside a direct-channel baseline with the same seeds."""
    import csv

    from dronecoach.cli import main

    exp = tmp_path / "voice.toml"
    exp.write_text(
        'name = "v"\nseed = 4\nscenarios = ["open"]\nagents = 3\nepisodes = 4\n'
        f'[channel]\nkind = "voice"\nlanguage = "mix"\ncorpus = "{channel_cfg(tmp_path).corpus}"\n'
        'recognizer = "pocketsphinx"\n'
        f'cache_dir = "{tmp_path / "cache"}"\n'
    )
    out = tmp_path / "run"
    assert main(["run", str(exp), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    advised = [r for r in rows if r["condition"] != "autonomous"]
    intended = sum(int(r["advice_intended"]) for r in advised)
    misheard = sum(int(r["advice_misheard"]) for r in advised)
    rejected = sum(int(r["advice_rejected"]) for r in advised)
    assert intended > 100 and 0 < misheard < intended / 2 and rejected < intended / 2
    assert all(int(r["advice_intended"]) == 0 for r in rows if r["condition"] == "autonomous")
    report = (out / "report.md").read_text()
    assert "## The advice channel: voice-mix-grammar-phoneme" in report
    assert "against the direct channel" in report
    assert (out / "channel_action.png").exists() and (out / "channel_vs_direct.png").exists()
    assert 'kind = "voice"' in (out / "config.toml").read_text()


def test_a_killed_corpus_build_leaves_nothing_behind_after_the_next_build(tmp_path, monkeypatch):
    """A cold channel build killed mid-synthesis leaves `corpus-*/.build-PID`; the next build
    removes it (its process is dead) but never the folder of a build still running."""
    import os
    import signal
    import subprocess
    import sys
    import time

    cache = tmp_path / "cache"
    code = (
        "from pathlib import Path; from dronecoach.channels.voice import load_clips;"
        "from dronecoach.speech.config import VoiceChannelConfig as C;"
        "from dronecoach.speech.dictionary import load_dictionary as L;"
        f"load_clips(C(cache_dir={str(cache)!r}), Path('.'), L())"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.time() + 60
    while not list(cache.glob("corpus-*/.build-*/snr40/en/*/*.wav")) and time.time() < deadline:
        time.sleep(0.1)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    (stale,) = cache.glob("corpus-*/.build-*")
    assert stale.name == f".build-{proc.pid}"
    running = stale.parent / f".build-{os.getppid()}"  # a live process's build: kept
    running.mkdir()
    seen = []

    def next_build(tmp, *a, **k):  # the next cold build, stopped as soon as it starts
        seen.append(sorted(p.name for p in stale.parent.glob(".build-*")))
        raise KeyboardInterrupt

    monkeypatch.setattr(voice, "build_corpus", next_build)
    with pytest.raises(KeyboardInterrupt):
        voice.load_clips(VoiceChannelConfig(cache_dir=cache), tmp_path, load_dictionary())
    assert seen == [[running.name]]  # the dead build was gone before the new one began
    assert not stale.exists() and running.exists()
    assert voice.remove_stale_builds(stale.parent) == []
