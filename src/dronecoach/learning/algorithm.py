"""The pieces of one step of Algorithm 1, compiled once and shared by both learners.

The readable reference loop (`learning.qlearning`, any Gymnasium env) and the fast kernel
(`learning.kernel`, the transition table) call these same functions, so the two paths cannot
drift apart: what differs between them is only where the next state comes from and how a
channel delivers advice. Every function reads the step's draw row by the slot names of
`core.draws`.
"""

from __future__ import annotations

from numba import njit

from dronecoach.core import draws
from dronecoach.core.actions import Evaluation, Outcome
from dronecoach.core.draws import NOTHING, pick, pick_adjacent
from dronecoach.learning.judges import JUDGES

GREEDY_TOL = 1e-9
JUDGE_OUTCOME = JUDGES.index("outcome")
TARGET = int(Outcome.TARGET)
WELL, BAD, VERY_BAD = int(Evaluation.WELL), int(Evaluation.BAD), int(Evaluation.VERY_BAD)


@njit(cache=True, inline="always")
def greedy(q, s, u):
    """Greedy action of q[s], ties (within GREEDY_TOL) broken by the uniform u."""
    n = q.shape[1]
    best = q[s, 0]
    for a in range(1, n):
        best = max(best, q[s, a])
    ties = 0
    for a in range(n):
        if q[s, a] >= best - GREEDY_TOL:
            ties += 1
    k = pick(u, ties)
    for a in range(n):
        if q[s, a] >= best - GREEDY_TOL:
            if k == 0:
                return a
            k -= 1
    return n - 1


@njit(cache=True, inline="always")
def choose_action(q, s, row, epsilon):
    """Epsilon-greedy with random tie-breaking."""
    if row[draws.EXPLORE] < epsilon:
        return pick(row[draws.RANDOM_ACTION], q.shape[1])
    return greedy(q, s, row[draws.TIE_BREAK])


@njit(cache=True, inline="always")
def judge(trainer_q, s, a, outcome, rule):
    """The evaluative class a trainer gives action a in state s (see `learning.trainer`)."""
    if rule == JUDGE_OUTCOME or outcome == TARGET:
        return outcome
    n = trainer_q.shape[1]
    best = trainer_q[s, 0]
    total = 0.0
    for b in range(n):
        best = max(best, trainer_q[s, b])
        total += trainer_q[s, b]
    if trainer_q[s, a] >= best - GREEDY_TOL:
        return WELL
    return BAD if trainer_q[s, a] >= total / n else VERY_BAD


@njit(cache=True, inline="always")
def speaks(row, kind, rate, availability):
    """Whether the trainer gives advice of this kind (draws.POLICY / draws.REWARD) now."""
    return row[kind + draws.DUE] < rate and row[kind + draws.AVAILABLE] < availability


@njit(cache=True, inline="always")
def garble(row, kind, accuracy, meant, n):
    """What the trainer actually says: `meant`, or with probability 1 - accuracy another one."""
    if row[kind + draws.ACCURATE] >= accuracy:
        return draws.pick_other(row[kind + draws.WRONG], n, meant)
    return meant


@njit(cache=True, inline="always")
def garble_evaluation(row, accuracy, meant, n, adjacent):
    """The trainer's evaluation actually said: `meant`, or with probability 1 - accuracy a
    wrong one: any other class, uniformly (the paper's setting: "very bad" may become
    "perfect"), or with `adjacent` a neighbouring class (an error of one grade). Both take the
    same uniform of the draw row."""
    if row[draws.REWARD + draws.ACCURATE] >= accuracy:
        u = row[draws.REWARD + draws.WRONG]
        return pick_adjacent(u, n, meant) if adjacent else draws.pick_other(u, n, meant)
    return meant


@njit(cache=True, inline="always")
def record(stats, first, confusion, intended, got):
    """Count one piece of advice in stats[first:first+3] (intended, delivered, different) and
    in its confusion row (last column: nothing arrived)."""
    stats[first] += 1
    if got == NOTHING:
        confusion[intended, confusion.shape[1] - 1] += 1
        return
    confusion[intended, got] += 1
    stats[first + 1] += 1
    if got != intended:
        stats[first + 2] += 1


@njit(cache=True, inline="always")
def update(q, s, a, r, s2, done, alpha, gamma):
    """Q(s,a) += alpha (r + gamma max Q(s') - Q(s,a)); no bootstrap from a terminal s'."""
    if done:
        target = r
    else:
        best = q[s2, 0]
        for b in range(1, q.shape[1]):
            best = max(best, q[s2, b])
        target = r + gamma * best
    q[s, a] += alpha * (target - q[s, a])
