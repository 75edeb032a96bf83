"""Transition files: a measured distribution over next states per (state, action), as `.npz`.

The one place that reads and writes the format (written by `dronecoach calibrate`, read by the
grid world's `[world] transitions = "file.npz"`). Arrays, with S states, A actions and K the
largest number of distinct outcomes of any pair:

- `next_state` int64 (S, A, K): the possible next states of each (state, action), padded;
- `outcome` int64 (S, A, K): the outcome class of each (`core.actions.Outcome`: 0 collision,
  1 further, 2 closer, 3 target); rewards come from the experiment's rewards by outcome;
- `prob` float64 (S, A, K): their probabilities; each (s, a) row sums to 1, padding has 0;
- `samples` int64 (S, A): rollouts measured per pair (0 where nothing was flown, e.g. the
  terminal states, whose rows are the table's: stay, target, probability 1);
- `map_digest`, `map_text`, `scenario` (strings) and `cells` (C, 2), as
  `learning.trainer.save_q` writes them, so a file made for another map is refused;
- `source` (string): what measured it, e.g. "physics:gusty seed=0 rollouts=200".

`load_distribution` checks everything that can be checked, so a wrong file fails with one
clear `UserError` before any training starts: the map, shapes, value ranges, row sums, the
terminal rows, and that each non-collision outcome is what `core.transitions.classify` says
about the move it names.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronecoach.core.actions import Outcome
from dronecoach.core.transitions import N_HEADINGS, TransitionTable
from dronecoach.errors import UserError

ROW_SUM_TOLERANCE = 1e-9
KEYS = (
    "next_state",
    "outcome",
    "prob",
    "samples",
    "map_digest",
    "map_text",
    "scenario",
    "cells",
    "source",
)


@dataclass(frozen=True)
class TransitionFile:
    """Everything a transition file holds (what `read_distribution` returns)."""

    next_state: np.ndarray
    outcome: np.ndarray
    prob: np.ndarray
    samples: np.ndarray
    scenario: str
    source: str


def save_distribution(
    path: str | Path,
    table: TransitionTable,
    next_state: np.ndarray,
    outcome: np.ndarray,
    prob: np.ndarray,
    samples: np.ndarray,
    source: str,
) -> Path:
    """Write a distribution for `table`'s map; checks it first (ValueError: a bug upstream)."""
    next_state = np.asarray(next_state, dtype=np.int64)
    outcome = np.asarray(outcome, dtype=np.int64)
    prob = np.asarray(prob, dtype=np.float64)
    samples = np.asarray(samples, dtype=np.int64)
    problem = _problem(table, next_state, outcome, prob, samples)
    if problem:
        raise ValueError(f"not a valid transition distribution: {problem}")
    path = Path(path)
    with path.open("wb") as f:  # np.savez would append ".npz" to any other suffix
        np.savez_compressed(
            f,
            next_state=next_state,
            outcome=outcome,
            prob=prob,
            samples=samples,
            source=np.array(source),
            **table.map_stamp(),
        )
    return path


def read_distribution(path: str | Path, table: TransitionTable) -> TransitionFile:
    """Read and check a transition file made for `table`'s map; UserError says what is wrong."""
    path = Path(path)
    what = f"transition file {path}"
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in KEYS if k not in data.files]
            if missing:
                raise UserError(
                    f"{what} is not a dronecoach transition file: it lacks {', '.join(missing)} "
                    "(write one with `dronecoach calibrate`)"
                )
            arrays = {k: data[k] for k in KEYS}
    except FileNotFoundError:
        raise UserError(f"{what} does not exist") from None
    except UserError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise UserError(f"{what} is not a readable .npz transition file: {exc}") from None
    scenario = str(arrays["scenario"])
    if not table.has_stamp(arrays):
        raise UserError(
            f"{what} was measured on map {scenario!r}, which differs from {table.grid.name!r}; "
            f"calibrate this map (dronecoach calibrate --scenario ...)"
        )
    for key in ("next_state", "outcome", "samples"):
        if not np.issubdtype(arrays[key].dtype, np.integer):
            raise UserError(f"{what}: {key} must be integers, got {arrays[key].dtype}")
    if not np.issubdtype(arrays["prob"].dtype, np.floating):
        raise UserError(f"{what}: prob must be floating point, got {arrays['prob'].dtype}")
    next_state = arrays["next_state"].astype(np.int64)
    outcome = arrays["outcome"].astype(np.int64)
    prob = arrays["prob"].astype(np.float64)
    samples = arrays["samples"].astype(np.int64)
    problem = _problem(table, next_state, outcome, prob, samples)
    if problem:
        raise UserError(f"{what} is malformed: {problem}")
    return TransitionFile(next_state, outcome, prob, samples, scenario, str(arrays["source"]))


