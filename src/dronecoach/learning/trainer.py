"""The trainer: a previously trained agent that advises actions and evaluates steps.

Advice goes trainer -> channel -> agent. The trainer decides whether to speak (advice due with
probability L_a / L_rho, and the trainer there with probability `availability`), what it means
to say (its greedy action or its judgement; with probability 1 - `accuracy` a uniformly random
*other* one, or for evaluations with `wrong_evaluation = "adjacent"` a neighbouring grade),
and the channel decides what the agent hears.

Judges of a step (reward shaping):
- "outcome": collision -> very bad, further -> bad, closer -> well, target -> perfect.
- "q_values": from the trainer's own Q-values only: reaching the exit is perfect; an action
  among the trainer's greedy ones is well; one at or above the mean Q-value of the state is
  bad; one below it is very bad.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronecoach.core import draws
from dronecoach.core.actions import Action, Evaluation
from dronecoach.core.transitions import TransitionTable
from dronecoach.errors import UserError
from dronecoach.learning import algorithm
from dronecoach.learning.judges import JUDGES, Judge


@dataclass(frozen=True)
class Advice:
    """One piece of advice: what the trainer meant and what the agent got (None: nothing)."""

    intended: int
    delivered: int | None


@dataclass
class Trainer:
    """A Q-table that advises; see the module docstring."""

    q: np.ndarray
    judge: Judge = "outcome"
    availability: float = 1.0
    accuracy: float = 1.0
    wrong_evaluation: str = "uniform"  # or "adjacent": a wrong evaluation is one grade off

    @property
    def adjacent(self) -> bool:
        """Whether a wrong evaluation is a neighbouring class (else any other, uniformly)."""
        return self.wrong_evaluation == "adjacent"

    @property
    def judge_code(self) -> int:
        """The judge as the compiled functions take it."""
        return JUDGES.index(self.judge)

    def greedy(self, s: int, u: float) -> int:
        """The trainer's greedy action in state s, ties broken by the uniform u."""
        return int(algorithm.greedy(self.q, s, u))

    def evaluate(self, s: int, a: int, outcome: int) -> int:
        """The evaluative class this trainer gives action a in state s."""
        return int(algorithm.judge(self.q, s, a, int(outcome), self.judge_code))

    def advise_action(self, s: int, u: np.ndarray, policy_shaping: float, channel) -> Advice | None:
        """Policy shaping: maybe advise an action for state s (u is the step's draw row)."""
        if not algorithm.speaks(u, draws.POLICY, policy_shaping, self.availability):
            return None
        meant = self.greedy(s, u[draws.TRAINER_TIE])
        said = int(algorithm.garble(u, draws.POLICY, self.accuracy, meant, len(Action)))
        return Advice(said, channel.deliver_action(said, u[draws.POLICY + draws.CHANNEL]))

    def advise_evaluation(
        self, s: int, a: int, outcome: int, u: np.ndarray, reward_shaping: float, channel
    ) -> Advice | None:
        """Reward shaping: maybe evaluate the step (s, a) that had this outcome."""
        if not algorithm.speaks(u, draws.REWARD, reward_shaping, self.availability):
            return None
        meant = self.evaluate(s, a, outcome)
        said = int(
            algorithm.garble_evaluation(u, self.accuracy, meant, len(Evaluation), self.adjacent)
        )
        return Advice(said, channel.deliver_evaluation(said, u[draws.REWARD + draws.CHANNEL]))


def save_q(path: str | Path, q: np.ndarray, table: TransitionTable) -> None:
    """Write a trainer Q-table with the map layout it belongs to."""
    np.savez(path, q=q, **table.map_stamp())


def load_q(path: str | Path, table: TransitionTable) -> np.ndarray:
    """Read a trainer Q-table, checking it was made for this map and state layout."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            q, scenario, same_map = data["q"], str(data["scenario"]), table.has_stamp(data)
    except FileNotFoundError:
        raise UserError(f"trainer file {path} does not exist") from None
    except (OSError, ValueError, KeyError) as exc:
        why = f"it lacks {exc}" if isinstance(exc, KeyError) else "it is not an .npz archive"
        raise UserError(
            f"trainer file {path} is not a dronecoach trainer ({why}); give an .npz written by "
            "dronecoach run (runs/NAME/trainer_SCENARIO.npz)"
        ) from None
    if not same_map:
        raise UserError(
            f"trainer file {path} was trained on map {scenario!r}, which differs from "
            f"{table.grid.name!r}; use a trainer of the same map"
        )
    if q.shape != (table.n_states, table.n_actions):
        raise UserError(
            f"trainer file {path} has a Q-table of shape {q.shape}, expected "
            f"{(table.n_states, table.n_actions)}"
        )
    return q.astype(np.float64)
