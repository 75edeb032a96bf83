"""Experiment configuration: TOML files validated into one pydantic model.

Every mistake is reported as a `ConfigError` that names the field, says what was wrong and what
is allowed. `load_config("paper")` gives the built-in preset of the paper.
"""

from __future__ import annotations

import dataclasses
import itertools
import tomllib
import typing
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import tomli_w
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from dronecoach.backends import Backend
from dronecoach.core.grid import PAPER_SCENARIOS, SCENARIOS, load_scenario
from dronecoach.core.rewards import EnvRewards, ShapingRewards
from dronecoach.core.transitions import DEFAULT_MAX_STEPS
from dronecoach.errors import UserError
from dronecoach.learning.judges import Judge
from dronecoach.learning.qlearning import QLearningConfig
from dronecoach.physics import WIND_LEVELS
from dronecoach.presets import PRESETS
from dronecoach.speech.config import VoiceChannelConfig

Probability = Annotated[float, Field(ge=0.0, le=1.0)]


class ConfigError(UserError):
    """An experiment file that does not validate."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TrainerConfig(_Strict):
    """Who advises: the best autonomous agent of the same scenario, or Q-tables from files."""

    source: Literal["best_autonomous", "files"] = "best_autonomous"
    files: dict[str, Path] = Field(default_factory=dict)
    judge: Judge = "outcome"
    availability: Probability = 1.0
    accuracy: Probability = 1.0
    # What a wrong evaluation is (with accuracy < 1): any other class, uniformly (the paper's
    # setting, so "very bad" may become "perfect"), or "adjacent": one grade off.
    wrong_evaluation: Literal["uniform", "adjacent"] = "uniform"


class RampSchedule(_Strict):
    """Advice probability changing linearly from `start` to `end`: over the episodes (first to
    last) or, with `steps`, over the agent's first `steps` steps (then `end`)."""

    start: Probability
    end: Probability
    steps: int | None = Field(None, ge=1)


class SchedulePart(_Strict):
    """A constant advice probability over episodes [from, to] (0-based, both included)."""

    episodes: tuple[Annotated[int, Field(ge=0)], Annotated[int, Field(ge=0)]]
    value: Probability

    @model_validator(mode="after")
    def _ordered(self) -> SchedulePart:
        if self.episodes[0] > self.episodes[1]:
            raise ValueError(f"episodes = {list(self.episodes)}: from must not exceed to")
        return self


def _schedule_kind(value: Any) -> str:
    if isinstance(value, dict | RampSchedule):
        return "ramp"
    return "parts" if isinstance(value, list) else "constant"


# A constant (the paper), a linear ramp, or piecewise parts (episodes no part covers get 0).
Schedule = Annotated[
    Annotated[float, Field(ge=0.0, le=1.0), Tag("constant")]
    | Annotated[RampSchedule, Tag("ramp")]
    | Annotated[list[SchedulePart], Tag("parts")],
    Discriminator(_schedule_kind),
]


def schedule_peak(schedule: Schedule) -> float:
    """The largest advice probability a schedule ever gives."""
    if isinstance(schedule, RampSchedule):
        return max(schedule.start, schedule.end)
    if isinstance(schedule, list):
        return max((p.value for p in schedule), default=0.0)
    return float(schedule)


def schedule_last_episode(schedule: Schedule) -> int:
    """The last episode a schedule names (-1 when it names none)."""
    return max((p.episodes[1] for p in schedule), default=-1) if isinstance(schedule, list) else -1


class ConditionConfig(_Strict):
    """One experimental condition: advice probabilities L_a (policy) and L_rho (reward), each a
    constant or a schedule over the stages of learning."""

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$")
    policy_shaping: Schedule = 0.0
    reward_shaping: Schedule = 0.0

    @field_validator("policy_shaping", "reward_shaping")
    @classmethod
    def _parts_apart(cls, value: Schedule) -> Schedule:
        if isinstance(value, list):
            spans = sorted(p.episodes for p in value)
            for (a0, a1), (b0, b1) in itertools.pairwise(spans):
                if b0 <= a1:
                    raise ValueError(f"parts {[a0, a1]} and {[b0, b1]} overlap")
        return value

    @property
    def advised(self) -> bool:
        return schedule_peak(self.policy_shaping) > 0 or schedule_peak(self.reward_shaping) > 0


