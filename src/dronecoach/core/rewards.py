"""Every reward value of the task in one place (paper, Table "Values of the reward function").

These dataclasses are also the schema of the experiment file's `[rewards]` and `[shaping]`
tables (pydantic validates them; `__pydantic_config__` forbids unknown keys).
"""

from dataclasses import astuple, dataclass
from typing import ClassVar


@dataclass(frozen=True)
class EnvRewards:
    """The environment's reward per outcome of a step."""

    __pydantic_config__: ClassVar[dict] = {"extra": "forbid"}

    collision: float = -20.0
    further: float = -1.0
    closer: float = 1.5
    target: float = 1000.0

    def by_outcome(self) -> tuple[float, float, float, float]:
        """Rewards indexed by `Outcome` (collision, further, closer, target)."""
        return astuple(self)


@dataclass(frozen=True)
class ShapingRewards:
    """The reward that replaces the environment's when the trainer evaluates a step."""

    __pydantic_config__: ClassVar[dict] = {"extra": "forbid"}

    very_bad: float = -10.0
    bad: float = -0.5
    well: float = 1.0
    perfect: float = 800.0

    def by_class(self) -> tuple[float, float, float, float]:
        """Rewards indexed by `Evaluation` (very bad, bad, well, perfect)."""
        return astuple(self)
