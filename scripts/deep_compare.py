"""The shaping comparison of docs/deep.md from deep run folders: one figure, one table.

Reads every runs/*.json of the given `dronecoach run` folders of the deep protocol (a
condition is named by its condition and, for reward shaping, its folder's judge), then
prints a Markdown table per scenario x condition: agents, env steps to reach `--level`
greedy success (per agent, median with a percentile-bootstrap 95 % interval; never = not
within the budget), the ratio of each condition's median to the autonomous one, the test of
each agent's kept network, and writes a figure of greedy success against env steps (mean
over agents with a t 95 % band).

    .venv/bin/python scripts/deep_compare.py runs/shaping-open-* \
        --out docs/deep-shaping-open.png
"""

from __future__ import annotations

import argparse
import json
import math
import tomllib
from pathlib import Path

import numpy as np

from dronecoach.deep.experiment import bootstrap_median, steps_to, t_half


def label(condition: str, judge: str) -> str:
    name = condition.replace("_", " ")
    return f"{name} ({judge.replace('_', '-')} judge)" if "reward" in condition else name


def load(folders: list[Path]) -> dict[tuple[str, str], list[dict]]:
    groups: dict[tuple[str, str], list[dict]] = {}
    for folder in folders:
        judge = tomllib.loads((folder / "config.toml").read_text())["deep"].get("judge", "outcome")
        for path in sorted((folder / "runs").glob("*.json")):
            r = json.loads(path.read_text())
            groups.setdefault((r["scenario"], label(r["condition"], judge)), []).append(r)
    return groups


def table(groups: dict, level: float) -> list[str]:
    pct = f"{level:.0%}"
    lines = [
        f"| scenario | condition | agents | env steps to {pct} greedy, per agent | median "
        f"[95 % CI] | median / autonomous | test of the kept network (mean ± t 95 %) |",
        "|---|---|---|---|---|---|---|",
    ]
    autonomous = {
        s: float(np.median([steps_to(r["evaluations"], level) for r in rs]))
        for (s, c), rs in groups.items()
        if c == "autonomous"
    }
    for (scenario, condition), rs in sorted(groups.items(), key=lambda kv: kv[0]):
        rs = sorted(rs, key=lambda r: r["agent"])
        reach = [steps_to(r["evaluations"], level) for r in rs]
        median = float(np.median(reach))
        lo, hi = bootstrap_median(reach)
        base = autonomous.get(scenario, math.nan)
        ratio = median / base if math.isfinite(median) and math.isfinite(base) else math.nan
        tested = np.array([r.get("test_success") for r in rs], float)
        half = t_half(tested)
        spread = "" if math.isnan(half) else f" ± {half:.2f}"
        lines.append(
            f"| {scenario} | {condition} | {len(rs)} | {', '.join(_s(x) for x in reach)} "
            f"| {_s(median)} [{_s(lo)}, {_s(hi)}] "
            f"| {'-' if math.isnan(ratio) else f'{ratio:.2f}'} "
            f"| {tested.mean():.2f}{spread} |"
        )
    return lines


def _s(x: float) -> str:
    if math.isnan(x):
        return "-"
    return f"{x:,.0f}" if math.isfinite(x) else "never"


def figure(groups: dict, path: Path, level: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy import stats

    scenarios = sorted({s for s, _ in groups})
    fig, axes = plt.subplots(1, len(scenarios), figsize=(6.5 * len(scenarios), 4.2), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        for (s, condition), rs in sorted(groups.items()):
            if s != scenario:
                continue
            xs = sorted({ev["env_steps"] for r in rs for ev in r["evaluations"]})
            at = [{ev["env_steps"]: ev["success"] for ev in r["evaluations"]} for r in rs]
            ys = np.array([[a.get(x, math.nan) for x in xs] for a in at], float)
            n = np.sum(~np.isnan(ys), axis=0)
            mean = np.nanmean(ys, axis=0)
            spread = np.nanstd(ys, axis=0, ddof=1) if len(rs) > 1 else np.zeros(len(xs))
            half = stats.t.ppf(0.975, np.maximum(n - 1, 1)) * spread / np.sqrt(np.maximum(n, 1))
            (line,) = ax.plot(xs, mean, label=f"{condition} (n={len(rs)})")
            ax.fill_between(
                xs, np.clip(mean - half, 0, 1), np.clip(mean + half, 0, 1), alpha=0.15,
                color=line.get_color(),
            )  # fmt: skip
        ax.axhline(level, color="grey", lw=0.8, ls="--")
        ax.set_title(f"Double DQN on UAVFlight-v0, {scenario}: greedy success (mean, t 95 %)")
        ax.set_xlabel("environment steps (0.2 s each)")
        ax.set_ylabel("greedy success rate (10 evaluation episodes)")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folders", nargs="+", type=Path)
    p.add_argument("--level", type=float, default=0.9)
    p.add_argument("--out", type=Path, help="the figure (PNG)")
    a = p.parse_args()
    groups = load(a.folders)
    print("\n".join(table(groups, a.level)))
    if a.out:
        figure(groups, a.out, a.level)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