class WorldConfig(_Strict):
    """The grid world's dynamics: the paper's exact moves (all 0), actuation noise of moves,
    or a measured outcome distribution (`dronecoach calibrate`), one per scenario or one file
    for every scenario. See `dronecoach.core.transitions.with_noise`."""

    slip: Probability = 0.0
    stall: Probability = 0.0
    overshoot: Probability = 0.0
    transitions: Path | dict[str, Path] | None = None

    @model_validator(mode="after")
    def _one_model(self) -> WorldConfig:
        if self.slip + self.stall + self.overshoot > 1:
            raise ValueError(
                f"slip + stall + overshoot = {self.slip + self.stall + self.overshoot:g} is a "
                "probability and must not exceed 1"
            )
        if self.transitions is not None and self.noisy:
            raise ValueError(
                "give either a measured distribution (transitions) or the noise model "
                "(slip, stall, overshoot), not both"
            )
        return self

    @property
    def noisy(self) -> bool:
        return bool(self.slip or self.stall or self.overshoot)

    @property
    def stochastic(self) -> bool:
        return self.noisy or self.transitions is not None

    def file_for(self, scenario: str) -> Path | None:
        """The transition file of a scenario (as named in `scenarios`), if any."""
        if isinstance(self.transitions, dict):
            return self.transitions.get(scenario)
        return self.transitions


class DirectChannelConfig(_Strict):
    """Lossless advice: the agent gets exactly what the trainer meant."""

    kind: Literal["direct"] = "direct"


def paper_conditions(p: float = 0.15) -> list[ConditionConfig]:
    """The paper's four conditions with advice probability p."""
    return [
        ConditionConfig(name="autonomous"),
        ConditionConfig(name="policy_shaping", policy_shaping=p),
        ConditionConfig(name="reward_shaping", reward_shaping=p),
        ConditionConfig(name="policy_and_reward_shaping", policy_shaping=p, reward_shaping=p),
    ]


class PhysicsConfig(_Strict):
    """The physics backend's flight conditions: a disturbance level (docs/physics.md)."""

    wind: Literal[WIND_LEVELS] = "calm"  # type: ignore[valid-type]


ChannelConfig = Annotated[DirectChannelConfig | VoiceChannelConfig, Field(discriminator="kind")]


_MAP_NAMES: dict[tuple[str, int, int], str] = {}


def _scenario_label(scenario: str) -> str:
    """The name a scenario is reported and seeded by. A built-in's is its own; a map file is
    parsed once per (path, mtime, size): a sweep validates thousands of configs naming the same
    few files, and parsing each again was most of its spec expansion."""
    if scenario in SCENARIOS:
        return scenario
    try:
        path = Path(scenario).resolve()
        st = path.stat()
    except OSError:
        return load_scenario(scenario).name  # its own clear error
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _MAP_NAMES:
        _MAP_NAMES[key] = load_scenario(scenario).name
    return _MAP_NAMES[key]


