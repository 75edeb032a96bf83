"""A sweep folder: the resolved `sweep.toml` it holds, and the check that a sweep belongs there."""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path

import tomli_w

from dronecoach.errors import UserError
from dronecoach.sweep.spec import Plan, load_sweep, parse_sweep


def fingerprint(plan: Plan) -> str:
    """Identity of a sweep: the hash of its run keys in order."""
    return hashlib.sha256("\n".join(r.key for r in plan.runs).encode()).hexdigest()[:16]


def resolved_toml(plan: Plan) -> str:
    """A self-contained sweep file: base inlined, axes as value lists."""
    data = plan.spec.model_dump(mode="json", exclude_none=True)
    data["base"] = plan.base.model_dump(mode="json", exclude_none=True)
    data["axes"] = {k: list(v) for k, v in plan.axes.items()}
    return f"# fingerprint = {fingerprint(plan)}\n" + tomli_w.dumps(data)


def prepare(file: Path | None, out: Path, resume: bool) -> Plan:
    """The plan to run in `out`, checking it against what the folder already holds."""
    saved = out / "sweep.toml"
    if file is None:
        if not resume:
            raise UserError("give a sweep file, or --resume with --out DIR to finish DIR's sweep")
        if not saved.exists():
            raise UserError(f"{out}: no sweep to resume here (no sweep.toml)")
        return parse_sweep(tomllib.loads(saved.read_text()), source=str(saved), base_dir=out)
    plan = load_sweep(file)
    if saved.exists():
        first = next(iter(saved.read_text().splitlines()), "")
        if first != f"# fingerprint = {fingerprint(plan)}" and not resume:
            raise UserError(
                f"{out} holds a different sweep; choose another --out, or pass --resume to add "
                f"this sweep's runs to the same store"
            )
    out.mkdir(parents=True, exist_ok=True)
    tmp = saved.with_suffix(".toml.tmp")
    tmp.write_text(resolved_toml(plan))
    tmp.replace(saved)
    return plan
