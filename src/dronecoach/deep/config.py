"""A deep experiment's file: the tabular experiment's top-level keys plus a `[deep]` table.

A TOML file (or preset) with a `[deep]` table selects the deep protocol of
`dronecoach.deep.experiment`; `dronecoach run` dispatches on it. The keys that mean the same
as in an experiment file keep their names (`name`, `seed`, `scenarios`, `agents`,
`conditions`); what only the deep protocol has lives in `[deep]`. Conditions are named from the
paper's four (`CONDITIONS`). Every unknown key is reported by name with the keys allowed there.
Validating needs pydantic, not torch.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import tomli_w
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from dronecoach.core.grid import SCENARIOS, GridMap, load_scenario
from dronecoach.errors import UserError
from dronecoach.experiment.config import (
    ChannelConfig,
    ConfigError,
    DirectChannelConfig,
    read_toml,
)
from dronecoach.presets import PRESETS

DEEP_EXTRA = "pip install 'dronecoach[deep]'"
ConditionName = Literal[
    "autonomous", "policy_shaping", "reward_shaping", "policy_and_reward_shaping"
]  # the keys of deep.experiment.CONDITIONS
TINY = "tiny"  # the built-in 3 x 3 map of deep-quick: start SW, exit NE
TINY_MAP = "..T\n...\nS..\n"


def grid_of(scenario: str) -> GridMap:
    """A scenario's map: "tiny", a built-in scenario or a map file."""
    if scenario == TINY:
        return GridMap.from_text(TINY_MAP, name=TINY)
    return load_scenario(scenario)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class DeepSettings(_Strict):
    """What only the deep protocol has: the agent, its training budget and evaluation, the
    episode's flight time, and the tabular agents the lifted trainer is chosen from."""

    # "dqn": Double DQN on the 9 discrete commands; "sac": SAC on the continuous Box (a
    # policy-shaping trainer's command is executed as its unit set-point, docs/deep.md).
    agent: Literal["dqn", "sac"] = "dqn"
    steps: int = Field(100_000, ge=1)  # env steps of training per agent
    eval_every: int = Field(5_000, ge=1)
    eval_episodes: int = Field(10, ge=1)
    # The network an agent ends with: the one of its best evaluation (latest among equals)
    # rather than the last; then tested on `test_episodes` held-out seeds (50000+: neither
    # trained on nor used to choose it). 0: no test.
    keep_best: bool = True
    test_episodes: int = Field(20, ge=0)
    level: float = Field(0.9, gt=0, le=1)  # the success rate "env steps to reach" is of
    time_limit: float = Field(60.0, gt=0)  # s of flight per episode
    trainer_agents: int = Field(20, ge=1)
    trainer_episodes: int = Field(50, ge=1)
    minutes: float | None = Field(None, gt=0)  # wall-clock cap per agent
    # Who advises: "lifted" (the best tabular agent, lifted to the flown state) or "deep"
    # (the best autonomous deep agent of the same scenario: highest mean return over its last
    # 20 training episodes, then the lowest spread; needs the "autonomous" condition).
    trainer: Literal["lifted", "deep"] = "lifted"
    judge: Literal["outcome", "q_values"] = "outcome"  # the lifted trainer's evaluations
    availability: float = Field(1.0, ge=0, le=1)  # the trainer's, as in [trainer] of a run
    accuracy: float = Field(1.0, ge=0, le=1)


