"""Which world explains the paper? Fit the paper's unstated choices to its Table.

`fit.runner` expands and scores the settings (`fit.score`), `fit.report` writes what was
found; `run_fit` here runs the two in order.
"""

from __future__ import annotations

from pathlib import Path

from dronecoach.errors import UserError
from dronecoach.fit.report import write_fit_report
from dronecoach.fit.runner import FitSpec, Setting, collect
from dronecoach.parallel import Executor
from dronecoach.sweep.runner import run_sweep
from dronecoach.sweep.spec import Plan
from dronecoach.sweep.store import Store


def run_fit(
    spec: FitSpec,
    plan: Plan,
    out: Path,
    executor: Executor | None = None,
    progress: bool = True,
    target: dict[tuple[str, str], tuple[float, float]] | None = None,
    what: str = "fit",
) -> tuple[list[Setting], dict[str, Path]]:
    """Run (or resume) the fit's sweep in out/sweep, score the settings, write the report."""
    out = Path(out)
    run_sweep(plan, out / "sweep", executor, progress=progress, plots=False, what=what)
    with Store(out / "sweep" / "store.sqlite") as store:
        settings = collect(plan, store, spec, target)
    if not settings:
        raise UserError(f"no setting of the fit finished; see {out / 'sweep' / 'report.md'}")
    paths = write_fit_report(spec, plan, settings, out)
    return settings, paths
