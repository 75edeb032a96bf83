"""Pictures of a physics flight: a top-down trajectory plot and an animation file."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dronecoach.core.grid import CELL_SIZE, PILLAR_DIAMETER, GridMap
from dronecoach.errors import UserError
from dronecoach.physics.model import exit_side


def plot_trajectory(
    grid: GridMap,
    path: np.ndarray,
    out: str | Path,
    collisions: Sequence[tuple[float, float]] = (),
    title: str = "",
) -> Path:
    """Save a top-down PNG of the arena with the flown path (N x 3 positions, metres)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    w, h = grid.width * CELL_SIZE, grid.height * CELL_SIZE
    fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
    for k in range(grid.width + 1):
        ax.axvline(k * CELL_SIZE, color="0.88", lw=0.6, zorder=0)
    for k in range(grid.height + 1):
        ax.axhline(k * CELL_SIZE, color="0.88", lw=0.6, zorder=0)
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, lw=3, ec="0.35"))
    tx, ty = grid.target
    ax.add_patch(Rectangle((tx, ty), CELL_SIZE, CELL_SIZE, color=(0.55, 0.85, 0.55), zorder=1))
    side = exit_side(grid)
    if side is not None:
        gap = {
            "north": ((tx, h), (tx + 1, h)),
            "south": ((tx, 0), (tx + 1, 0)),
            "east": ((w, ty), (w, ty + 1)),
            "west": ((0, ty), (0, ty + 1)),
        }[side]
        ax.plot(*zip(*gap, strict=True), color="white", lw=4, zorder=2)
        ax.text(tx + 0.5, ty + 0.85, "exit", ha="center", va="center", fontsize=8, zorder=3)
    for x, y in grid.pillars:
        ax.add_patch(Circle((x + 0.5, y + 0.5), PILLAR_DIAMETER / 2, color="0.4", zorder=2))
    draw_boxes(ax, grid)
    if len(path):
        ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=1.6, zorder=4, label="flown path")
        ax.plot(*path[0, :2], "o", color="tab:green", zorder=5, label="start")
        ax.plot(*path[-1, :2], "s", color="tab:red", zorder=5, label="end")
    if collisions:
        cx, cy = zip(*collisions, strict=True)
        ax.plot(cx, cy, "x", color="tab:red", ms=9, mew=2, zorder=5, label="collision")
    ax.set_xlim(-0.3, w + 0.3)
    ax.set_ylim(-0.3, h + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title or f"{grid.name}: top-down trajectory")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out)
    plt.close(fig)
    return out


def animation_error(fmt: str) -> str | None:
    """Why an animation in `fmt` ("gif", "mp4") cannot be written here, or None: checked
    before any flight, so a missing dependency costs nothing."""
    import importlib.util

    if fmt == "mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        return (
            "MP4 output needs the imageio-ffmpeg package (pip install 'dronecoach[mp4]' or "
            "imageio-ffmpeg); or write a .gif (--format gif)"
        )
    return None


def caption(frame: np.ndarray, text: str) -> np.ndarray:
    """The frame with `text` written on a dark band along its top (step, action, outcome)."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(np.asarray(frame, dtype=np.uint8)).convert("RGB")
    size = max(11, image.height // 22)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: one bitmap size
        font = ImageFont.load_default()
    draw = ImageDraw.Draw(image, "RGBA")
    draw.rectangle((0, 0, image.width, size + 8), fill=(0, 0, 0, 170))
    draw.text((6, 4), text, fill=(255, 255, 255), font=font)
    return np.asarray(image)


def draw_boxes(ax, grid: GridMap) -> None:
    """Walls and furniture of a map with heights on a top-down matplotlib axes: a wall fills
    its cell, furniture is its footprint shaded by its top (hanging pieces blue), labelled
    with its heights in metres."""
    from matplotlib.patches import Rectangle

    tops = {1.0: "#f6d58a", 2.0: "#d9933d", 3.0: "#8c5a2b"}
    for x, y, kind in grid.boxes():
        if kind.char == "#":
            continue
        if kind.footprint >= CELL_SIZE:
            ax.add_patch(Rectangle((x, y), CELL_SIZE, CELL_SIZE, color="0.3", zorder=2))
            continue
        m = (CELL_SIZE - kind.footprint) / 2
        colour = "#9cc3e6" if kind.bottom > 0 else tops.get(kind.top, "0.5")
        ax.add_patch(
            Rectangle((x + m, y + m), kind.footprint, kind.footprint, color=colour, zorder=2)
        )
        ax.text(
            x + 0.5,
            y + 0.5,
            f"{kind.bottom:g}-{kind.top:g}",
            ha="center",
            va="center",
            fontsize=6,
            zorder=3,
        )


def write_animation(
    frames: Sequence[np.ndarray],
    out: str | Path,
    fps: int,
    captions: Sequence[str] | None = None,
) -> Path:
    """Write frames as a GIF (always available) or an MP4 (needs the imageio-ffmpeg package);
    `captions`: a line of text per frame, written on it."""
    import imageio.v3 as iio

    out = Path(out)
    if not frames:
        raise UserError("no frames were recorded; nothing to animate")
    if captions is not None:
        frames = [caption(f, c) for f, c in zip(frames, captions, strict=True)]
    if out.suffix.lower() == ".gif":
        iio.imwrite(out, np.stack(frames), duration=1000 / fps, loop=0)
    elif out.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise UserError(
                "MP4 output needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
                "or write a .gif"
            ) from None
        import imageio.v2 as iio2

        iio2.mimwrite(out, list(frames), fps=fps, macro_block_size=1)
    else:
        raise UserError(f"animation file {out} must end in .gif or .mp4")
    return out
