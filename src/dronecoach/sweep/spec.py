"""Sweep files: a base experiment plus axes to vary, expanded into runs.

A *run* is one agent's training for one combination of axis values (a *cell*) and one
replicate r (agent index r, 0 <= r < seeds). Each run has its own fully resolved
`ExperimentConfig` and is keyed by the hash of that config and r, so a result store can skip
what is done no matter which sweep (or which order) produced it.

Axes are dotted paths into the experiment config (`trainer.accuracy`, `agent.alpha`,
`episodes`, `backend`, `channel.<field>`, ...) plus four special names: `scenario` (one
scenario per run), `condition` (a condition name of the base), and `policy_shaping` /
`reward_shaping` (L_a / L_rho of the run's condition: numbers or whole schedules, e.g.
`{start = 0.3, end = 0.0}`; `policy_shaping.start`, `.end`, `.steps` vary one field of the
condition's ramp). Values are lists or ranges
`{start, stop, step}` (stop included when it falls on the grid) or `{start, stop, num}`.

Advised runs with `trainer.source = "best_autonomous"` get their trainer from a *trainer
pool*: `trainer_pool` autonomous agents of the same scenario and learning settings (the base's
first unadvised condition, agents 0..pool-1), the best one picked as `run_experiment` does.
Pool runs are stored and resumable like any run; runs that differ only in advice settings
share a pool.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from dronecoach.core.grid import SCENARIOS
from dronecoach.experiment.config import (
    PRESETS,
    ConditionConfig,
    ConfigError,
    ExperimentConfig,
    PhysicsConfig,
    WorldConfig,
    did_you_mean,
    load_config,
    parse_config,
    plain_error,
    read_toml,
)
from dronecoach.experiment.tasks import scenario_label

STORE_VERSION = 1
SPECIAL_AXES = ("scenario", "condition", "policy_shaping", "reward_shaping")
SCHEDULE_AXES = ("policy_shaping", "reward_shaping")
SCHEDULE_FIELDS = ("start", "end", "steps")
# Config fields a sweep sets itself; varying them directly would be ambiguous.
RESERVED_PATHS = {
    "scenarios": "use the axis 'scenario'",
    "conditions": "use the axes 'condition', 'policy_shaping', 'reward_shaping'",
    "agents": "set 'seeds' (replicates per cell) and 'trainer_pool'",
    "name": "the sweep's 'name' names it",
}
RANGE_KEYS = {"start", "stop", "step", "num"}
SWEEP_CONDITION = "sweep"


class SweepError(ConfigError):
    """A sweep file that does not validate."""


class SweepSpec(BaseModel):
    """The sweep file as written (axes not yet expanded)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = "sweep"
    seeds: int = Field(10, ge=1, description="replicates (agents) per cell")
    trainer_pool: int | None = Field(None, ge=1, description="default: the base's agents")
    chunk_size: int | None = Field(None, ge=1, description="runs per shipped chunk")
    base: str | dict[str, Any] = "paper"
    axes: dict[str, Any] = Field(default_factory=dict)


@dataclass(frozen=True)
class Run:
    """One agent's training: a cell, a replicate, its resolved config and its store key."""

    index: int
    cell: tuple[tuple[str, Any], ...]
    replicate: int
    config: ExperimentConfig
    condition: ConditionConfig
    key: str
    pool: str | None  # key of the trainer pool it needs, if any

    @property
    def scenario(self) -> str:
        return self.config.scenarios[0]


@dataclass(frozen=True)
class Pool:
    """The autonomous agents one trainer is picked from; `members` are their run keys."""

    key: str
    config: ExperimentConfig
    condition: ConditionConfig
    members: tuple[str, ...]

    @property
    def scenario(self) -> str:
        return self.config.scenarios[0]


@dataclass(frozen=True)
class Plan:
    """An expanded sweep: axes with their values, runs in cell-then-replicate order, pools."""

    spec: SweepSpec
    axes: dict[str, list[Any]]
    runs: list[Run]
    pools: dict[str, Pool]
    base: ExperimentConfig

    @property
    def cells(self) -> int:
        return math.prod(len(v) for v in self.axes.values())


