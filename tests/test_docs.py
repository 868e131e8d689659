"""Every code block of the tutorial, and every Python block of the README and docs/, runs.

Blocks of one page run in order in one fresh folder: Python blocks share one namespace (as in a
notebook), ``bash`` blocks run in a shell whose PATH starts with this interpreter's folder (its
``underact`` and ``python``). The README's and the reference pages' shell blocks are command
references with placeholders (HAND.xml, …) and long studies; the tutorial's run as written.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```(\w+)\n(.*?)^```$", re.DOTALL | re.MULTILINE)
TUTORIAL = ROOT / "docs" / "tutorial.md"
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])


def blocks(page: Path) -> list[tuple[str, str]]:
    """(language, code) of the fenced blocks of a page, in order."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(page.read_text(encoding="utf-8"))]


def run_page(page: Path, folder: Path, languages: set[str]) -> int:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}"
                                 f"{os.environ.get('PATH', '')}", MPLBACKEND="Agg")
    namespace: dict[str, object] = {"__name__": "__main__"}  # as in a notebook, or a script
    ran = 0
    cwd = Path.cwd()
    os.chdir(folder)
    try:
        for index, (language, code) in enumerate(blocks(page)):
            if language not in languages:
                continue
            where = f"{page.name}, block {index} ({language})"
            if language == "python":
                exec(compile(code, where, "exec"), namespace)  # noqa: S102
            else:
                done = subprocess.run(["bash", "-euo", "pipefail", "-c", code], env=env,
                                      capture_output=True, text=True, timeout=600)
                assert done.returncode == 0, f"{where} failed:\n{code}\n{done.stderr[-3000:]}"
            ran += 1
    finally:
        os.chdir(cwd)
    return ran


def test_the_tutorial_runs(tmp_path: Path) -> None:
    languages = {language for language, _ in blocks(TUTORIAL)}
    assert languages == {"python", "bash"}  # nothing in another fence that would not run
    assert run_page(TUTORIAL, tmp_path, {"python", "bash"}) == len(blocks(TUTORIAL))
    for made in ("pool.json", "runs/sweep/fig3.png", "runs/opt/design.json", "grasp.png",
                 "runs/sweep-report/index.html"):
        assert (tmp_path / made).stat().st_size > 0, made


@pytest.mark.parametrize("page", [p for p in PAGES if p != TUTORIAL and any(
    language == "python" for language, _ in blocks(p))], ids=lambda p: p.name)
def test_python_blocks_of_the_docs_run(page: Path, tmp_path: Path) -> None:
    assert run_page(page, tmp_path, {"python"}) > 0
