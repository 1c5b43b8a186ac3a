"""The public API and every import the README, the docs and the notebooks show (issue 19: the
layout may move modules, never a user's import without updating it)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import rhc_toolbox

ROOT = Path(__file__).parents[1]
IMPORT = re.compile(r"^\s*(from rhc_toolbox[\w.]* import [\w, ]+|import rhc_toolbox[\w.]*)\s*$")


def shown_imports() -> list[tuple[str, str]]:
    """(where, line) of every rhc_toolbox import in the README, the docs and the
    notebooks' code."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    found = [(page.name, line) for page in pages for line in page.read_text().splitlines()]
    for notebook in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(notebook.read_text())["cells"]
        for cell in cells:
            if cell["cell_type"] == "code":
                found += [(notebook.name, line.rstrip("\n")) for line in cell["source"]]
    return [(where, line.strip()) for where, line in found if IMPORT.match(line)]


def test_the_readme_and_notebooks_show_imports() -> None:
    where = {w for w, _ in shown_imports()}
    assert "README.md" in where and len(where) >= 4


@pytest.mark.parametrize(("where", "line"), shown_imports())
def test_every_shown_import_works(where: str, line: str) -> None:
    exec(compile(line, where, "exec"), {})


def test_the_top_level_api() -> None:
    for name in rhc_toolbox.__all__:
        assert getattr(rhc_toolbox, name) is not None, name
    for name in ("load_scenario", "simulate", "check_gains", "compare_solvers", "run_study"):
        assert callable(getattr(rhc_toolbox, name)), name
