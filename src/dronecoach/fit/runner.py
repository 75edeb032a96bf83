"""`dronecoach fit`: a sweep over the paper's unstated choices, scored against its Table.

A fit file is a sweep file (`base`, `[axes]` of config fields such as `max_steps`,
`world.slip`, `world.stall`, `world.overshoot`, `world.transitions`, `agent.q_init`) plus the
`reading` of the paper's Table to fit (default `received/curve`, the one the run report
judges right) and `time_weight`. Every *setting* (combination of axis values) runs the whole
protocol: the paper's four conditions in every scenario of the base, `agents` agents each,
trainers picked from a pool of the same size, so a setting's numbers equal a
`dronecoach run` of that config. The runs go through `dronecoach.sweep` (any executor, Ray
included; resumable), and each setting is scored by `dronecoach.fit.score`.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from dronecoach.errors import UserError
from dronecoach.experiment.config import read_toml
from dronecoach.experiment.readings import (
    PAPER_CONDITIONS,
    READINGS,
    CellStatistics,
    Reading,
    cell_statistics,
    verdicts,
)
from dronecoach.fit.score import FitScore, score_setting
from dronecoach.learning.qlearning import STATS
from dronecoach.sweep.spec import Plan, SweepSpec, _set_path, axis_value_label, expand
from dronecoach.sweep.store import Store

FIT_EXCLUDED = ("scenario", "condition", "policy_shaping", "reward_shaping")


class FitSpec(BaseModel):
    """A fit file as written."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = "fit"
    base: str | dict[str, Any] = "paper"
    reading: str = "received/curve"
    time_weight: float = Field(1.0, ge=0.0)
    axes: dict[str, Any] = Field(default_factory=dict)


@dataclass
class Setting:
    """One combination of fitted axis values, its cells' statistics and its score."""

    values: dict[str, Any]
    cells: dict[tuple[str, str], CellStatistics]
    steps: dict[tuple[str, str], np.ndarray]
    score: FitScore


def parse_reading(text: str) -> Reading:
    for r in READINGS:
        if r.short == text:
            return r
    raise UserError(f"unknown reading {text!r}; one of {', '.join(r.short for r in READINGS)}")


def load_fit(path: str | Path) -> tuple[FitSpec, Plan]:
    """Read a fit file and expand it into the sweep that runs it."""
    path = Path(path)
    data = read_toml(path, "fit file", UserError)
    return parse_fit(data, str(path), path.parent.resolve())


