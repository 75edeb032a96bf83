"""What every report shares: markdown tables, figures, and the process that draws them.

Figures use matplotlib's object API on the Agg canvas: no pyplot state machine to import
(about a third of matplotlib's import time) and nothing to close. matplotlib itself is imported
only when a figure is made.

A `Painter` draws a report's figures. Started first thing in a command, it forks a process
that imports matplotlib while the command imports its own libraries and trains, then draws
the figures it is sent while the command writes its tables: on two cores the figures cost
little wall time. Where forking is not safe (not Linux, other threads running) it draws in
the calling process, and any figure the other process failed to draw is drawn again here.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DPI = 110
# The formats every figure is written in (the first is the one reports embed), and the DPI of
# raster formats: `configure` sets them, before a Painter forks, from --figure-format / --dpi.
FORMATS: tuple[str, ...] = ("png",)
FIGURE_FORMATS = ("png", "svg", "pdf")
# Okabe & Ito's colour-blind-safe palette (Wong, Nature Methods 8:441, 2011), black last.
PALETTE = (
    "#0072B2",
    "#E69F00",
    "#009E73",
    "#D55E00",
    "#CC79A7",
    "#56B4E9",
    "#F0E442",
    "#000000",
)
# Confusion matrices: what the channel turned into no advice at all (one name everywhere).
REJECTED = "rejected"


def configure(formats: Sequence[str] = ("png",), dpi: int = 110) -> None:
    """Set the figure formats (png first is what reports embed) and raster DPI."""
    global FORMATS, DPI
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        from dronecoach.errors import UserError

        raise UserError(
            f"--figure-format {','.join(formats)}: use one or more of {', '.join(FIGURE_FORMATS)}"
        )
    if not 20 <= dpi <= 1200:
        from dronecoach.errors import UserError

        raise UserError(f"--dpi must be between 20 and 1200, got {dpi}")
    FORMATS = ("png", *(f for f in dict.fromkeys(formats) if f != "png"))
    DPI = dpi


def figure(**kwargs) -> Figure:
    """A new figure on its own Agg canvas (kwargs as for `Figure`: figsize, layout, ...)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Write the figure as a PNG (parent folders made), and beside it in every other format
    of FORMATS (same name, other suffix); returns the PNG's path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, pil_kwargs={"compress_level": 3})
    for fmt in FORMATS:
        if fmt != "png":
            fig.savefig(path.with_suffix(f".{fmt}"), dpi=DPI)
    return path


def md_table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    """A markdown table; each cell shown with str() (format numbers first)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def plot_confusion(
    matrix: np.ndarray,
    row_labels: Sequence[str],
    col_labels: Sequence[str],
    path: str | Path,
    title: str,
) -> Path:
    """Save a confusion matrix (counts or rates; rows = intended) as a heat map: colour is the
    share of its row (row-normalised, one 0-100 % scale with a colour bar), each cell
    written as its count (or rate) and share; a last column named "nothing" is shown as
    REJECTED."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (len(row_labels), len(col_labels)):
        raise ValueError(f"matrix {m.shape} does not fit {len(row_labels)}x{len(col_labels)}")
    col_labels = [REJECTED if c == "nothing" else c for c in col_labels]
    fig = figure(
        figsize=(2.0 + 0.75 * len(col_labels), 1.6 + 0.55 * len(row_labels)), layout="constrained"
    )
    ax = fig.subplots()
    totals = m.sum(axis=1, keepdims=True)
    rates = m / np.maximum(totals, 1e-12)
    image = ax.imshow(100 * rates, cmap="Blues", vmin=0, vmax=100)
    bar = fig.colorbar(image, ax=ax, shrink=0.85)
    bar.set_label("% of the row (intended command)")
    ax.set_xticks(range(len(col_labels)), col_labels, rotation=45, ha="right")
    ax.set_yticks(
        range(len(row_labels)),
        [f"{r} (n={t:.0f})" for r, t in zip(row_labels, totals[:, 0], strict=True)],
    )
    ax.set_xlabel("delivered")
    ax.set_ylabel("intended")
    ax.set_title(title, fontsize=10, wrap=True)
    integral = np.allclose(m, np.round(m))
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if m[i, j]:
                count = f"{round(m[i, j]):.0f}" if integral else f"{m[i, j]:.2f}"
                color = "white" if rates[i, j] > 0.5 else "black"
                ax.text(
                    j,
                    i,
                    f"{count}\n{100 * rates[i, j]:.0f} %",
                    ha="center",
                    va="center",
                    fontsize=6.5,
                    color=color,
                )
    return save(fig, path)


