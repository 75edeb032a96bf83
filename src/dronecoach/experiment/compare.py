"""Compare run folders: B (and C, ...) against A, per scenario and condition.

Each agent's mean per episode of a reading (environment return, received return, steps) is
its score. Two runs with the same root seed give every agent of a (scenario, condition) the
same seed in both (agents are seeded by names), so their differences are *paired*: agent i
of B minus agent i of A, resampled together. Otherwise the difference is unpaired (each run
resampled on its own) and the report says so. Beside the difference of means: the difference
of interquartile means and the probability of improvement (Agarwal et al. 2021), all with
bootstrap 95 % intervals (`dronecoach.experiment.reliability`).
"""

from __future__ import annotations

import csv
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronecoach.errors import UserError
from dronecoach.experiment.reliability import Difference, difference

# reading -> (episodes.csv column, label, higher is better)
READINGS = {
    "return": ("return", "environment return", True),
    "received_return": ("received_return", "received return", True),
    "steps": ("steps", "steps per episode", False),
}


@dataclass
class RunData:
    """What a comparison needs of a run folder: its name, seed and per-agent scores."""

    label: str
    path: Path
    seed: int | None
    # (scenario, condition) -> reading -> {agent: mean over episodes}
    scores: dict[tuple[str, str], dict[str, dict[int, float]]]


# A sweep's runs.csv column of each reading (every run's mean over its episodes).
SWEEP_COLUMNS = {
    "return": "mean_return",
    "received_return": "mean_received_return",
    "steps": "mean_steps",
}


