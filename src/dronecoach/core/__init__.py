"""The world's building blocks: actions, headings, outcomes, rewards, maps and the transition table."""

from dronecoach.core.actions import (
    ACTION_NAMES,
    EVALUATION_NAMES,
    Action,
    Evaluation,
    Heading,
    Outcome,
)
from dronecoach.core.grid import GridMap, MapError, load_scenario
from dronecoach.core.rewards import EnvRewards, ShapingRewards
from dronecoach.core.transitions import TransitionTable, build_table

__all__ = [
    "ACTION_NAMES",
    "EVALUATION_NAMES",
    "Action",
    "EnvRewards",
    "Evaluation",
    "GridMap",
    "Heading",
    "MapError",
    "Outcome",
    "ShapingRewards",
    "TransitionTable",
    "build_table",
    "load_scenario",
]
