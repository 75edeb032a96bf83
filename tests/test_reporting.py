"""The painter draws every figure it is sent, in its own process or, failing that, here."""

import os
import subprocess
import sys
import threading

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


# The painter forks only while its process has one thread. A test runner may have others
# (pytest-xdist's workers do), so the forking cases run in a fresh interpreter.
FRESH = """
import os, signal, sys
from pathlib import Path
sys.path.insert(0, {here!r})
from test_reporting import _draw_two, _is_png
from dronecoach.reporting import Painter
painter = Painter.start(warm=("dronecoach.reporting",))
forked = painter._pid is not None
if {kill} and forked:
    os.kill(painter._pid, signal.SIGKILL)  # the figure process dies before any figure
paths = _draw_two(painter, Path({folder!r}))
painter.close()
print(forked, all(_is_png(p) for p in paths), painter._pid)
"""


def _fresh_painter(folder, kill: bool) -> str:
    code = FRESH.format(here=os.path.dirname(__file__), folder=str(folder), kill=kill)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the painter forks on Linux only")
def test_a_started_painter_draws_in_another_process(tmp_path):
    assert _fresh_painter(tmp_path, kill=False) == ["True", "True", "None"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the painter forks on Linux only")
def test_figures_the_process_did_not_draw_are_drawn_here(tmp_path):
    assert _fresh_painter(tmp_path, kill=True) == ["True", "True", "None"]


def test_with_other_threads_running_it_draws_here(tmp_path):
    """Forking beside other threads can copy a held lock into the child: no process then."""
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        with Painter.start() as painter:
            assert painter._pid is None
            paths = _draw_two(painter, tmp_path)
            assert all(_is_png(p) for p in paths)  # drawn at once, here
    finally:
        stop.set()
        other.join()


def test_a_figure_that_fails_raises_here(tmp_path):
    with pytest.raises(ValueError, match="does not fit"), Painter.start() as painter:
        painter.draw(CONFUSION, np.eye(3), ["a"], ["a"], tmp_path / "bad.png", "bad")
        painter.close()


def test_md_table():
    assert md_table(["a", "b"], [[1, "x"]]) == "| a | b |\n|---|---|\n| 1 | x |"
