"""The painter draws every figure it is sent, in its own process or, failing that, here."""

import os
import signal

import numpy as np
import pytest

from dronecoach.reporting import Painter, md_table

CONFUSION = "dronecoach.reporting:plot_confusion"


def _draw_two(painter: Painter, folder) -> list:
    paths = [folder / f"c{i}.png" for i in range(2)]
    for i, path in enumerate(paths):
        painter.draw(CONFUSION, np.eye(2) * (i + 1), ["a", "b"], ["a", "b"], path, f"m{i}")
    return paths


def _is_png(path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_started_painter_draws_in_another_process(tmp_path):
    with Painter.start(warm=("dronecoach.reporting",)) as painter:
        forked = painter._pid is not None
        paths = _draw_two(painter, tmp_path)
    assert all(_is_png(p) for p in paths)
    if os.name == "posix" and os.uname().sysname == "Linux":
        assert forked


def test_figures_the_process_did_not_draw_are_drawn_here(tmp_path):
    painter = Painter.start()
    if painter._pid is None:
        pytest.skip("no figure process on this platform")
    os.kill(painter._pid, signal.SIGKILL)  # the figure process dies before any figure
    paths = _draw_two(painter, tmp_path)
    painter.close()
    assert all(_is_png(p) for p in paths)


def test_a_figure_that_fails_raises_here(tmp_path):
    with pytest.raises(ValueError, match="does not fit"), Painter.start() as painter:
        painter.draw(CONFUSION, np.eye(3), ["a"], ["a"], tmp_path / "bad.png", "bad")
        painter.close()


def test_md_table():
    assert md_table(["a", "b"], [[1, "x"]]) == "| a | b |\n|---|---|\n| 1 | x |"
