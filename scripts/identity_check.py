"""Do a change's outputs keep their bytes? Run the reference cases, then compare two folders.

    python scripts/identity_check.py make DEST     # paper, paper-fitted, agents = 200, sweep_small
    python scripts/identity_check.py compare BEFORE AFTER

`make` runs, with the `dronecoach` of this interpreter (point PYTHONPATH at another checkout's
src/ to make the "before" folder): `run paper`, `run paper-fitted`, the paper preset with
`agents = 200` (voice-free), and `sweep examples/sweep_small.toml`. `compare` checks
summary.csv, episodes.csv, runs.csv, cells.csv and trainers.csv cell by cell, leaving out
wall-time columns (names with "wall" or "seconds"); exit status 1 on any difference.
"""

from __future__ import annotations

import csv
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TABLES = [
    *(
        f"{run}/{name}"
        for run in ("paper", "fitted", "p200")
        for name in ("summary.csv", "episodes.csv")
    ),
    "sweep/runs.csv",
    "sweep/cells.csv",
    "sweep/trainers.csv",
]


def make(dest: Path) -> None:
    dest.mkdir(parents=True, exist_ok=False)
    paper = (files("dronecoach.presets") / "paper.toml").read_text()
    p200 = dest / "paper200.toml"
    p200.write_text(paper.replace("\nagents = 20\n", "\nagents = 200\n"))
    cli = [sys.executable, "-m", "dronecoach"]
    for args in (
        ["run", "paper", "--out", str(dest / "paper"), "--quiet"],
        ["run", "paper-fitted", "--out", str(dest / "fitted"), "--quiet"],
        ["run", str(p200), "--out", str(dest / "p200"), "--quiet"],
        ["sweep", str(ROOT / "examples" / "sweep_small.toml"), "--out", str(dest / "sweep")],
    ):
        subprocess.run([*cli, *args], check=True, stdout=subprocess.DEVNULL)


def compare(before: Path, after: Path) -> int:
    bad = 0
    for name in TABLES:
        a, b = before / name, after / name
        if not (a.exists() and b.exists()):
            print(f"MISSING {name}")
            bad += 1
            continue
        ra, rb = list(csv.reader(a.open())), list(csv.reader(b.open()))
        wall = {i for i, c in enumerate(ra[0]) if "wall" in c or "seconds" in c}

        def keep(row: list[str], wall: set[int] = wall) -> list[str]:
            return [v for i, v in enumerate(row) if i not in wall]

        same = ra[0] == rb[0] and [keep(r) for r in ra] == [keep(r) for r in rb]
        print(f"{'OK  ' if same else 'DIFF'} {name}: {len(ra) - 1} rows")
        bad += not same
    return 1 if bad else 0


def main() -> int:
    if len(sys.argv) == 3 and sys.argv[1] == "make":
        make(Path(sys.argv[2]))
        return 0
    if len(sys.argv) == 4 and sys.argv[1] == "compare":
        return compare(Path(sys.argv[2]), Path(sys.argv[3]))
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main())