class ExperimentConfig(_Strict):
    """A whole experiment: scenarios x conditions x agents x episodes, from one root seed."""

    name: str = "experiment"
    seed: int = Field(0, ge=0)
    scenarios: list[str] = Field(default_factory=lambda: list(PAPER_SCENARIOS), min_length=1)
    agents: int = Field(20, ge=1)
    episodes: int = Field(20, ge=1)
    max_steps: int = Field(DEFAULT_MAX_STEPS, ge=1)
    backend: Backend = "grid"
    physics: PhysicsConfig = PhysicsConfig()
    agent: QLearningConfig = QLearningConfig()
    trainer: TrainerConfig = TrainerConfig()
    channel: ChannelConfig = DirectChannelConfig()
    rewards: EnvRewards = EnvRewards()
    shaping: ShapingRewards = ShapingRewards()
    world: WorldConfig = WorldConfig()
    conditions: list[ConditionConfig] = Field(default_factory=paper_conditions, min_length=1)
    # "paper": the report sets this run beside the paper's Table and claims even where its
    # conditions are not the paper's four (by default only the paper's protocol is).
    compare_to: Literal["paper"] | None = None

    @field_validator("conditions")
    @classmethod
    def _unique_conditions(cls, value: list[ConditionConfig]) -> list[ConditionConfig]:
        # A field check, so that it is reported with every other field's problems at once.
        names = [c.name for c in value]
        if len(set(names)) != len(names):
            raise ValueError(f"condition names must be unique, got {names}")
        return value

    @field_validator("scenarios")
    @classmethod
    def _known_scenarios(cls, value: list[str]) -> list[str]:
        labels = []
        for scenario in value:
            try:
                labels.append(_scenario_label(scenario))
            except UserError as exc:
                near = "" if "/" in scenario else did_you_mean(scenario, SCENARIOS)
                raise ValueError(f"{exc}{near}") from None
        if len(set(labels)) != len(labels):
            raise ValueError(
                f"scenarios are reported and seeded by name and these names repeat: {labels}; "
                "rename a map file"
            )
        return value

    @model_validator(mode="after")
    def _consistent(self) -> ExperimentConfig:
        if self.physics.wind != "calm" and self.backend != "physics":
            raise ValueError(
                f"physics.wind = {self.physics.wind!r} needs backend = 'physics'; for the grid, "
                f"calibrate the level (dronecoach calibrate --wind {self.physics.wind}) and use "
                "the file as [world] transitions"
            )
        for c in self.conditions:
            for kind in ("policy_shaping", "reward_shaping"):
                last = schedule_last_episode(getattr(c, kind))
                if last >= self.episodes:
                    raise ValueError(
                        f"condition {c.name!r}: {kind} names episode {last}, but episodes run "
                        f"0..{self.episodes - 1}"
                    )
        if self.world.stochastic and self.backend != "grid":
            raise ValueError(
                "[world] noise and transitions shape the grid world; the physics backend has "
                "its own disturbances (use backend 'grid', or drop [world])"
            )
        if isinstance(self.world.transitions, dict):
            missing = [s for s in self.scenarios if s not in self.world.transitions]
            if missing:
                raise ValueError(f"[world.transitions] has no file for {', '.join(missing)}")
        if any(c.advised for c in self.conditions):
            if self.trainer.source == "best_autonomous" and not any(
                not c.advised for c in self.conditions
            ):
                raise ValueError(
                    "trainer.source = 'best_autonomous' needs a condition without advice "
                    "(policy_shaping = reward_shaping = 0) to pick the trainer from; add one "
                    "or set trainer.source = 'files' with [trainer.files]"
                )
            if self.trainer.source == "files":
                missing = [s for s in self.scenarios if s not in self.trainer.files]
                if missing:
                    raise ValueError(
                        f"trainer.source = 'files' but [trainer.files] has no entry for "
                        f"{', '.join(missing)}"
                    )
        return self

    @model_serializer(mode="wrap")
    def _calm_physics_left_out(self, handler):
        # A calm [physics] table is left out of dumps, so resolved configs and sweep store
        # keys of every run without wind stay what they were before the table existed.
        data = handler(self)
        if isinstance(data, dict) and data.get("physics") == {"wind": "calm"}:
            data.pop("physics")
        if isinstance(data, dict) and data.get("compare_to", 0) is None:
            data.pop("compare_to")  # a report option: no store key changes for it
        trainer = data.get("trainer") if isinstance(data, dict) else None
        if isinstance(trainer, dict) and trainer.get("wrong_evaluation") == "uniform":
            trainer.pop("wrong_evaluation")  # the paper's setting keeps the keys it had
        return data

    def to_toml(self) -> str:
        """The fully resolved config, loadable again with `parse_config` (unset options left out)."""
        return tomli_w.dumps(self.model_dump(mode="json", exclude_none=True))


def _fields(kind: Any) -> dict[str, Any] | None:
    """Field name -> annotation of a pydantic model or a dataclass (the schemas here)."""
    if isinstance(kind, type) and issubclass(kind, BaseModel):
        return {name: f.annotation for name, f in kind.model_fields.items()}
    if dataclasses.is_dataclass(kind):
        hints = typing.get_type_hints(kind)
        return {f.name: hints[f.name] for f in dataclasses.fields(kind)}
    return None


