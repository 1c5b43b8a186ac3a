"""The notebooks are committed without outputs and document their quick mode.

Executing them is nbmake's job (``--nbmake`` in pytest's addopts, ``notebooks`` in its
testpaths); these checks keep the committed files clean.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def _load(path: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


def test_the_promised_notebooks_exist() -> None:
    names = {p.name for p in NOTEBOOKS}
    assert {
        "01_paper_reproduction.ipynb",
        "02_solver_swap.ipynb",
        "03_stability_gains.ipynb",
        "05_why_smc_pso_collides.ipynb",
        "06_solver_families.ipynb",
    } <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_has_no_outputs(path: Path) -> None:
    cells = _load(path)["cells"]
    code = [c for c in cells if c["cell_type"] == "code"]
    assert code
    for cell in code:
        assert cell["outputs"] == [], f"{path.name}: a code cell has outputs"
        assert cell["execution_count"] is None, f"{path.name}: a code cell has a count"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_documents_quick_mode_and_imports_only_the_toolbox(path: Path) -> None:
    cells = _load(path)["cells"]
    assert cells[0]["cell_type"] == "markdown"
    assert "RHC_QUICK=1" in "".join(cells[0]["source"])
    sources = ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]
    assert any('os.environ.get("RHC_QUICK"' in s for s in sources)
    for source in sources:
        for line in source.splitlines():
            words = line.split()
            if words[:1] in (["import"], ["from"]) and len(words) > 1:
                top = words[1].split(".")[0]
                assert top in {
                    "rhc_toolbox",
                    "os",
                    "time",
                    "tempfile",
                    "pathlib",
                    "warnings",
                    "numpy",
                    "matplotlib",
                    "IPython",
                }, f"{path.name}: {line}"
