"""Small sweeps shared by the sweep tests (a few seconds each on 2 cores)."""

from __future__ import annotations

from pathlib import Path

TINY = """
name = "tiny"
seeds = 3
trainer_pool = 4

[base]
seed = 7
episodes = 5
scenarios = ["open", "pillars"]

[axes]
policy_shaping = [0.0, 0.5]
reward_shaping = {start = 0.0, stop = 0.5, step = 0.5}
trainer.accuracy = [0.5, 1.0]
"""
# 2 scenarios x 2 x 2 x 2 cells x 3 seeds = 48 runs, 42 distinct (unadvised cells share),
# plus 2 pools x 4 agents.


def write_sweep(tmp_path: Path, text: str = TINY, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def read(path: Path) -> str:
    return path.read_text()
