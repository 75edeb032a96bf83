"""Advice channels: what happens to a piece of advice between the trainer's mouth and the agent.

The trainer hands a channel the advice it *intends* (an action index, or an evaluative class
index) and a uniform random number; the channel returns what the agent *receives*: an index of
the same kind, possibly a different one, or `None` when nothing arrives (e.g. the recogniser
rejected the utterance).

A channel that can be written as a table of possible deliveries per intended advice (each
equally likely, picked with the random number) exposes it through `table()`; the fast engine
then runs it inside its compiled loop. A channel with no table (a person teaching live, say)
returns `None` there and experiments fall back to the step-by-step Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numba import njit

from dronecoach.core.actions import Action, Evaluation
from dronecoach.core.draws import NOTHING, pick


@njit(cache=True)
def deliver(rows, counts, intended, u):
    """One of the equally likely deliveries `rows[intended, :counts[intended]]`, picked by u."""
    return rows[intended, pick(u, counts[intended])]


@dataclass(frozen=True)
class ChannelTable:
    """Equally likely deliveries per intended advice; `NOTHING` (-1) means no advice arrives.

    `actions[c, :action_counts[c]]` are the deliveries of intended action c (rows padded with
    `NOTHING`); likewise `evaluations` for the evaluative classes.
    """

    actions: np.ndarray
    action_counts: np.ndarray
    evaluations: np.ndarray
    evaluation_counts: np.ndarray

    @classmethod
    def from_lists(cls, actions: list[list[int]], evaluations: list[list[int]]) -> ChannelTable:
        """Build from one list of possible deliveries per intended action / class."""
        if len(actions) != len(Action) or len(evaluations) != len(Evaluation):
            raise ValueError("need one delivery list per action and per evaluative class")

        def pad(rows: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
            if any(len(r) == 0 for r in rows):
                raise ValueError("every intended advice needs at least one possible delivery")
            width = max(len(r) for r in rows)
            out = np.full((len(rows), width), NOTHING, dtype=np.int64)
            for i, r in enumerate(rows):
                out[i, : len(r)] = r
            return out, np.array([len(r) for r in rows], dtype=np.int64)

        a, ac = pad(actions)
        e, ec = pad(evaluations)
        return cls(a, ac, e, ec)

    def deliver_action(self, intended: int, u: float) -> int | None:
        return _or_none(deliver(self.actions, self.action_counts, intended, u))

    def deliver_evaluation(self, intended: int, u: float) -> int | None:
        return _or_none(deliver(self.evaluations, self.evaluation_counts, intended, u))

    def confusion(self) -> tuple[np.ndarray, np.ndarray]:
        """Expected delivery probabilities: (9 x 10) and (4 x 5), last column = nothing."""

        def probs(rows: np.ndarray, counts: np.ndarray, n: int) -> np.ndarray:
            out = np.zeros((n, n + 1))
            for c in range(n):
                for d in rows[c, : counts[c]]:
                    out[c, d if d != NOTHING else n] += 1.0 / counts[c]
            return out

        return (
            probs(self.actions, self.action_counts, len(Action)),
            probs(self.evaluations, self.evaluation_counts, len(Evaluation)),
        )


def _or_none(delivered: int) -> int | None:
    return None if delivered == NOTHING else int(delivered)


@runtime_checkable
class AdviceChannel(Protocol):
    """What the trainer speaks into; see the module docstring."""

    name: str

    def deliver_action(self, intended: int, u: float) -> int | None: ...

    def deliver_evaluation(self, intended: int, u: float) -> int | None: ...

    def table(self) -> ChannelTable | None: ...


class DirectChannel:
    """Lossless: the agent receives exactly what the trainer intended."""

    name = "direct"

    def __init__(self) -> None:
        self._table = ChannelTable.from_lists(
            [[a] for a in range(len(Action))], [[e] for e in range(len(Evaluation))]
        )

    def deliver_action(self, intended: int, u: float) -> int | None:
        return intended

    def deliver_evaluation(self, intended: int, u: float) -> int | None:
        return intended

    def table(self) -> ChannelTable:
        return self._table


class TableChannel:
    """A channel given by a `ChannelTable` (what the voice channel compiles to)."""

    def __init__(self, table: ChannelTable, name: str = "table") -> None:
        self.name = name
        self._table = table

    def deliver_action(self, intended: int, u: float) -> int | None:
        return self._table.deliver_action(intended, u)

    def deliver_evaluation(self, intended: int, u: float) -> int | None:
        return self._table.deliver_evaluation(intended, u)

    def table(self) -> ChannelTable:
        return self._table
