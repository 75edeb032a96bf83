"""Advice schedules: the probability of advice (L_a or L_rho) at each stage of learning.

A schedule is a constant (the paper), a linear ramp `{start, end}` over the episodes (first to
last) or, with `steps = N`, over the agent's first N steps counted across episodes (then
`end`), or piecewise parts `{episodes = [from, to], value}` (0-based, inclusive; episodes no
part covers get 0). `advice_rate` turns any of them into one `AdviceRate`, the form both the
reference loop and the compiled kernel read: a value per episode, or a ramp over steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class AdviceRate:
    """Advice probability per step: `per_episode[e]`, or with `ramp_steps` > 0 a linear ramp
    from `ramp_start` to `ramp_end` over the agent's first `ramp_steps` steps."""

    per_episode: np.ndarray
    ramp_steps: int = 0
    ramp_start: float = 0.0
    ramp_end: float = 0.0

    def at(self, episode: int, step: int) -> float:
        """The probability at this episode and the agent's step count so far (0-based)."""
        if self.ramp_steps > 0:
            frac = min(step, self.ramp_steps) / self.ramp_steps
            return self.ramp_start + (self.ramp_end - self.ramp_start) * frac
        return float(self.per_episode[episode])

    @property
    def peak(self) -> float:
        if self.ramp_steps > 0:
            return max(self.ramp_start, self.ramp_end)
        return float(self.per_episode.max(initial=0.0))


def advice_rate(schedule: Any, episodes: int) -> AdviceRate:
    """The AdviceRate of a schedule (a number, a ramp with start/end/steps, or parts)."""
    if isinstance(schedule, int | float):
        return AdviceRate(np.full(episodes, float(schedule)))
    if isinstance(schedule, list | tuple):
        values = np.zeros(episodes)
        for part in schedule:
            first, last = part.episodes
            values[first : last + 1] = part.value
        return AdviceRate(values)
    if schedule.steps:
        return AdviceRate(
            np.full(episodes, float(schedule.start)),
            int(schedule.steps),
            float(schedule.start),
            float(schedule.end),
        )
    if episodes == 1:
        return AdviceRate(np.array([float(schedule.start)]))
    return AdviceRate(np.linspace(schedule.start, schedule.end, episodes))


def schedule_label(schedule: Any) -> str:
    """A short name of a schedule for tables and plots: 0.15, 0.3→0, 0.3→0/500 steps, parts."""
    if isinstance(schedule, int | float):
        return f"{schedule:g}"
    if isinstance(schedule, dict):
        if "start" in schedule:
            steps = f"/{schedule['steps']} steps" if schedule.get("steps") else ""
            return f"{schedule['start']:g}→{schedule['end']:g}{steps}"
        return str(schedule)
    if isinstance(schedule, list | tuple):
        parts = [p if isinstance(p, dict) else p.model_dump() for p in schedule]
        return " ".join(f"{p['value']:g}@{p['episodes'][0]}-{p['episodes'][1]}" for p in parts)
    return schedule_label(schedule.model_dump())