def _hash(payload: Any) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _flatten_axes(axes: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """`trainer.accuracy = [...]` in TOML nests tables; turn them back into dotted names."""
    flat: dict[str, Any] = {}
    for name, value in axes.items():
        path = f"{prefix}{name}"
        scalars = isinstance(value, dict) and all(
            not isinstance(v, dict | list) for k, v in value.items() if k != "values"
        )
        if (
            isinstance(value, dict)
            and value
            and not (set(value) <= RANGE_KEYS | {"values"} and scalars)
        ):
            flat.update(_flatten_axes(value, f"{path}."))
        else:
            flat[path] = value
    return flat


def _expand_values(path: str, value: Any) -> list[Any]:
    """An axis's list of values, from a list, a range table or {values = [...]}."""
    where = f"axes.{path}"
    if isinstance(value, list):
        if not value:
            raise ValueError(f"{where}: needs at least one value")
        if len({json.dumps(v, sort_keys=True) for v in value}) != len(value):
            raise ValueError(f"{where}: a value is listed twice ({value})")
        return value
    if isinstance(value, dict) and set(value) == {"values"}:
        return _expand_values(path, value["values"])
    if isinstance(value, dict):
        unknown = set(value) - RANGE_KEYS
        if unknown or "start" not in value or "stop" not in value:
            raise ValueError(
                f"{where}: a range needs start, stop and one of step or num "
                f"(got keys {', '.join(sorted(value))})"
            )
        nums = {k: v for k, v in value.items() if k in RANGE_KEYS}
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in nums.values()):
            raise ValueError(f"{where}: range bounds must be numbers (got {value})")
        start, stop = value["start"], value["stop"]
        if ("step" in value) == ("num" in value):
            raise ValueError(f"{where}: give exactly one of step or num (got {value})")
        if "num" in value:
            num = value["num"]
            if not isinstance(num, int) or num < 1:
                raise ValueError(f"{where}: num must be a whole number >= 1 (got {num!r})")
            if num == 1:
                return [start]
            return [round(start + (stop - start) * i / (num - 1), 10) for i in range(num)]
        step = value["step"]
        if step == 0 or (stop - start) * step < 0:
            raise ValueError(f"{where}: step {step} never gets from {start} to {stop}")
        count = math.floor((stop - start) / step + 1e-9) + 1
        integral = all(isinstance(v, int) for v in (start, stop, step))
        return [start + i * step if integral else round(start + i * step, 10) for i in range(count)]
    raise ValueError(
        f"{where}: give a list of values or a range {{start, stop, step}} (got {value!r})"
    )


def _models(annotation: Any) -> list[type]:
    """The config tables an annotation can hold: pydantic models and dataclasses (such as
    `[agent]` = QLearningConfig), unions and Annotated unwrapped."""
    if isinstance(annotation, type) and (
        issubclass(annotation, BaseModel) or dataclasses.is_dataclass(annotation)
    ):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models(arg)]


def _table_fields(model: type) -> dict[str, Any]:
    """Field name -> annotation of a config table."""
    if dataclasses.is_dataclass(model):
        hints = typing.get_type_hints(model)
        return {f.name: hints[f.name] for f in dataclasses.fields(model)}
    return {name: f.annotation for name, f in model.model_fields.items()}


def _fields_at(parts: list[str]) -> list[str] | None:
    """Field names under a dotted prefix of ExperimentConfig (union members merged, so
    `channel.<field>` works for every channel kind); None where the prefix is a leaf."""
    models: list[type] = [ExperimentConfig]
    for part in parts:
        models = [
            m
            for model in models
            if part in _table_fields(model)
            for m in _models(_table_fields(model)[part])
        ]
        if not models:
            return None
    return sorted({name for model in models for name in _table_fields(model)})


