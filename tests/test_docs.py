"""Code in the README and in docstrings runs as written."""

from __future__ import annotations

import doctest
import re
from pathlib import Path

import pytest

import underact.analysis.equilibrium

ROOT = Path(__file__).resolve().parents[1]


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)


@pytest.mark.parametrize("index", range(len(python_blocks(ROOT / "README.md"))))
def test_readme_python_blocks_run(index):
    exec(compile(python_blocks(ROOT / "README.md")[index], f"README.md block {index}", "exec"),
         {})


DOC_PAGES = sorted((ROOT / "docs").glob("*.md"))
DOC_BLOCKS = [(page, i) for page in DOC_PAGES for i in range(len(python_blocks(page)))]


@pytest.mark.parametrize(("page", "index"), DOC_BLOCKS,
                         ids=[f"{p.name}-{i}" for p, i in DOC_BLOCKS])
def test_docs_python_blocks_run(page, index):
    exec(compile(python_blocks(page)[index], f"{page.name} block {index}", "exec"), {})


def test_docstring_examples_run():
    failures, tried = doctest.testmod(underact.analysis.equilibrium, optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failures == 0
