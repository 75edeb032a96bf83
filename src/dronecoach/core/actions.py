"""Actions, headings, outcomes and evaluative classes, with the names used in files and outputs."""

from enum import IntEnum


class Action(IntEnum):
    """The nine UAV commands, in the paper's order (Table "Commands to control the UAV")."""

    UP = 0
    DOWN = 1
    RIGHT = 2
    LEFT = 3
    FORWARD = 4
    BACK = 5
    TURN_RIGHT = 6
    TURN_LEFT = 7
    STOP = 8


class Heading(IntEnum):
    """Compass heading of the drone; turning right adds one (clockwise)."""

    N = 0
    E = 1
    S = 2
    W = 3

    @property
    def vector(self) -> tuple[int, int]:
        """Unit cell step (dx, dy) of this heading; x grows east, y grows north."""
        return _HEADING_VECTORS[self]


_HEADING_VECTORS = {Heading.N: (0, 1), Heading.E: (1, 0), Heading.S: (0, -1), Heading.W: (-1, 0)}


class Outcome(IntEnum):
    """What a step did, as the environment's reward function sees it."""

    COLLISION = 0
    FURTHER = 1
    CLOSER = 2
    TARGET = 3


class Evaluation(IntEnum):
    """The trainer's evaluative classes (reward shaping); index k matches Outcome k."""

    VERY_BAD = 0
    BAD = 1
    WELL = 2
    PERFECT = 3


ACTION_NAMES: tuple[str, ...] = tuple(a.name.lower() for a in Action)
EVALUATION_NAMES: tuple[str, ...] = tuple(e.name.lower() for e in Evaluation)
OUTCOME_NAMES: tuple[str, ...] = tuple(o.name.lower() for o in Outcome)

# Body-fixed direction of each translational action, as quarter turns clockwise from the heading.
MOVE_OFFSETS: dict[Action, int] = {
    Action.FORWARD: 0,
    Action.RIGHT: 1,
    Action.BACK: 2,
    Action.LEFT: 3,
}
SENSOR_NAMES: tuple[str, ...] = ("front", "right", "back", "left")