def _check_path(path: str) -> None:
    """A dotted path must name a config field (hints list the allowed names, as configs do)."""
    if path in SPECIAL_AXES:
        return
    parts = path.split(".")
    if parts[0] in SCHEDULE_AXES:
        if len(parts) != 2 or parts[1] not in SCHEDULE_FIELDS:
            raise ValueError(
                f"axes.{path}: a schedule axis is '{parts[0]}' (whole values) or "
                f"'{parts[0]}.<{'|'.join(SCHEDULE_FIELDS)}>' (one field of its ramp)"
            )
        return
    if parts[0] in RESERVED_PATHS:
        raise ValueError(f"axes.{path}: not an axis; {RESERVED_PATHS[parts[0]]}")
    for depth in range(len(parts)):
        allowed = _fields_at(parts[:depth])
        if allowed is None:
            raise ValueError(f"axes.{path}: '{'.'.join(parts[:depth])}' has no fields")
        if parts[depth] not in allowed:
            if depth == 0:
                allowed = sorted(set(allowed) - set(RESERVED_PATHS)) + list(SPECIAL_AXES)
            raise ValueError(
                f"axes.{path}: unknown config field '{parts[depth]}'; allowed: {', '.join(allowed)}"
            )


def _set_path(data: dict[str, Any], path: str, value: Any) -> None:
    node = data
    parts = path.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        node[part] = dict(child) if isinstance(child, dict) else {}
        node = node[part]
    node[parts[-1]] = value


def _load_base(base: str | dict[str, Any], base_dir: Path) -> dict[str, Any]:
    """The base experiment as a dict of fields (preset name, path, or inline table)."""
    if isinstance(base, dict):
        config = parse_config(base, source="sweep base", base_dir=base_dir)
    elif base in PRESETS:
        config = load_config(base)
    else:
        path = Path(base)
        config = load_config(path if path.is_absolute() else base_dir / path)
    return config.model_dump(mode="json")


