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


def check_resumable(file: Path | None, out: Path, resume: bool) -> None:
    """Without a sweep file there must be --resume and a sweep in `out` (checked first, before
    the folder is created or locked)."""
    if file is None:
        if not resume:
            raise UserError("give a sweep file, or --resume with --out DIR to finish DIR's sweep")
        if not (out / "sweep.toml").exists():
            raise UserError(f"{out}: no sweep to resume here (no sweep.toml)")


def prepare(file: Path | None, out: Path, resume: bool, notes: list[str] | None = None) -> Plan:
    """The plan to run in `out`, checking it against what the folder already holds.

    The saved sweep.toml's first line is the fingerprint of the sweep last run here; a resumed
    folder whose sweep.toml was edited gets the new fingerprint (and a note in `notes`), so the
    folder never refuses its own file later nor accepts the old one without --resume.
    """
    check_resumable(file, out, resume)
    saved = out / "sweep.toml"
    if file is None:
        text = saved.read_text()
        plan = parse_sweep(tomllib.loads(text), source=str(saved), base_dir=out)
        line, old = f"# fingerprint = {fingerprint(plan)}", _first_line(text)
        if old != line:
            marked = old.startswith("# fingerprint = ")
            _write(saved, line + "\n" + (text.split("\n", 1)[1] if marked else text))
            was = old.removeprefix("# fingerprint = ") if marked else "none"
            if notes is not None:
                notes.append(
                    f"{saved} was edited since the last pass; its fingerprint is now "
                    f"{fingerprint(plan)} (was {was})"
                )
        return plan
    plan = load_sweep(file)
    same = (
        saved.exists() and _first_line(saved.read_text()) == f"# fingerprint = {fingerprint(plan)}"
    )
    if saved.exists() and not same and not resume:
        raise UserError(
            f"{out} holds a different sweep; choose another --out, or pass --resume to add "
            f"this sweep's runs to the same store"
        )
    out.mkdir(parents=True, exist_ok=True)
    _write(saved, resolved_toml(plan))
    return plan


def _first_line(text: str) -> str:
    return next(iter(text.splitlines()), "")


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(".toml.tmp")
    tmp.write_text(text)
    tmp.replace(path)
