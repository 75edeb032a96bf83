"""The docs' examples run as written: every shell or Python block of README.md and docs/*.md
marked `<!-- runnable -->` (the line before its fence) runs in a scratch folder holding a copy
of examples/, a file's blocks in order, and must exit 0. The README's experiment file is the
file it names."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARK = "<!-- runnable -->"
BLOCK = re.compile(r"<!-- runnable -->\n```(bash|sh|python)[^\n]*\n(.*?)\n```", re.S)


def runnable(path: Path) -> list[tuple[str, str]]:
    text = path.read_text()
    blocks = BLOCK.findall(text)
    assert len(blocks) == text.count(MARK), f"{path.name}: a {MARK} mark not before a fence"
    return blocks


DOCS = [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))] if runnable(p)]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_runnable_blocks_run(doc, tmp_path):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["COLUMNS"] = "120"
    for lang, code in runnable(doc):
        cmd = (
            [sys.executable, "-c", code]
            if lang == "python"
            else ["bash", "-euo", "pipefail", "-c", code]
        )
        done = subprocess.run(
            cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
        )
        assert done.returncode == 0, (
            f"{doc.name} block failed:\n{code}\n{done.stdout}\n{done.stderr}"
        )


def test_readme_experiment_is_the_example_file():
    text = (ROOT / "README.md").read_text()
    start = text.index("An experiment file, `examples/my_experiment.toml`")
    block = re.search(r"```toml\n(.*?)```", text[start:], re.S).group(1)
    assert block == (ROOT / "examples" / "my_experiment.toml").read_text()