def _in_file(loc: tuple[Any, ...]) -> tuple[tuple[Any, ...], Any]:
    """An error location as the path the user wrote, and the schema it ends in (or None).

    pydantic puts the tag of a discriminated union in the location (`channel.voice.languge`
    for `[channel] kind = "voice"`); that tag is not a key of the file, so it is dropped.
    """
    current: Any = ExperimentConfig
    shown: list[Any] = []
    parts = list(loc)
    while parts:
        part = parts.pop(0)
        shown.append(part)
        if isinstance(part, int) or current is None:
            continue
        annotation = (_fields(current) or {}).get(part)
        if annotation is None:
            current = None
            continue
        schemas = [c for c in (annotation, *typing.get_args(annotation)) if _fields(c) is not None]
        tag_field = getattr(getattr(current, "model_fields", {}).get(part), "discriminator", None)
        if tag_field and len(schemas) > 1 and parts:
            tag = parts.pop(0)  # the union member pydantic tried
            by_tag = {(_defaults(c) or {}).get(tag_field): c for c in schemas}
            current = by_tag.get(tag)
        else:
            current = schemas[0] if schemas else None
    return tuple(shown), current


def _defaults(kind: Any) -> dict[str, Any] | None:
    if isinstance(kind, type) and issubclass(kind, BaseModel):
        return {name: f.default for name, f in kind.model_fields.items()}
    return None


def _describe(loc: tuple[Any, ...]) -> list[str] | None:
    """Allowed keys at `loc` (the parent of an unknown key), walking nested schemas."""
    _, schema = _in_file(loc)
    return sorted(_fields(schema) or {}) if schema is not None else None


# The tags pydantic puts in a location for a schedule's kind: not keys of the file.
_SCHEDULE_TAGS = ("constant", "ramp", "parts")
_TYPES = {
    "int_parsing": "a whole number",
    "int_type": "a whole number",
    "int_from_float": "a whole number (no fraction)",
    "float_parsing": "a number",
    "float_type": "a number",
    "bool_parsing": "true or false",
    "bool_type": "true or false",
    "string_type": "text in quotes",
    "list_type": "a list [...]",
    "tuple_type": "a list [...]",
    "dict_type": "a table",
    "model_type": "a table",
    "dataclass_type": "a table",
    "model_attributes_type": "a table",
}


def did_you_mean(word: Any, choices: Any) -> str:
    """'; did you mean 'x'?' for the closest of choices (or nothing)."""
    close = _closest(word, choices)
    return f"; did you mean '{close}'?" if close else ""


def _closest(word: Any, choices: Any) -> str | None:
    import difflib

    choices = [str(c) for c in choices]
    close = difflib.get_close_matches(str(word), choices, n=1, cutoff=0.6)
    prefixed = [c for c in choices if str(word) and c.startswith(str(word))]
    return close[0] if close else (prefixed[0] if len(prefixed) == 1 else None)


def _quoted(text: str) -> list[str]:
    import re

    return re.findall(r"'([^']*)'", text)


def plain_error(err: dict[str, Any], where: str, siblings: list[str]) -> str:
    """One error in plain words: what was wrong, what is allowed, a did-you-mean."""
    kind, ctx, got = err["type"], err.get("ctx") or {}, err.get("input")
    shown = "" if isinstance(got, dict | list) or got is None else f" (got {got!r})"
    name = where.rsplit(".", 1)[-1]
    if kind == "union_tag_invalid":
        allowed = _quoted(str(ctx.get("expected_tags", "")))
        key = _quoted(str(ctx.get("discriminator", "")))
        key = key[0] if key else "kind"
        return (
            f"{where}.{key} = {ctx.get('tag')!r} is not one of {', '.join(allowed)}"
            + did_you_mean(ctx.get("tag"), allowed)
        )
    if kind == "literal_error":
        allowed = _quoted(str(ctx.get("expected", "")))
        return f"{where} = {got!r} is not one of {', '.join(allowed)}" + did_you_mean(got, allowed)
    if kind in ("less_than_equal", "less_than"):
        bound = ctx.get("le", ctx.get("lt"))
        word = "at most" if kind == "less_than_equal" else "below"
        extra = " (a probability)" if bound == 1 else ""
        return f"{where} must be {word} {bound:g}{extra}{shown}"
    if kind in ("greater_than_equal", "greater_than"):
        bound = ctx.get("ge", ctx.get("gt"))
        word = "at least" if kind == "greater_than_equal" else "above"
        return f"{where} must be {word} {bound:g}{shown}"
    if kind == "missing":
        return f"{where} is required here"
    if kind in ("too_short", "too_long"):
        return f"{where} needs at least {ctx.get('min_length', 1)} entry"
    if kind == "string_pattern_mismatch":
        return f"{where} may hold letters, digits, '_' and '-' only{shown}"
    if kind in _TYPES:
        hint = ""
        if _TYPES[kind] == "a table":
            hint = f" ([{where}] with its own keys)"
            near = _closest(name, [s for s in siblings if s != name])
            if near and not isinstance(got, dict | list):
                hint += f"; did you mean `{near} = {got!r}`?"
        return f"{where} must be {_TYPES[kind]}{hint}{shown if not hint else ''}"
    msg = err["msg"].removeprefix("Value error, ")
    return f"{where}: {msg}{shown}"