def _format_spec_error(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid sweep file"]
    for err in exc.errors():
        where = ".".join(str(p) for p in err["loc"]) or "(top level)"
        if err["type"] == "extra_forbidden":
            lines.append(
                f"  - unknown key '{where}'; allowed here: {', '.join(SweepSpec.model_fields)}"
                + did_you_mean(err["loc"][-1], SweepSpec.model_fields)
            )
        else:
            lines.append(f"  - {plain_error(err, where, list(SweepSpec.model_fields))}")
    return "\n".join(lines)


def parse_sweep(
    data: dict[str, Any], source: str = "<sweep>", base_dir: Path | None = None
) -> Plan:
    """Validate a sweep mapping and expand it; every mistake is listed in one SweepError."""
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise SweepError(_format_spec_error(exc, source)) from None
    return expand(spec, source, base_dir or Path.cwd())


def load_sweep(path: str | Path) -> Plan:
    """Read and expand a sweep TOML file."""
    path = Path(path)
    data = read_toml(path, "sweep file", SweepError)
    return parse_sweep(data, source=str(path), base_dir=path.parent.resolve())


def _resolve(
    base: dict[str, Any], cell: dict[str, Any], pool_size: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run's config dict and condition dict for one cell (not validated yet)."""
    data = copy.deepcopy(base)
    conditions = {c["name"]: c for c in data["conditions"]}
    if "condition" in cell:
        cond = dict(conditions.get(cell["condition"], {"name": cell["condition"]}))
    elif any(p.partition(".")[0] in SCHEDULE_AXES for p in cell):
        cond = {"name": SWEEP_CONDITION, "policy_shaping": 0.0, "reward_shaping": 0.0}
    else:
        cond = dict(data["conditions"][0])
    for k in SCHEDULE_AXES:
        if k in cell:
            cond[k] = cell[k]
    for path, value in cell.items():
        kind, _, part = path.partition(".")
        if kind in SCHEDULE_AXES and part:
            current = cond.get(kind, 0.0)
            # A constant becomes the flat ramp it is, so one field of it can move.
            ramp = (
                dict(current) if isinstance(current, dict) else {"start": current, "end": current}
            )
            ramp[part] = value
            cond[kind] = ramp
    for path, value in cell.items():
        if path == "scenario":
            data["scenarios"] = [value]
        elif path not in SPECIAL_AXES and path.partition(".")[0] not in SCHEDULE_AXES:
            _set_path(data, path, value)
    data["agents"] = pool_size
    plain = [
        c for c in base["conditions"] if not c.get("policy_shaping") and not c.get("reward_shaping")
    ]
    pool_cond = plain[0] if plain else {"name": "autonomous"}
    try:
        advised = ConditionConfig.model_validate(cond).advised
    except ValidationError:  # reported with the axis value by _validate
        advised = bool(cond.get("policy_shaping")) or bool(cond.get("reward_shaping"))
    data["conditions"] = (
        [pool_cond, cond] if advised and cond["name"] != pool_cond["name"] else [cond]
    )
    return data, cond


def expand(spec: SweepSpec, source: str, base_dir: Path) -> Plan:
    """Axes x seeds -> runs (cell order = axes in file order, last axis fastest), and pools."""
    try:
        base = _load_base(spec.base, base_dir)
    except ConfigError as exc:
        raise SweepError(f"{source}: base experiment: {exc}") from None
    pool_size = spec.trainer_pool or base["agents"]
    axes, errors = _axes(spec, base, base_dir)
    if not errors:
        errors = _value_errors(axes, base, pool_size)
    if errors:
        raise SweepError("\n".join([f"{source}: invalid sweep file", *errors]))
    runs, pools = _runs(spec, axes, base, pool_size, source)
    return Plan(spec, axes, runs, pools, ExperimentConfig.model_validate(base))


def _axes(
    spec: SweepSpec, base: dict[str, Any], base_dir: Path
) -> tuple[dict[str, list[Any]], list[str]]:
    """The axes with their values (map files resolved against the sweep file), and errors."""
    errors: list[str] = []
    axes: dict[str, list[Any]] = {}
    for path, value in _flatten_axes(spec.axes).items():
        try:
            _check_path(path)
            axes[path] = _expand_values(path, value)
        except ValueError as exc:
            errors.append(f"  - {exc}")
    if "scenario" in axes:  # map files given relative to the sweep file
        axes["scenario"] = [
            str(base_dir / v)
            if isinstance(v, str) and v not in SCENARIOS and (base_dir / v).is_file()
            else v
            for v in axes["scenario"]
        ]
    if "world.transitions" in axes:  # transition files (calibrated winds) relative to the file

        def here(v: Any) -> Any:
            if isinstance(v, dict):
                return {k: here(x) for k, x in v.items()}
            relative = isinstance(v, str) and not Path(v).is_absolute()
            return str(base_dir / v) if relative else v

        axes["world.transitions"] = [here(v) for v in axes["world.transitions"]]
    if "condition" in axes:
        names = [c["name"] for c in base["conditions"]]
        bad = [v for v in axes["condition"] if v not in names]
        if bad:
            errors.append(f"  - axes.condition: {bad} not among the base's conditions {names}")
    if "scenario" not in axes and len(base["scenarios"]) > 1:
        axes = {"scenario": list(base["scenarios"]), **axes}
    return axes, errors


def _value_errors(axes: dict[str, list[Any]], base: dict[str, Any], pool_size: int) -> list[str]:
    """Each axis value alone against the base, so that errors name the value at fault (with the
    first scenario, as a run has one; cross-axis problems surface per cell in `_runs`)."""
    errors: list[str] = []
    first = {"scenario": axes["scenario"][0]} if "scenario" in axes else {}
    for path, values in axes.items():
        for value in values:
            data, _ = _resolve(base, {**first, path: value}, pool_size)
            for m in _validate(data):
                line = f"  - axes.{path} = {value!r}: {m}"
                if line not in errors:
                    errors.append(line)
    return errors


def _runs(
    spec: SweepSpec, axes: dict[str, list[Any]], base: dict[str, Any], pool_size: int, source: str
) -> tuple[list[Run], dict[str, Pool]]:
    """Every cell's runs (one per replicate) with their store keys, and the trainer pools."""
    runs: list[Run] = []
    pools: dict[str, Pool] = {}
    names = list(axes)
    cache: dict[str, ExperimentConfig] = {}
    for combo in itertools.product(*(axes[n] for n in names)):
        cell = dict(zip(names, combo, strict=True))
        data, cond_data = _resolve(base, cell, pool_size)
        text = json.dumps(data, sort_keys=True)
        if text not in cache:
            msg = _validate(data)
            if msg:
                shown = ", ".join(f"{k}={v!r}" for k, v in cell.items())
                lines = [f"{source}: invalid sweep cell ({shown})", *(f"  - {m}" for m in msg)]
                raise SweepError("\n".join(lines))
            cache[text] = ExperimentConfig.model_validate(data)
        config = cache[text]
        condition = next(c for c in config.conditions if c.name == cond_data["name"])
        pool_key = None
        if condition.advised and config.trainer.source == "best_autonomous":
            pool_key = _pool(config, pools)
        resolved = config.model_dump(mode="json")
        resolved.pop("name")
        if config.world == WorldConfig():
            resolved.pop("world")  # the paper's world keeps the store keys it always had
        if not condition.advised:
            # Nothing about advice reaches an unadvised run: such runs of cells that differ
            # only in advice settings are the same run (one key, trained once).
            for unused in ("trainer", "channel", "shaping", "conditions"):
                resolved.pop(unused)
        for r in range(spec.seeds):
            key = _hash(
                {"v": STORE_VERSION, "config": resolved, "condition": condition.name, "agent": r}
            )
            runs.append(Run(len(runs), tuple(cell.items()), r, config, condition, key, pool_key))
    return runs, pools


def _validate(data: dict[str, Any]) -> list[str]:
    """Problems of a resolved run config, one line each ([] when valid)."""
    problems = []
    if len(data.get("scenarios", [])) != 1:
        problems.append("a run has one scenario; add the axis 'scenario'")
    try:
        parse_config(data, source="run")
    except ConfigError as exc:
        problems.extend(line.strip().removeprefix("- ") for line in str(exc).splitlines()[1:])
    return problems


def _pool(config: ExperimentConfig, pools: dict[str, Pool]) -> str:
    """The key of the trainer pool this advised config needs (registered in pools)."""
    cond = next(c for c in config.conditions if not c.advised)
    relevant = config.model_dump(
        mode="json",
        include={
            "seed",
            "scenarios",
            "agents",
            "episodes",
            "max_steps",
            "backend",
            "agent",
            "rewards",
        },
    )
    if config.world != WorldConfig():
        relevant["world"] = config.world.model_dump(mode="json")
    if config.physics != PhysicsConfig():  # wind changes what the pool's agents learn
        relevant["physics"] = config.physics.model_dump(mode="json")
    key = _hash({"v": STORE_VERSION, "pool": relevant, "condition": cond.name})
    if key not in pools:
        members = tuple(
            _hash({"v": STORE_VERSION, "pool_member": key, "agent": i})
            for i in range(config.agents)
        )
        pool_config = config.model_copy(update={"conditions": [cond]})
        pools[key] = Pool(key, pool_config, cond, members)
    return key


def cell_label(cell: tuple[tuple[str, Any], ...]) -> dict[str, Any]:
    """Axis values of a cell as a dict; the scenario shown under its reported name, a
    schedule under its short label (see `axis_value_label`)."""
    return {k: axis_value_label(k, v) for k, v in cell}


def axis_value_label(axis: str, value: Any) -> Any:
    """How an axis value appears in tables and plots (hashable)."""
    if axis == "scenario":
        return scenario_label(value)
    if isinstance(value, dict | list):
        from dronecoach.learning.schedule import schedule_label

        return schedule_label(value)
    return value


__all__ = [
    "SPECIAL_AXES",
    "Plan",
    "Pool",
    "Run",
    "SweepError",
    "SweepSpec",
    "cell_label",
    "expand",
    "load_sweep",
    "parse_sweep",
]
