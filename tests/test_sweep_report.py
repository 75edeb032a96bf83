"""Sweep outputs: cells aggregate runs, the report has its figures, progress is shown."""

from __future__ import annotations

import csv
import io

import pytest
from rich.console import Console
from sweep_helpers import write_sweep

from dronecoach.experiment.results import mean_ci
from dronecoach.parallel.local import SerialExecutor
from dronecoach.sweep.runner import run_sweep
from dronecoach.sweep.spec import load_sweep


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    plan = load_sweep(write_sweep(tmp))
    buf = io.StringIO()
    console = Console(file=buf, force_terminal=True, width=160)
    summary = run_sweep(plan, tmp / "out", SerialExecutor(), progress=True, console=console)
    return plan, tmp / "out", summary, buf.getvalue()


def rows(path):
    with path.open() as f:
        return list(csv.DictReader(f))


def test_cells_aggregate_runs(swept):
    plan, out, _, _ = swept
    cells = rows(out / "cells.csv")
    runs = rows(out / "runs.csv")
    axes = list(plan.axes)
    assert list(cells[0])[: len(axes) + 6] == [
        *axes,
        "runs",
        "mean_return",
        "std_return",
        "ci95_low",
        "ci95_high",
        "mean_steps",
    ]
    assert len(cells) == plan.cells == 16 and len(runs) == 48
    for cell in cells:
        members = [r for r in runs if all(r[a] == cell[a] for a in axes)]
        assert int(cell["runs"]) == len(members) == 3
        mean, std, lo, hi = mean_ci([float(r["mean_return"]) for r in members])
        assert float(cell["mean_return"]) == pytest.approx(mean, rel=1e-12)
        assert float(cell["std_return"]) == pytest.approx(std, rel=1e-12)
        assert float(cell["ci95_low"]) == pytest.approx(lo, rel=1e-12)
        assert float(cell["ci95_high"]) == pytest.approx(hi, rel=1e-12)
        assert lo <= mean <= hi


def test_advice_changes_results(swept):
    """A sanity check that axes reach the runs: advice is given only where L_a or L_rho > 0."""
    _, out, _, _ = swept
    for r in rows(out / "runs.csv"):
        advised = float(r["policy_shaping"]) > 0 or float(r["reward_shaping"]) > 0
        assert (int(r["advice_intended"]) > 0) == advised


def test_report_and_figures(swept):
    _, out, summary, _ = swept
    report = (out / "report.md").read_text()
    for name in (
        "heatmap_mean_return.png",
        "heatmap_mean_steps.png",
        "line_policy_shaping.png",
        "line_reward_shaping.png",
        "line_trainer_accuracy.png",
    ):
        assert (out / name).stat().st_size > 5000
        assert f"]({name})" in report
    assert "## Best cells by mean return" in report and "## Trainers" in report
    assert summary.outputs["report"] == out / "report.md"
    assert len(rows(out / "trainers.csv")) == 2


def test_progress_shows_counts_rate_and_failures(swept):
    *_, shown = swept
    assert "50/50" in shown and "runs/s" in shown and "0 failed" in shown and "ETA" in shown
