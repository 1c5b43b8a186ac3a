"""Every Python example of the README and the docs runs.

Each fenced block that opens with ```` ```python ```` in ``README.md`` and in
``docs/**/*.md`` is executed on its own, in a fresh namespace, in an empty temporary
working folder, with matplotlib's non-interactive Agg backend. A block that is not meant
to run (a fragment, a sketch of an API that needs something a test cannot give) opens with
```` ```python no-run ```` instead; use it sparingly. Pages generated at build time
(``docs/hooks.py``) hold no Python blocks.
"""

from __future__ import annotations

import re
import sys
import types
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(
    r"^(?P<indent>[ \t]*)```(?P<info>[^\n`]*)\n(?P<body>.*?)^(?P=indent)```[ \t]*$",
    re.MULTILINE | re.DOTALL,
)
NO_RUN = "no-run"


@dataclass(frozen=True)
class Block:
    """One fenced Python block: where it is and its code."""

    path: Path
    line: int
    code: str

    @property
    def id(self) -> str:
        """``file:line`` of the block's opening fence."""
        path = self.path.relative_to(ROOT) if self.path.is_relative_to(ROOT) else self.path
        return f"{path}:{self.line}"


def documents() -> list[Path]:
    """README.md and every Markdown page under docs/ (the notebooks' folder excepted)."""
    pages = sorted(p for p in (ROOT / "docs").rglob("*.md") if "notebooks" not in p.parts)
    return [ROOT / "README.md", *pages]


def python_blocks(path: Path) -> list[Block]:
    """The ```python blocks of a Markdown file (not ```python no-run)."""
    text = path.read_text(encoding="utf-8")
    found = []
    for match in FENCE.finditer(text):
        words = match["info"].split()
        if words[:1] != ["python"] or NO_RUN in words[1:]:
            continue
        indent = len(match["indent"])
        code = "\n".join(line[indent:] for line in match["body"].splitlines())
        found.append(Block(path, text.count("\n", 0, match.start()) + 1, code))
    return found


BLOCKS = [block for path in documents() for block in python_blocks(path)]


def test_the_readme_has_examples() -> None:
    assert any(b.path.name == "README.md" for b in BLOCKS)


def test_blocks_are_found_and_no_run_is_skipped(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text(
        "a\n```python\nx = 1\n```\n```python no-run\ny = (\n```\n"
        "```bash\nls\n```\n- item\n\n    ```python\n    z = 3\n    ```\n",
        encoding="utf-8",
    )
    blocks = python_blocks(page)
    assert [(b.line, b.code) for b in blocks] == [(2, "x = 1"), (13, "z = 3")]


@pytest.mark.parametrize("block", BLOCKS, ids=lambda b: b.id)
def test_example_runs(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    matplotlib.use("Agg")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(tmp_path)
    # a module of its own, as a reader's script would be: compiled without this file's
    # __future__ flags and registered, so @dataclass and friends work in an example
    module = types.ModuleType("__docs_example__")
    monkeypatch.setitem(sys.modules, module.__name__, module)
    code = compile(block.code, block.id, "exec", dont_inherit=True)
    try:
        exec(code, module.__dict__)
    finally:
        import matplotlib.pyplot as plt

        plt.close("all")
