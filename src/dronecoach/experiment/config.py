"""Experiment configuration: TOML files validated into one pydantic model.

Every mistake is reported as a `ConfigError` that names the field, says what was wrong and what
is allowed. `load_config("paper")` gives the built-in preset of the paper.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import tomli_w
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from dronecoach.backends import Backend
from dronecoach.core.grid import SCENARIOS, load_scenario
from dronecoach.core.rewards import EnvRewards, ShapingRewards
from dronecoach.core.transitions import DEFAULT_MAX_STEPS
from dronecoach.errors import UserError
from dronecoach.physics import WIND_LEVELS
from dronecoach.presets import PRESETS
from dronecoach.speech.config import VoiceChannelConfig

Probability = Annotated[float, Field(ge=0.0, le=1.0)]


class ConfigError(UserError):
    """An experiment file that does not validate."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class AgentConfig(_Strict):
    """Q-learning hyper-parameters (see `dronecoach.learning.qlearning.QLearningConfig`)."""

    alpha: float = Field(0.1, gt=0.0, le=1.0)
    gamma: float = Field(0.95, ge=0.0, le=1.0)
    epsilon: Probability = 0.1
    q_init: float = 0.0


class TrainerConfig(_Strict):
    """Who advises: the best autonomous agent of the same scenario, or Q-tables from files."""

    source: Literal["best_autonomous", "files"] = "best_autonomous"
    files: dict[str, Path] = Field(default_factory=dict)
    judge: Literal["outcome", "q_values"] = "outcome"
    availability: Probability = 1.0
    accuracy: Probability = 1.0


class ConditionConfig(_Strict):
    """One experimental condition: advice probabilities L_a (policy) and L_rho (reward)."""

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$")
    policy_shaping: Probability = 0.0
    reward_shaping: Probability = 0.0

    @property
    def advised(self) -> bool:
        return self.policy_shaping > 0 or self.reward_shaping > 0


class DirectChannelConfig(_Strict):
    """Lossless advice: the agent gets exactly what the trainer meant."""

    kind: Literal["direct"] = "direct"


class RewardsConfig(_Strict):
    """Environment rewards per outcome."""

    collision: float = EnvRewards.collision
    further: float = EnvRewards.further
    closer: float = EnvRewards.closer
    target: float = EnvRewards.target

    def scheme(self) -> EnvRewards:
        return EnvRewards(**self.model_dump())


class ShapingConfig(_Strict):
    """Rewards that replace the environment's when the trainer evaluates a step."""

    very_bad: float = ShapingRewards.very_bad
    bad: float = ShapingRewards.bad
    well: float = ShapingRewards.well
    perfect: float = ShapingRewards.perfect

    def scheme(self) -> ShapingRewards:
        return ShapingRewards(**self.model_dump())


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


class ExperimentConfig(_Strict):
    """A whole experiment: scenarios x conditions x agents x episodes, from one root seed."""

    name: str = "experiment"
    seed: int = Field(0, ge=0)
    scenarios: list[str] = Field(default_factory=lambda: list(SCENARIOS), min_length=1)
    agents: int = Field(20, ge=1)
    episodes: int = Field(20, ge=1)
    max_steps: int = Field(DEFAULT_MAX_STEPS, ge=1)
    backend: Backend = "grid"
    physics: PhysicsConfig = PhysicsConfig()
    agent: AgentConfig = AgentConfig()
    trainer: TrainerConfig = TrainerConfig()
    channel: ChannelConfig = DirectChannelConfig()
    rewards: RewardsConfig = RewardsConfig()
    shaping: ShapingConfig = ShapingConfig()
    conditions: list[ConditionConfig] = Field(default_factory=paper_conditions, min_length=1)

    @field_validator("scenarios")
    @classmethod
    def _known_scenarios(cls, value: list[str]) -> list[str]:
        labels = []
        for scenario in value:
            try:
                labels.append(load_scenario(scenario).name)
            except UserError as exc:
                raise ValueError(str(exc)) from None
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
        names = [c.name for c in self.conditions]
        if len(set(names)) != len(names):
            raise ValueError(f"condition names must be unique, got {names}")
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
        return data

    def to_toml(self) -> str:
        """The fully resolved config, loadable again with `parse_config` (unset options left out)."""
        return tomli_w.dumps(self.model_dump(mode="json", exclude_none=True))


def _describe(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str] | None:
    """Allowed keys at `loc` (the parent of an unknown key), walking nested models."""
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        field = getattr(current, "model_fields", {}).get(part)
        if field is None:
            return None
        annotation = field.annotation
        args = getattr(annotation, "__args__", ())
        candidates = [annotation, *args]
        current = next(
            (c for c in candidates if isinstance(c, type) and issubclass(c, BaseModel)), None
        )
        if current is None:
            return None
    return sorted(getattr(current, "model_fields", {}))


def _format(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid experiment config"]
    for err in exc.errors():
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        where = ".".join(str(p) for p in loc) or "(top level)"
        if err["type"] == "extra_forbidden":
            allowed = _describe(ExperimentConfig, loc[:-1])
            hint = f"; allowed here: {', '.join(allowed)}" if allowed else ""
            lines.append(f"  - unknown key '{where}'{hint}")
            continue
        msg = err["msg"].removeprefix("Value error, ")
        got = err.get("input")
        shown = "" if isinstance(got, dict | list) or got is None else f" (got {got!r})"
        lines.append(f"  - {where}: {msg}{shown}")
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

        if isinstance(data.get("scenarios"), list):
            data["scenarios"] = [resolve(s) for s in data["scenarios"]]
        trainer = data.get("trainer")
        if isinstance(trainer, dict) and isinstance(trainer.get("files"), dict):
            trainer = dict(trainer)
            # Keys name scenarios (resolved like `scenarios`); values are trainer files.
            trainer["files"] = {resolve(k): resolve(v) for k, v in trainer["files"].items()}
            data["trainer"] = trainer
        channel = data.get("channel")
        if isinstance(channel, dict):
            channel = dict(channel)
            for key in ("corpus", "dictionary", "cache_dir"):  # the voice channel's paths
                if key in channel:
                    channel[key] = resolve(channel[key])
            data["channel"] = channel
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
    if not path.exists():
        raise ConfigError(
            f"{path}: no such experiment file; give a TOML file or a preset ({', '.join(PRESETS)})"
        )
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return parse_config(data, source=str(path), base_dir=path.parent.resolve())
