"""A warning when the step limit, not the task, ends too many episodes.

An episode cut off at `max_steps` scores the steps it flew and never the exit, so on a map
that is large for the limit the returns measure the limit more than the learning (a 40 x 40
map at the default 500 steps: about 22 % of episodes cut off, mean return 730 instead of 950).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from dronecoach.core.transitions import TransitionTable
from dronecoach.experiment.tasks import AgentResult
from dronecoach.learning.qlearning import REACHED, STEPS, EpisodeTable

WARN_FRACTION = 0.03  # "more than a few percent"


def cut_off(agents: Sequence[AgentResult], max_steps: int) -> dict[str, tuple[int, int]]:
    """Per scenario: (episodes stopped by the step limit, episodes)."""
    by: dict[str, list[np.ndarray]] = {}
    for a in agents:
        by.setdefault(a.scenario, []).append(EpisodeTable.of(a.episodes).stats)
    out: dict[str, tuple[int, int]] = {}
    for scenario, tables in by.items():
        stats = np.concatenate(tables)  # every episode of the scenario: counts need no order
        hit = np.count_nonzero((stats[:, REACHED] == 0) & (stats[:, STEPS] >= max_steps))
        out[scenario] = (int(hit), len(stats))
    return out


def _nice(n: float) -> int:
    """The smallest of 1, 2, 5 x 10^k that is >= n."""
    k = 10 ** math.floor(math.log10(max(n, 1)))
    return next(m * k for m in (1, 2, 5, 10) if m * k >= n)


def step_limit_warning(
    agents: Sequence[AgentResult], max_steps: int, tables: Mapping[str, TransitionTable]
) -> str | None:
    """A one-paragraph warning with the max_steps to try, or None when few episodes hit it.

    The suggestion is at least twice the limit and at least the map's number of free cells
    (an agent that has not learned yet wanders; on the built-in 10 x 10 maps 500 steps is 5x
    the cells and no episode is cut off).
    """
    counts = cut_off(agents, max_steps)
    hit = {s: (h, n) for s, (h, n) in counts.items() if n and h / n > WARN_FRACTION}
    if not hit:
        return None
    cells = max((len(tables[s].cells) for s in hit if s in tables), default=0)
    suggest = _nice(max(2 * max_steps, cells))
    where = ", ".join(f"{s} {100 * h / n:.1f} % ({h} of {n})" for s, (h, n) in hit.items())
    return (
        f"the step limit (max_steps = {max_steps}) ended episodes before the exit in {where}; "
        f"their returns reflect the limit, not what the agents learn. Try max_steps = {suggest} "
        "(set max_steps in the experiment file), unless the limit is part of the experiment, "
        "as in the paper-fitted preset."
    )
