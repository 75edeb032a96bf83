"""Shared helpers of the speech tests: a small synthesised corpus and a CLI runner."""

from __future__ import annotations

import atexit
import shutil
import tempfile
from functools import cache
from pathlib import Path

from dronecoach.speech.corpus import build_corpus
from dronecoach.speech.dictionary import load_dictionary

# The package versions the accuracy floors were measured with (ci-constraints.txt).
PINNED = Path(__file__).resolve().parents[1] / "ci-constraints.txt"


@cache
def small_corpus(snr: float = 40.0) -> Path:
    """First 2 speakers x 3 takes of every command in en and es (156 clips), built once."""
    root = Path(tempfile.mkdtemp(prefix="dronecoach-speech-test-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    build_corpus(root, load_dictionary(), ["en", "es"], (snr,), seed=7, speakers=2)
    return root / f"snr{snr:g}"


def run_cli(argv: list[str]) -> int:
    """dronecoach.cli.main."""
    from dronecoach.cli import main

    return main(argv)


def pinned_versions() -> dict[str, str]:
    out = {}
    for line in PINNED.read_text().splitlines():
        if "==" in line and not line.startswith("#"):
            name, _, version = line.partition("==")
            out[name.strip().lower()] = version.strip()
    return out