def parse_fit(data: dict[str, Any], source: str, base_dir: Path) -> tuple[FitSpec, Plan]:
    try:
        spec = FitSpec.model_validate(data)
    except ValidationError as exc:
        lines = [f"{source}: invalid fit file"]
        lines += [f"  - {'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()]
        raise UserError("\n".join(lines)) from None
    parse_reading(spec.reading)
    bad = [a for a in spec.axes if a.partition(".")[0] in FIT_EXCLUDED]
    if bad:
        raise UserError(
            f"{source}: a fit always runs the paper's conditions in every scenario of its "
            f"base; drop the axes {', '.join(bad)}"
        )
    from dronecoach.sweep.spec import _load_base

    base = _load_base(spec.base, base_dir)
    missing = [c for c in PAPER_CONDITIONS if c not in [x["name"] for x in base["conditions"]]]
    if missing:
        raise UserError(f"{source}: the base lacks the paper's conditions {', '.join(missing)}")
    sweep = SweepSpec(
        name=spec.name,
        seeds=base["agents"],
        trainer_pool=base["agents"],
        base=base,
        axes={**spec.axes, "scenario": base["scenarios"], "condition": list(PAPER_CONDITIONS)},
    )
    return spec, expand(sweep, source, base_dir)


def fit_spec_text(spec: FitSpec, plan: Plan) -> str:
    """What a fit folder is made from (its fit.toml): the fit's own keys and the resolved sweep
    it runs, headed by the sweep's fingerprint. A folder holding another is refused."""
    from dronecoach.sweep.folder import resolved_toml

    own = tomli_w.dumps({"reading": spec.reading, "time_weight": spec.time_weight})
    return resolved_toml(plan) + "\n# the fit\n" + own


def fitted_axes(plan: Plan) -> list[str]:
    return [a for a in plan.axes if a not in FIT_EXCLUDED]


def collect(
    plan: Plan,
    store: Store,
    spec: FitSpec,
    target: dict[tuple[str, str], tuple[float, float]] | None = None,
) -> list[Setting]:
    """Every setting's statistics and score from the store, best first (settings with a
    missing or failed run are left out). `target` replaces the paper's Table (tests)."""
    from dronecoach.experiment.report import PAPER_TABLE

    reading = parse_reading(spec.reading)
    axes = fitted_axes(plan)
    # Runs by setting, then one setting at a time from the store (episodes decoded straight
    # into arrays, no Q-tables loaded): memory holds one setting's episodes, not the fit's.
    runs_of: dict[str, list] = {}
    values: dict[str, dict[str, Any]] = {}
    for run in plan.runs:
        cell = dict(run.cell)
        setting = {a: cell[a] for a in axes}
        sid = json.dumps(setting, sort_keys=True, default=str)
        values[sid] = setting
        runs_of.setdefault(sid, []).append(run)
    settings = []
    for sid, runs in runs_of.items():
        stored = store.get((r.key for r in runs), with_q=False)
        if any(r.key not in stored or not stored[r.key].ok for r in runs):
            continue  # a missing or failed run: the setting is left out
        cells: dict[tuple[str, str], list] = {}
        for run in runs:
            cell = dict(run.cell)
            key = (axis_value_label("scenario", cell["scenario"]), cell["condition"])
            cells.setdefault(key, []).append((run.replicate, stored[run.key].episode_stats()))
        del stored
        stats, steps = {}, {}
        for key, reps in cells.items():
            reps.sort(key=lambda r: r[0])
            table = np.array([t for _, t in reps]).reshape(len(reps), -1, len(STATS))
            env = table[:, :, _RETURN].copy()
            received = table[:, :, _RECEIVED].copy()
            stats[key] = cell_statistics(*key, env, received)
            steps[key] = table[:, :, _STEPS].astype(np.int64)
        score = score_setting(stats, steps, target or PAPER_TABLE, reading, spec.time_weight)
        settings.append(Setting(values[sid], stats, steps, score))
    settings.sort(key=lambda s: s.score.score)
    return settings


_RETURN, _RECEIVED, _STEPS = (STATS.index(n) for n in ("env_return", "received_return", "steps"))


def fitted_config(plan: Plan, setting: Setting, name: str = "paper-fitted") -> dict[str, Any]:
    """The base experiment with the setting's values: the fitted preset."""
    data = copy.deepcopy(plan.base.model_dump(mode="json", exclude_none=True))
    for path, value in setting.values.items():
        _set_path(data, path, value)
    data["name"] = name
    return data


def sensitivity(plan: Plan, settings: list[Setting]) -> dict[str, list[tuple[Any, float]]]:
    """Per fitted axis: the best score reachable with the axis held at each of its values."""
    out = {}
    for axis in fitted_axes(plan):
        rows = []
        for value in plan.axes[axis]:
            scores = [s.score.score for s in settings if s.values[axis] == value]
            rows.append((value, min(scores) if scores else float("nan")))
        out[axis] = rows
    return out


def claims_at(setting: Setting, reading: Reading) -> list:
    return verdicts(setting.cells, [reading])


def write_preset(path: Path, data: dict[str, Any], comment: str) -> None:
    lines = [f"# {line}" if line else "#" for line in comment.splitlines()]
    path.write_text("\n".join(lines) + "\n" + tomli_w.dumps(data))


__all__ = [
    "FitSpec",
    "Setting",
    "claims_at",
    "collect",
    "fit_spec_text",
    "fitted_config",
    "load_fit",
    "parse_fit",
    "sensitivity",
    "write_preset",
]
