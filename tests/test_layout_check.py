"""benchmarks/layout_check.py: what it reports as a difference (the runs themselves are
a person's tool, minutes long; see its docstring)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType
from typing import Any


def layout_check() -> ModuleType:
    path = Path(__file__).parents[1] / "benchmarks" / "layout_check.py"
    spec = importlib.util.spec_from_file_location("layout_check", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run(steady: float, digest: str = "ab (3,) float64") -> dict[str, Any]:
    return {"summary": {"steady_error": steady, "seed": 0}, "arrays": {"states": digest}}


def test_identical_records_have_no_difference_and_every_change_is_named() -> None:
    check = layout_check()
    before = {"paper-square/pso/default": run(0.07), "gone/pso/default": run(0.1)}
    assert check.differences(before, dict(before)) == []
    after = {"paper-square/pso/default": run(0.0700001, "cd (3,) float64"), "new/x/y": run(1)}
    lines = check.differences(before, after)
    assert "gone/pso/default: only before" in lines
    assert "new/x/y: only after" in lines
    assert any("summary.steady_error: 0.07 -> 0.0700001" in line for line in lines)
    assert any("arrays.states" in line for line in lines)
    assert len(lines) == 4


def test_every_bundled_scenario_meets_every_backend() -> None:
    cells = layout_check().cells()
    assert {(s, b) for s, b, e in cells if e is None} >= {
        ("paper-square", "smc-pso"),
        ("swarm16-gyre", "ipopt"),
    }
    assert ("paper-square", "smc-pso", "kalman") in cells


def test_a_record_from_another_machine_or_without_a_signature_is_refused(
    tmp_path: Path, capsys: Any
) -> None:
    """compare refuses, before any run, a record whose float signature is not this
    machine's (issue 32): exit code 2 and the differing field named."""
    import json

    from rhc_toolbox.control.machine import float_signature

    check = layout_check()
    here = float_signature()
    assert check.machine_mismatch({"signature": here, "runs": {}}, here) == []
    other = {**here, "numpy_dispatch": {**here["numpy_dispatch"], "sin": "AVX-1024"}}
    assert check.machine_mismatch({"signature": other}, here) == [
        f"numpy_dispatch.sin: AVX-1024 recorded, {here['numpy_dispatch']['sin']} here"
    ]
    old = Path(__file__).parents[1] / "benchmarks" / "data" / "layout_issue19.json"
    assert check.machine_mismatch(json.loads(old.read_text()), here) == [
        "the record has no float signature (recorded before issue 32)"
    ]
    record = tmp_path / "record.json"
    record.write_text(json.dumps({"signature": other, "runs": {}}))
    assert check.main(["compare", str(record)]) == 2
    err = capsys.readouterr().err
    assert "another float signature (numpy_dispatch.sin: AVX-1024 recorded" in err