def load_distribution(
    path: str | Path, table: TransitionTable
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(next_state, outcome, prob) of a checked transition file made for `table`'s map."""
    f = read_distribution(path, table)
    return f.next_state, f.outcome, f.prob


def _problem(
    table: TransitionTable,
    next_state: np.ndarray,
    outcome: np.ndarray,
    prob: np.ndarray,
    samples: np.ndarray,
) -> str | None:
    """What is wrong with a distribution for `table`, or None."""
    s_a = (table.n_states, table.n_actions)
    if next_state.ndim != 3 or next_state.shape[:2] != s_a or next_state.shape[2] < 1:
        return f"next_state has shape {next_state.shape}, expected {s_a} + (K,) with K >= 1"
    if outcome.shape != next_state.shape or prob.shape != next_state.shape:
        return (
            f"next_state, outcome and prob must have one shape; got {next_state.shape}, "
            f"{outcome.shape}, {prob.shape}"
        )
    if samples.shape != s_a:
        return f"samples has shape {samples.shape}, expected {s_a}"
    if (samples < 0).any():
        return "samples has negative counts"
    if not np.isfinite(prob).all() or (prob < 0).any() or (prob > 1).any():
        return "prob has values outside [0, 1]"
    bad = np.argwhere(np.abs(prob.sum(axis=2) - 1.0) > ROW_SUM_TOLERANCE)
    if len(bad):
        s, a = bad[0]
        return f"the probabilities of state {s} action {a} sum to {prob[s, a].sum():.12g}, not 1"
    used = prob > 0
    if ((next_state < 0) | (next_state >= table.n_states))[used].any():
        return f"next_state has states outside 0..{table.n_states - 1}"
    if ((outcome < 0) | (outcome > max(Outcome)))[used].any():
        return f"outcome has classes outside 0..{int(max(Outcome))}"
    terminal = np.flatnonzero(table.terminal)
    for s in terminal:
        row_ok = used[s].sum(axis=1) == 1
        stays = (next_state[s] == s) | ~used[s]
        is_target = (outcome[s] == Outcome.TARGET) | ~used[s]
        if not (row_ok.all() and stays.all() and is_target.all()):
            return f"terminal state {s} must stay put with outcome target, probability 1"
    return _outcome_problem(table, next_state, outcome, used)


def _outcome_problem(
    table: TransitionTable, next_state: np.ndarray, outcome: np.ndarray, used: np.ndarray
) -> str | None:
    """Each collision keeps the cell; any other outcome is `classify` of the move it names."""
    cells = table.cells.astype(np.float64)
    tx, ty = table.grid.target
    dist = np.hypot(cells[:, 0] - tx, cells[:, 1] - ty)
    rank_before = (np.arange(table.n_states) // N_HEADINGS)[:, None, None]
    rank_after = np.where(used, next_state, 0) // N_HEADINGS
    target_rank = np.flatnonzero(dist == 0)
    expected = np.where(
        np.isin(rank_after, target_rank),
        Outcome.TARGET,
        np.where(dist[rank_after] < dist[rank_before], Outcome.CLOSER, Outcome.FURTHER),
    )
    live = used & ~table.terminal[:, None, None]
    collision = outcome == Outcome.COLLISION
    wrong = live & (
        (collision & (rank_after != rank_before)) | (~collision & (outcome != expected))
    )
    if wrong.any():
        s, a, k = np.argwhere(wrong)[0]
        return (
            f"state {s} action {a}: outcome {int(outcome[s, a, k])} does not fit the move to "
            f"state {int(next_state[s, a, k])}"
        )
    return None