def _call(target: str, args: tuple) -> Any:
    """Call "package.module:function" with args."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)(*args)


class Painter:
    """Draws figures, in a forked process when started so (see the module docstring).

    `draw(target, *args)` queues one figure: `target` is "module:function", args picklable;
    `close()` waits until every figure is on disk and returns their paths.
    """

    def __init__(self) -> None:
        """A painter that draws in this process."""
        self._jobs: list[tuple[str, tuple]] = []
        self._pid: int | None = None

    @classmethod
    def start(cls, warm: Sequence[str] = ()) -> Painter:
        """A painter with its own process where forking is safe; `warm`: what that process
        does at once, while it waits for figures ("module" imports, "module:function" calls)."""
        painter = cls()
        if sys.platform.startswith("linux") and threading.active_count() == 1:
            painter._fork(warm)
        return painter

    def _fork(self, warm: Sequence[str]) -> None:
        jobs_r, jobs_w = os.pipe()
        done_r, done_w = os.pipe()
        # A figure's data (a large run's per-agent costs are hundreds of KB) should not wait in
        # the pipe while the figure process draws the one before: room for 1 MiB where Linux
        # allows it (F_SETPIPE_SZ; the default is 64 KiB).
        with contextlib.suppress(OSError, AttributeError):
            import fcntl

            fcntl.fcntl(jobs_w, getattr(fcntl, "F_SETPIPE_SZ", 1031), 1 << 20)
        pid = os.fork()
        if pid == 0:  # the figure process: never returns
            os.close(jobs_w)
            os.close(done_r)
            status = 0
            try:
                for target in warm:  # "module" to import, or "module:function" to call
                    if ":" in target:
                        _call(target, ())
                    else:
                        importlib.import_module(target)
                with os.fdopen(jobs_r, "rb") as jobs, os.fdopen(done_w, "wb") as done:
                    while (job := pickle.load(jobs)) is not None:
                        try:
                            _call(*job)
                            pickle.dump(None, done)
                        except Exception as exc:
                            pickle.dump(f"{type(exc).__name__}: {exc}", done)
                        done.flush()
            except BaseException:
                status = 1
            finally:
                os._exit(status)
        os.close(jobs_r)
        os.close(done_w)
        self._pid = pid
        self._jobs_w = os.fdopen(jobs_w, "wb")
        self._done_r = os.fdopen(done_r, "rb")

    def draw(self, target: str, *args: Any) -> None:
        self._jobs.append((target, args))
        if self._pid is None:
            _call(target, args)
            return
        try:
            pickle.dump((target, args), self._jobs_w)
            self._jobs_w.flush()
        except OSError:  # the figure process is gone: close() draws what it did not
            pass

    def close(self) -> None:
        """Wait for every figure; draw here whatever the figure process could not."""
        if self._pid is None:
            return
        answers: list[str | None] = []
        try:
            pickle.dump(None, self._jobs_w)
            self._jobs_w.close()
            for _ in self._jobs:
                answers.append(pickle.load(self._done_r))
        except (OSError, EOFError, pickle.UnpicklingError):
            pass  # the figure process died: what it did not answer is drawn below
        finally:
            self._done_r.close()
            os.waitpid(self._pid, 0)
            self._pid = None
        done = self._jobs[: len(answers)]
        failed = [job for job, answer in zip(done, answers, strict=True) if answer is not None]
        failed += self._jobs[len(answers) :]
        for job in failed:
            _call(*job)

    def kill(self) -> None:
        """Stop the figure process now (the command was interrupted)."""
        if self._pid is not None:
            os.kill(self._pid, 9)
            os.waitpid(self._pid, 0)
            self._pid = None

    def __enter__(self) -> Painter:
        return self

    def __exit__(self, kind, *rest) -> None:
        if kind is None:
            self.close()
        else:
            self.kill()
