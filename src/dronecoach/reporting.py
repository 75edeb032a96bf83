"""What every report shares: markdown tables, and figures drawn without pyplot.

Figures use matplotlib's object API on the Agg canvas: no pyplot state machine to import
(about a third of matplotlib's import time) and nothing to close. Import this module only
where a figure is drawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 110


def figure(**kwargs) -> Figure:
    """A new figure on its own Agg canvas (kwargs as for `Figure`: figsize, layout, ...)."""
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Write the figure as a PNG (parent folders made) and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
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
    """Save a confusion matrix (counts or rates; rows = intended) as a PNG heat map."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (len(row_labels), len(col_labels)):
        raise ValueError(f"matrix {m.shape} does not fit {len(row_labels)}x{len(col_labels)}")
    fig = figure(
        figsize=(1.0 + 0.6 * len(col_labels), 1.4 + 0.5 * len(row_labels)), layout="constrained"
    )
    ax = fig.subplots()
    rates = m / np.maximum(m.sum(axis=1, keepdims=True), 1e-12)
    ax.imshow(rates, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(len(col_labels)), col_labels, rotation=45, ha="right")
    ax.set_yticks(range(len(row_labels)), row_labels)
    ax.set_xlabel("delivered")
    ax.set_ylabel("intended")
    ax.set_title(title, fontsize=10, wrap=True)
    integral = np.allclose(m, np.round(m))
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if m[i, j]:
                text = f"{round(m[i, j]):.0f}" if integral else f"{m[i, j]:.2f}"
                color = "white" if rates[i, j] > 0.5 else "black"
                ax.text(j, i, text, ha="center", va="center", fontsize=7, color=color)
    return save(fig, path)