class DeepExperimentConfig(_Strict):
    """A deep experiment: scenarios x conditions x agents, each agent `deep.steps` env steps."""

    name: str = "deep-experiment"
    seed: int = Field(2022, ge=0)
    scenarios: list[str] = Field(default_factory=lambda: list(SCENARIOS), min_length=1)
    agents: int = Field(10, ge=1)
    conditions: list[ConditionName] = Field(
        default_factory=lambda: list(ConditionName.__args__), min_length=1
    )
    # How advice reaches the agent: the tabular experiment's `[channel]` table (direct or
    # voice, the same keys); the voice channel is built once and shipped to every task.
    channel: ChannelConfig = DirectChannelConfig()
    deep: DeepSettings

    @model_validator(mode="after")
    def _deep_trainer_needs_autonomous(self) -> DeepExperimentConfig:
        if self.deep.trainer == "deep" and "autonomous" not in self.conditions:
            raise ValueError(
                'deep.trainer = "deep" picks the best autonomous agent: add "autonomous" '
                "to conditions"
            )
        return self

    @field_validator("conditions")
    @classmethod
    def _unique(cls, value: list[str]) -> list[str]:
        if len(set(value)) != len(value):
            raise ValueError(f"condition names must be unique, got {value}")
        return value

    @field_validator("scenarios")
    @classmethod
    def _known(cls, value: list[str]) -> list[str]:
        labels = []
        for scenario in value:
            try:
                labels.append(grid_of(scenario).name)
            except UserError as exc:
                raise ValueError(str(exc)) from None
        if len(set(labels)) != len(labels):
            raise ValueError(f"scenarios are named by their map and these repeat: {labels}")
        return value

    def to_toml(self) -> str:
        """The fully resolved config, loadable again (unset options left out)."""
        return tomli_w.dumps(self.model_dump(mode="json", exclude_none=True))


def is_deep(name_or_path: str | Path) -> bool:
    """Whether a preset or experiment file selects the deep protocol (has a `[deep]` table).
    A file that cannot be read is not deep: the tabular loader reports it."""
    try:
        return isinstance(_read(name_or_path)[0].get("deep"), dict)
    except (UserError, OSError):
        return False


def _read(name_or_path: str | Path) -> tuple[dict[str, Any], str, Path | None]:
    if str(name_or_path) in PRESETS:
        text = resources.files("dronecoach.presets").joinpath(f"{name_or_path}.toml").read_text()
        return tomllib.loads(text), f"preset {name_or_path}", None
    path = Path(name_or_path)
    return read_toml(path, "experiment file"), str(path), path.parent.resolve()


def load_deep_config(name_or_path: str | Path) -> DeepExperimentConfig:
    """A deep preset by name, or a TOML file with a `[deep]` table; map paths resolve against
    the file's folder (a voice channel's paths do when it is built, as a tabular run's)."""
    data, source, base_dir = _read(name_or_path)
    if base_dir is not None and isinstance(data.get("scenarios"), list):
        data = dict(data)
        data["scenarios"] = [
            s
            if not isinstance(s, str) or s in (*SCENARIOS, TINY) or Path(s).is_absolute()
            else str(base_dir / s)
            for s in data["scenarios"]
        ]
    return parse_deep_config(data, source)


def parse_deep_config(data: dict[str, Any], source: str = "<config>") -> DeepExperimentConfig:
    try:
        return DeepExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format(exc, source)) from None


def _format(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid deep experiment config"]
    for err in exc.errors():
        loc = err["loc"]
        where = ".".join(str(p) for p in loc) or "(top level)"
        if err["type"] == "extra_forbidden" and loc == ("deep", "channel"):
            lines.append(
                "  - unknown key 'deep.channel': the channel is the top-level [channel] table, "
                'as in a tabular experiment file (kind = "direct" or "voice")'
            )
            continue
        if err["type"] == "extra_forbidden":
            allowed = ", ".join(sorted(_schema_at(loc).model_fields))
            lines.append(f"  - unknown key '{where}'; allowed here: {allowed}")
            continue
        msg = err["msg"].removeprefix("Value error, ")
        got = err.get("input")
        shown = "" if isinstance(got, dict | list) or got is None else f" (got {got!r})"
        lines.append(f"  - {where}: {msg}{shown}")
    return "\n".join(lines)


def _schema_at(loc: tuple) -> type[BaseModel]:
    """The model whose keys are allowed at an unknown key's location."""
    if loc[:1] == ("deep",):
        return DeepSettings
    if loc[:1] == ("channel",) and len(loc) > 2:  # ("channel", kind, key): the union's member
        from dronecoach.speech.config import VoiceChannelConfig

        return VoiceChannelConfig if loc[1] == "voice" else DirectChannelConfig
    return DeepExperimentConfig