def load_sweep(path: Path, label: str | None = None) -> RunData:
    """A sweep folder's runs.csv: each cell (combination of axis values) is compared like a
    run's scenario x condition: scenario = its `scenario` axis (if any), condition = the
    other axes' values; agents are the replicates."""
    with (path / "runs.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        fields = list(reader.fieldnames or ())
        if not {"run", "replicate", "status", *SWEEP_COLUMNS.values()} <= set(fields):
            raise UserError(f"{path / 'runs.csv'}: not a sweep's runs table")
        axes = fields[fields.index("run") + 1 : fields.index("replicate")]
        scores: dict[tuple[str, str], dict[str, dict[int, float]]] = {}
        seeds = set()
        for row in reader:
            if row.get("status") != "ok":
                continue
            scenario = row.get("scenario", "-")
            cell = ", ".join(f"{a}={row[a]}" for a in axes if a != "scenario") or "-"
            entry = scores.setdefault((scenario, cell), {})
            for name, col in SWEEP_COLUMNS.items():
                entry.setdefault(name, {})[int(row["replicate"])] = float(row[col])
            seeds.add(row.get("seed"))
    if not scores:
        raise UserError(f"{path / 'runs.csv'}: no finished runs")
    seed = int(next(iter(seeds))) if len(seeds) == 1 and None not in seeds else None
    return RunData(label or path.name, path, seed, scores)


def load_run(path: Path, label: str | None = None) -> RunData:
    """A run folder's episodes.csv and config.toml, or a sweep folder's runs.csv (checked,
    nothing written)."""
    path = Path(path)
    episodes, config = path / "episodes.csv", path / "config.toml"
    if not path.is_dir():
        raise UserError(f"{path}: not a folder (give run or sweep folders)")
    if (path / "runs.csv").exists():  # a sweep folder (a run folder has none)
        return load_sweep(path, label)
    if not episodes.exists():
        raise UserError(f"{path}: no episodes.csv, not a run folder (nor a sweep's runs.csv)")
    seed = None
    if config.exists():
        try:
            seed = tomllib.loads(config.read_text()).get("seed", 0)
        except tomllib.TOMLDecodeError:
            seed = None
    scores = _episode_scores(episodes)
    return RunData(label or path.name, path, seed, scores)


def _episode_scores(episodes: Path) -> dict[tuple[str, str], dict[str, dict[int, float]]]:
    """(scenario, condition) -> reading -> {agent: its mean over its episodes}, from
    episodes.csv, cells and agents in the order they first come. Each agent's values are
    kept as text and converted a cell at a time (an agents x episodes array whose rows'
    means are np.mean's bits of each agent's list): about 4x quicker than a float and three
    dict look-ups a value. A value that is not a number is looked for again row by row, to
    name its line (`_raise_at_bad_value`)."""
    cells: dict[tuple[str, str], dict[int, tuple[list[str], ...]]] = {}
    with episodes.open(newline="") as f:
        reader = csv.reader(f)  # by column index: a dict per row cost 1 s per 100,000 rows
        fields = next(reader, [])
        need = {"scenario", "condition", "agent", *(c for c, _, _ in READINGS.values())}
        if not need <= set(fields):
            raise UserError(f"{episodes}: missing columns {sorted(need - set(fields))}")
        scenario, condition, agent = (fields.index(c) for c in ("scenario", "condition", "agent"))
        columns = [fields.index(col) for col, _, _ in READINGS.values()]
        width = len(fields)
        for row in reader:
            if not row:  # a blank line, which DictReader skipped too
                continue
            if len(row) != width:
                raise UserError(
                    f"{episodes}, line {reader.line_num}: {len(row)} fields, not {width}"
                )
            key = (row[scenario], row[condition])
            agents = cells.get(key)
            if agents is None:
                agents = cells[key] = {}
            try:
                number = int(row[agent])
            except ValueError as exc:
                raise UserError(f"{episodes}, line {reader.line_num}: {exc}") from None
            texts = agents.get(number)
            if texts is None:
                texts = agents[number] = tuple([] for _ in columns)
            for values, i in zip(texts, columns, strict=True):
                values.append(row[i])
    if not cells:
        raise UserError(f"{episodes}: no episodes")
    scores: dict[tuple[str, str], dict[str, dict[int, float]]] = {}
    try:
        for key, agents in cells.items():
            scores[key] = {}
            for r, name in enumerate(READINGS):
                texts = [t[r] for t in agents.values()]
                if len({len(t) for t in texts}) == 1:  # one array: each row's mean as np.mean's
                    means = np.array(texts, dtype=float).mean(axis=1).tolist()
                else:
                    means = [float(np.mean(np.array(t, dtype=float))) for t in texts]
                scores[key][name] = dict(zip(agents, means, strict=True))
    except ValueError:
        _raise_at_bad_value(episodes)
        raise
    return scores


def _raise_at_bad_value(episodes: Path) -> None:
    """Name the line of the first reading in episodes.csv that is not a number (its columns
    and rows were checked as they were read)."""
    with episodes.open(newline="") as f:
        reader = csv.reader(f)
        fields = next(reader, [])
        columns = [fields.index(col) for col, _, _ in READINGS.values()]
        for row in reader:
            for i in columns if row else ():
                try:
                    float(row[i])
                except ValueError as exc:
                    raise UserError(f"{episodes}, line {reader.line_num}: {exc}") from None


@dataclass(frozen=True)
class Row:
    """One reading of one cell: B minus A."""

    scenario: str
    condition: str
    reading: str
    a: str
    b: str
    mean_a: float
    mean_b: float
    diff: Difference

    @property
    def verdict(self) -> str:
        better = READINGS[self.reading][2]
        d = self.diff.mean
        if d.value == 0 and d.low == 0 and d.high == 0:
            return "identical"
        v = self.diff.verdict
        if v in ("higher", "lower"):
            good = (v == "higher") == better
            return f"{self.b} {v} ({'better' if good else 'worse'})"
        return v


def compare_runs(runs: list[RunData]) -> list[Row]:
    """Every later run against the first, per shared (scenario, condition) and reading."""
    base, rows = runs[0], []
    for other in runs[1:]:
        for key in base.scores:
            if key not in other.scores:
                continue
            for reading in READINGS:
                sa, sb = base.scores[key][reading], other.scores[key][reading]
                paired = base.seed is not None and base.seed == other.seed and set(sa) == set(sb)
                agents = sorted(sa) if paired else None
                xa = np.array([sa[i] for i in agents] if paired else list(sa.values()))
                xb = np.array([sb[i] for i in agents] if paired else list(sb.values()))
                d = difference(xa, xb, paired, (*key, reading, base.label, other.label))
                rows.append(Row(*key, reading, base.label, other.label, xa.mean(), xb.mean(), d))
        rows += _across_scenarios(base, other)
    return rows


ACROSS = "all (stratified)"


def _across_scenarios(base: RunData, other: RunData) -> list[Row]:
    """Per condition present in every scenario of both runs with one agent count: the
    difference over all scenarios, agents resampled within each scenario (rliable's
    stratified bootstrap; scenarios are its tasks)."""
    scenarios = list(dict.fromkeys(s for s, _ in base.scores))
    if len(scenarios) < 2:
        return []
    rows = []
    for cond in dict.fromkeys(c for _, c in base.scores):
        keys = [(s, cond) for s in scenarios]
        if not all(k in base.scores and k in other.scores for k in keys):
            continue
        for reading in READINGS:
            sa = [base.scores[k][reading] for k in keys]
            sb = [other.scores[k][reading] for k in keys]
            if len({len(x) for x in sa + sb}) != 1:
                continue
            paired = base.seed is not None and base.seed == other.seed
            paired = paired and all(set(x) == set(y) for x, y in zip(sa, sb, strict=True))
            xa = np.array([[x[i] for i in sorted(x)] for x in sa]).T  # (agents, scenarios)
            xb = np.array([[x[i] for i in sorted(x)] for x in sb]).T
            d = difference(xa, xb, paired, (ACROSS, cond, reading, base.label, other.label))
            rows.append(
                Row(ACROSS, cond, reading, base.label, other.label, xa.mean(), xb.mean(), d)
            )
    return rows


def _row_dict(r: Row) -> dict:
    d = r.diff
    return {
        "scenario": r.scenario,
        "condition": r.condition,
        "reading": r.reading,
        "a": r.a,
        "b": r.b,
        "paired": int(d.paired),
        "agents_a": d.runs[0],
        "agents_b": d.runs[1],
        "mean_a": r.mean_a,
        "mean_b": r.mean_b,
        "difference": d.mean.value,
        "difference_low": d.mean.low,
        "difference_high": d.mean.high,
        "iqm_difference": d.iqm.value,
        "iqm_difference_low": d.iqm.low,
        "iqm_difference_high": d.iqm.high,
        "probability_of_improvement": d.improvement.value,
        "probability_of_improvement_low": d.improvement.low,
        "probability_of_improvement_high": d.improvement.high,
        "verdict": r.verdict,
    }


def write_comparison(runs: list[RunData], rows: list[Row], out: Path) -> list[Path]:
    """comparison.csv, comparison.json, comparison.md and differences.png in out."""
    from dronecoach.reporting import md_table

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dicts = [_row_dict(r) for r in rows]
    paths = [out / "comparison.csv", out / "comparison.json", out / "comparison.md"]
    with paths[0].open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(dicts[0]) if dicts else ["scenario"])
        writer.writeheader()
        writer.writerows(dicts)
    clean = [
        {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in d.items()}
        for d in dicts
    ]
    paths[1].write_text(
        json.dumps({"runs": [str(r.path) for r in runs], "rows": clean}, indent=1) + "\n"
    )
    base = runs[0]
    lines = [
        f"# Comparison against `{base.label}`",
        f"Runs: {', '.join(f'`{r.label}` ({r.path}, seed {r.seed})' for r in runs)}. Each "
        "agent's mean per episode is its score; *difference* is the later run minus "
        f"`{base.label}`, with a bootstrap 95 % interval (2000 resamples); *paired* where the "
        "root seeds match (agent i of both runs has the same seed, so the per-agent "
        "differences are resampled), unpaired otherwise; *all (stratified)*: every scenario at "
        "once, agents resampled within each scenario (stratified bootstrap). *IQM*: "
        "interquartile mean; "
        "*P(better)*: probability that an agent of the later run scores higher (for steps: "
        "more steps) than one of the first (Agarwal et al. 2021).",
    ]
    shared = {(r.scenario, r.condition) for r in rows}
    only = [k for r in runs for k in r.scores if k not in shared]
    if only:
        lines.append(
            "Not compared (in one run only): " + ", ".join(sorted({f"{s}/{c}" for s, c in only}))
        )
    for reading, (_, label, better) in READINGS.items():
        sel = [r for r in rows if r.reading == reading]
        if not sel:
            continue
        lines += [
            f"## {label} ({'higher' if better else 'lower'} is better)",
            md_table(
                [
                    "scenario",
                    "condition",
                    "run",
                    base.label,
                    "run's",
                    "difference [95 % CI]",
                    "IQM difference",
                    "P(better)",
                    "paired",
                    "verdict",
                ],
                [
                    [
                        r.scenario,
                        r.condition,
                        r.b,
                        f"{r.mean_a:.1f}",
                        f"{r.mean_b:.1f}",
                        r.diff.mean.show(),
                        r.diff.iqm.show(),
                        r.diff.improvement.show(2),
                        "yes" if r.diff.paired else "no",
                        r.verdict,
                    ]
                    for r in sel
                ],
            ),
        ]
    main = [r for r in rows if r.reading == "return"]
    verdicts = [f"{r.scenario}/{r.condition}: {r.verdict}" for r in main]
    lines += ["## Verdict (environment return)", "; ".join(verdicts) + "." if verdicts else "–"]
    lines.append("![differences](differences.png)")
    paths[2].write_text("\n\n".join(lines) + "\n")
    if rows:
        paths.append(differences_figure(dicts, out / "differences.png"))
    return paths


