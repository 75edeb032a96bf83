"""Trainers for the flying drone: what the advice wrappers ask for a state.

A flight trainer has `state(obs, info)` (what it reads of the step's state),
`advise_action(s, row, rate, channel)` and `advise_evaluation(s, a, outcome, row, rate,
channel)`, as `learning.trainer.Trainer` has; the wrappers call nothing else.

- `LiftedTrainer`: the tabular trainer lifted to continuous state. Its state is the cell under
  the drone's *estimated* position and the heading nearest to its yaw (`info["state"]` of
  UAVFlight-v0; the observation itself on the grid envs); its Q-table's greedy command there is
  its advice, and its evaluation of a step comes from the step's outcome class (judge
  "outcome") or its Q-values (judge "q_values").
- `PolicyTrainer`: any agent as trainer, from a greedy-action function of the observation
  (e.g. the best autonomous DQN): advises its greedy command; evaluates by the outcome class.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from dronecoach.core import draws
from dronecoach.core.actions import Action, Evaluation
from dronecoach.learning import algorithm
from dronecoach.learning.trainer import Advice, Trainer


class LiftedTrainer:
    """A tabular `Trainer` reading the cell and heading of a continuous state."""

    def __init__(self, trainer: Trainer):
        self.trainer = trainer

    def state(self, obs: Any, info: dict) -> int:
        return int(info["state"]) if "state" in info else int(obs)

    def advise_action(self, s, row, rate, channel) -> Advice | None:
        return self.trainer.advise_action(s, row, rate, channel)

    def advise_evaluation(self, s, a, outcome, row, rate, channel) -> Advice | None:
        return self.trainer.advise_evaluation(s, a, outcome, row, rate, channel)


@dataclass
class PolicyTrainer:
    """An agent as trainer: `greedy(obs)` gives its command; evaluations by outcome class.

    Availability and accuracy work as the tabular trainer's (the same draw slots).
    """

    greedy: Callable[[Any], int]
    availability: float = 1.0
    accuracy: float = 1.0

    def state(self, obs: Any, info: dict) -> Any:
        return obs

    def advise_action(self, s, row, rate, channel) -> Advice | None:
        if not algorithm.speaks(row, draws.POLICY, rate, self.availability):
            return None
        meant = int(self.greedy(s))
        said = int(algorithm.garble(row, draws.POLICY, self.accuracy, meant, len(Action)))
        return Advice(said, channel.deliver_action(said, row[draws.POLICY + draws.CHANNEL]))

    def advise_evaluation(self, s, a, outcome, row, rate, channel) -> Advice | None:
        if not algorithm.speaks(row, draws.REWARD, rate, self.availability):
            return None
        meant = int(outcome)  # the outcome class: collision very bad ... target perfect
        said = int(algorithm.garble(row, draws.REWARD, self.accuracy, meant, len(Evaluation)))
        return Advice(said, channel.deliver_evaluation(said, row[draws.REWARD + draws.CHANNEL]))


def as_flight_trainer(trainer):
    """A flight trainer as given, or a tabular `Trainer` lifted (`LiftedTrainer`)."""
    if isinstance(trainer, Trainer):
        return LiftedTrainer(trainer)
    for name in ("state", "advise_action", "advise_evaluation"):
        if not callable(getattr(trainer, name, None)):
            raise TypeError(f"a trainer needs a method {name}(); got {type(trainer).__name__}")
    return trainer
