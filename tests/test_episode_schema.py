"""One tidy per-episode table: a sweep's episodes.csv has the run folder's columns (after its
`run` and axis columns), and its numbers are the runs' own."""

from __future__ import annotations

import csv

from sweep_helpers import write_sweep

from dronecoach.experiment.results import EPISODE_COLUMNS
from dronecoach.parallel.local import SerialExecutor
from dronecoach.sweep.runner import run_sweep
from dronecoach.sweep.spec import load_sweep


def test_sweep_episodes_table_has_the_run_schema(tmp_path):
    plan = load_sweep(write_sweep(tmp_path))
    run_sweep(plan, tmp_path / "out", SerialExecutor(), progress=False)
    with (tmp_path / "out" / "episodes.csv").open() as f:
        table = list(csv.DictReader(f))
    with (tmp_path / "out" / "runs.csv").open() as f:
        runs = {r["run"]: r for r in csv.DictReader(f)}
    header = list(table[0])
    own = [c for c in EPISODE_COLUMNS if c != "wall_seconds"]
    assert header[0] == "run" and header[-len(own) :] == own
    episodes = plan.base.episodes
    assert len(table) == sum(r["status"] == "ok" for r in runs.values()) * episodes
    for run, r in runs.items():
        mine = [float(e["return"]) for e in table if e["run"] == run]
        assert abs(sum(mine) / len(mine) - float(r["mean_return"])) < 1e-9
        assert {e["agent"] for e in table if e["run"] == run} == {r["replicate"]}
