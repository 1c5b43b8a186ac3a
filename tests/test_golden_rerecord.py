"""Re-recording the golden runs says what changed and why (issue 26, part 4).

``tests/data/make_golden.py`` refuses to write without ``--why "<reason>"``, prints per
entry what changed against the old file (new, removed, unchanged, or the largest
absolute difference) and appends the reason and the date to the file's meta history.
These tests record no run: the refusal happens before anything is simulated, and the
diff and history are checked on small arrays in a temporary file. Oracles: the exit
code and the absence of the output file; differences computed by hand.
"""

from __future__ import annotations

import datetime
import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

SCRIPT = Path(__file__).parent / "data" / "make_golden.py"


def make_golden() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_golden", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("why", [None, "   "])
def test_rerecording_without_a_reason_is_refused_and_writes_nothing(
    tmp_path: Path, why: str | None
) -> None:
    """Oracle: exit code 2 (argparse's usage error), a message naming --why, no file."""
    out = tmp_path / "golden.npz"
    args = [sys.executable, str(SCRIPT), "pso", "--out", str(out)]
    if why is not None:
        args += ["--why", why]
    proc = subprocess.run(args, capture_output=True, text=True, check=False, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "--why" in proc.stderr and "nothing was recorded" in proc.stderr
    assert not out.exists()


def test_describe_changes_names_each_entry_and_its_largest_difference() -> None:
    """Oracle: by hand: a changes in 2 of 3 elements by at most 0.5; b is equal (NaN
    equal to NaN); c is new; d is removed; e changes shape."""
    mg = make_golden()
    old = {
        "a": np.array([1.0, 2.0, 3.0]),
        "b": np.array([np.nan, 1.0]),
        "d": np.zeros(2),
        "e": np.zeros(2),
    }
    new = {
        "a": np.array([1.0, 2.5, 2.75]),
        "b": np.array([np.nan, 1.0]),
        "c": np.ones((2, 3)),
        "e": np.zeros(3),
    }
    lines, changed = mg.describe_changes(old, new)
    assert lines == [
        "a: changed, max |diff| = 0.5 (2 of 3 elements)",
        "b: unchanged",
        "c: new (2, 3)",
        "d: removed",
        "e: shape (2,) -> (3,)",
    ]
    assert changed == ["a", "c", "d", "e"]


def test_a_write_prints_the_changes_and_appends_why_and_date_to_the_meta(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Oracle: the meta's history after two writes holds both reasons, today's date
    (UTC) and the keys each changed, in order; the provenance is kept beside it."""
    mg = make_golden()
    path = tmp_path / "golden.npz"
    meta = {"casadi": "x", "numpy": "y", "compiled": True, "compiled_solvers": ["pso"]}
    mg.write(path, {"a": np.zeros(2)}, meta, "first recording")
    mg.write(path, {"a": np.array([0.0, 0.25]), "b": np.ones(1)}, meta, "issue 26: a moved")
    printed = capsys.readouterr().out
    assert "a: changed, max |diff| = 0.25 (1 of 2 elements)" in printed
    assert "b: new (1,)" in printed and "why: issue 26: a moved" in printed
    with np.load(path) as saved:
        recorded = json.loads(str(saved["meta"]))
        np.testing.assert_array_equal(saved["a"], [0.0, 0.25])
    today = datetime.datetime.now(datetime.UTC).date().isoformat()
    assert {k: recorded[k] for k in meta} == meta
    assert recorded["history"] == [
        {"date": today, "why": "first recording", "changed": ["a"]},
        {"date": today, "why": "issue 26: a moved", "changed": ["a", "b"]},
    ]
