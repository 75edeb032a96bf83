"""How far one setting's results are from the paper's Table, in units of our intervals.

Each of the paper's values (a mean and a spread per scenario x condition, under one reading)
gets a residual z = (paper - ours) / (the half of our bootstrap 95 % interval on the paper's
side): |z| <= 1 means the paper's value lies inside our interval. The paper's run times enter
as ratios of total agent steps (the machine-independent time): policy + reward shaping over
autonomous per scenario (paper 21.6/48.5 and 13.1/23.8 h) and pillars over open autonomous
(23.8/48.5 h), each with a bootstrap interval over agents. The score is the root mean square
of all residuals (the time ratios weighted by `time_weight`); lower is better.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from dronecoach.experiment.readings import BOOTSTRAP_SAMPLES, LEVEL, CellStatistics, Reading

# Ratios of the paper's execution times (hours given in its text).
PAPER_TIME_RATIOS: dict[str, tuple[tuple[str, str], tuple[str, str], float]] = {
    "open: both / autonomous": (
        ("open", "policy_and_reward_shaping"),
        ("open", "autonomous"),
        21.6 / 48.5,
    ),
    "pillars: both / autonomous": (
        ("pillars", "policy_and_reward_shaping"),
        ("pillars", "autonomous"),
        13.1 / 23.8,
    ),
    "autonomous: pillars / open": (
        ("pillars", "autonomous"),
        ("open", "autonomous"),
        23.8 / 48.5,
    ),
}


def residual(ours: float, low: float, high: float, paper: float) -> float:
    """Signed distance of the paper's value from ours in half-widths of our interval."""
    half = (high - ours) if paper >= ours else (ours - low)
    if not np.isfinite(half):
        return float("nan")
    return float((paper - ours) / max(half, 1e-9))


@dataclass(frozen=True)
class Residual:
    """One scored value: what the paper says, what we got, our interval and the residual."""

    name: str  # "open / autonomous / mean", or a time ratio's name
    paper: float
    ours: float
    low: float
    high: float
    z: float

    @property
    def inside(self) -> bool:
        return abs(self.z) <= 1.0


@dataclass(frozen=True)
class FitScore:
    score: float
    residuals: list[Residual]

    @property
    def table_residuals(self) -> list[Residual]:
        return [r for r in self.residuals if not r.name.startswith("time")]

    @property
    def inside(self) -> int:
        return sum(r.inside for r in self.table_residuals)


def step_ratio_replicates(
    steps: dict[tuple[str, str], np.ndarray], samples: int = BOOTSTRAP_SAMPLES
) -> dict[tuple[str, str], np.ndarray]:
    """Bootstrap replicates of each cell's mean total steps per agent (agents resampled)."""
    out = {}
    for key, x in steps.items():
        totals = np.asarray(x, float).sum(axis=-1)
        seed = np.random.SeedSequence(7, spawn_key=tuple(zlib.crc32(k.encode()) for k in key))
        idx = np.random.default_rng(seed).integers(0, len(totals), (samples, len(totals)))
        out[key] = totals[idx].mean(axis=1)
    return out


def score_setting(
    cells: dict[tuple[str, str], CellStatistics],
    steps: dict[tuple[str, str], np.ndarray],
    paper: dict[tuple[str, str], tuple[float, float]],
    reading: Reading,
    time_weight: float = 1.0,
) -> FitScore:
    """The residuals and score of one setting against the paper's Table and run times."""
    residuals = []
    for key, (p_mean, p_std) in paper.items():
        if key not in cells:
            continue
        cell = cells[key]
        for what, col, value in (
            ("mean", reading.mean_column, p_mean),
            ("std", reading.std_column, p_std),
        ):
            lo, hi = cell.interval(col)
            ours = cell.point[col]
            residuals.append(
                Residual(
                    f"{key[0]} / {key[1]} / {what}",
                    value,
                    ours,
                    lo,
                    hi,
                    residual(ours, lo, hi, value),
                )
            )
    weights = [1.0] * len(residuals)
    if time_weight > 0:
        reps = step_ratio_replicates({k: v for k, v in steps.items()})
        for name, (num, den, value) in PAPER_TIME_RATIOS.items():
            if num not in steps or den not in steps:
                continue
            ours = float(
                np.sum(steps[num]) / np.sum(steps[den]) * len(steps[den]) / len(steps[num])
            )
            lo, hi = np.quantile(reps[num] / reps[den], [(1 - LEVEL) / 2, (1 + LEVEL) / 2])
            residuals.append(
                Residual(
                    f"time {name}",
                    value,
                    ours,
                    float(lo),
                    float(hi),
                    residual(ours, float(lo), float(hi), value),
                )
            )
            weights.append(time_weight)
    z = np.array([r.z for r in residuals], float)
    w = np.array(weights)
    ok = np.isfinite(z)
    score = float(np.sqrt(np.sum(w[ok] * z[ok] ** 2) / np.sum(w[ok]))) if ok.any() else np.inf
    return FitScore(score, residuals)
