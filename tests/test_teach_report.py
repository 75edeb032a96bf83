"""report.md of a taught session: its curve beside the paper's simulated conditions."""

from __future__ import annotations

import time

from dronecoach.teach.report import baseline_curves, simulated_baseline, write_report
from dronecoach.teach.session import open_session


def test_report_puts_the_taught_agent_beside_the_simulated_trainer(tmp_path):
    session = open_session("open", "grid", tmp_path, "en", seed=2, max_steps=40)
    session.start()
    try:
        session.advise("forward", "button")
        session.control("resume", speed=1000)
        t0 = time.monotonic()
        while session.snapshot()["episode"] < 3:
            assert time.monotonic() - t0 < 10
            time.sleep(0.01)
        session.control("pause")
    finally:
        session.close()
    baseline = simulated_baseline("open", agents=2, episodes=4)
    curves = baseline_curves(baseline)
    assert set(curves) == {
        "autonomous",
        "policy_shaping",
        "reward_shaping",
        "policy_and_reward_shaping",
    }
    assert all(len(v) == 4 for v in curves.values())
    text = write_report(session, baseline).read_text()
    assert (session.folder / "learning_curve.png").stat().st_size > 10_000
    for row in (
        "| taught by a person | 1 | ",
        "| autonomous | 2 | 4 |",
        "| policy and reward shaping |",
    ):
        assert row in text
    assert "| button | applied | 1 |" in text
    assert text.count("| no |") + text.count("| yes |") >= 3  # one row per taught episode