def differences_figure(rows: list[dict], path: Path) -> Path:
    """One panel per reading: each cell's difference with its 95 % interval, 0 marked."""
    from dronecoach.reporting import PALETTE, figure, save

    readings = list(dict.fromkeys(r["reading"] for r in rows))
    runs = list(dict.fromkeys(r["b"] for r in rows))
    cells = list(dict.fromkeys((r["scenario"], r["condition"]) for r in rows))
    fig = figure(figsize=(4.2 * len(readings), 1.2 + 0.38 * len(cells) * len(runs)))
    axes = fig.subplots(1, len(readings), squeeze=False, sharey=True)[0]
    for ax, reading in zip(axes, readings, strict=True):
        for j, run in enumerate(runs):
            sel = {
                (r["scenario"], r["condition"]): r
                for r in rows
                if r["reading"] == reading and r["b"] == run
            }
            ys, xs, lo, hi = [], [], [], []
            for i, cell in enumerate(cells):
                if cell in sel:
                    r = sel[cell]
                    ys.append(i + (j - (len(runs) - 1) / 2) * 0.25)
                    xs.append(r["difference"])
                    lo.append(
                        r["difference"] - r["difference_low"]
                        if np.isfinite(r["difference_low"])
                        else 0
                    )
                    hi.append(
                        r["difference_high"] - r["difference"]
                        if np.isfinite(r["difference_high"])
                        else 0
                    )
            ax.errorbar(
                xs,
                ys,
                xerr=[lo, hi],
                fmt="o",
                color=PALETTE[j % 7],
                capsize=3,
                label=f"{run} − {rows[0]['a']}",
            )
        ax.axvline(0, color="0.3", lw=0.8)
        ax.set_title(READINGS[reading][1], fontsize=10)
        ax.set_xlabel("difference of means (95 % CI)")
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(range(len(cells)), [f"{s} / {c}" for s, c in cells])
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(
        f"Differences against {rows[0]['a']}, per scenario / condition (mean over agents)",
        fontsize=10,
    )
    fig.tight_layout()
    return save(fig, path)