def _format(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid experiment config"]
    for err in exc.errors():
        raw = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        raw = tuple(
            p
            for i, p in enumerate(raw)
            if not (
                p in _SCHEDULE_TAGS and i and raw[i - 1] in ("policy_shaping", "reward_shaping")
            )
        )
        loc, _ = _in_file(raw)
        where = ".".join(str(p) for p in loc) or "(top level)"
        if err["type"] in ("extra_forbidden", "unexpected_keyword_argument"):
            allowed = _describe(raw[:-1])
            hint = f"; allowed here: {', '.join(allowed)}" if allowed else ""
            hint += did_you_mean(raw[-1], allowed or [])
            lines.append(f"  - unknown key '{where}'{hint}")
            continue
        lines.append(f"  - {plain_error(err, where, _describe(raw[:-1]) or [])}")
    return "\n".join(lines)


def parse_config(
    data: dict[str, Any], source: str = "<config>", base_dir: Path | None = None
) -> ExperimentConfig:
    """Validate a config mapping; relative paths (maps, trainer files, the voice channel's
    corpus, dictionary and cache) resolve against base_dir, the experiment file's folder."""
    if base_dir is not None:
        data = dict(data)

        def resolve(s: Any) -> Any:
            if not isinstance(s, str) or s in SCENARIOS or Path(s).is_absolute():
                return s
            return str(base_dir / s)

        def resolve_map(s: Any) -> Any:
            # A bare word that names no file beside the experiment stays as written, so its
            # error reads as the user wrote it (with a did-you-mean), not as a resolved path.
            bare = isinstance(s, str) and "/" not in s and not Path(s).suffix
            return s if bare and not (base_dir / s).exists() else resolve(s)

        if isinstance(data.get("scenarios"), list):
            data["scenarios"] = [resolve_map(s) for s in data["scenarios"]]
        trainer = data.get("trainer")
        if isinstance(trainer, dict) and isinstance(trainer.get("files"), dict):
            trainer = dict(trainer)
            # Keys name scenarios (resolved like `scenarios`); values are trainer files.
            trainer["files"] = {resolve(k): resolve(v) for k, v in trainer["files"].items()}
            data["trainer"] = trainer
        world = data.get("world")
        if isinstance(world, dict) and world.get("transitions") is not None:
            world = dict(world)
            files = world["transitions"]
            world["transitions"] = (
                {resolve(k): resolve(v) for k, v in files.items()}
                if isinstance(files, dict)
                else resolve(files)
            )
            data["world"] = world
        channel = data.get("channel")
        if isinstance(channel, dict):
            channel = dict(channel)
            for key in ("corpus", "dictionary", "cache_dir"):  # the voice channel's paths
                if key in channel:
                    channel[key] = resolve(channel[key])
            data["channel"] = channel
    if isinstance(data.get("deep"), dict):  # dronecoach.deep.config's schema
        raise ConfigError(f"{source}: a deep experiment ([deep]); only `dronecoach run` runs it")
    try:
        return ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format(exc, source)) from None


def load_config(name_or_path: str | Path) -> ExperimentConfig:
    """A built-in preset by name, or a TOML file."""
    if str(name_or_path) in PRESETS:
        text = resources.files("dronecoach.presets").joinpath(f"{name_or_path}.toml").read_text()
        return parse_config(tomllib.loads(text), source=f"preset {name_or_path}")
    path = Path(name_or_path)
    hint = f"give a TOML file or a preset ({', '.join(PRESETS)})"
    data = read_toml(path, f"experiment file; {hint}")
    return parse_config(data, source=str(path), base_dir=path.parent.resolve())


def read_toml(path: Path, what: str, error: type[UserError] = ConfigError) -> dict[str, Any]:
    """The table of a TOML file (experiment, sweep or fit file); `error` names what is wrong."""
    if not path.exists():
        raise error(f"{path}: no such {what}")
    if path.is_dir():
        raise error(f"{path} is a folder, not a file: no such {what}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None
