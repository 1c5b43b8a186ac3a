"""benchmarks/mutation.py: its groups name real modules and tests, and its scores are the
counts' ratios (the mutmut runs themselves are a person's tool, hours long; see its
docstring and docs/design.md)."""

from __future__ import annotations

import importlib.util
import sys
import tomllib
from collections import Counter
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).parents[1]


def mutation() -> ModuleType:
    path = ROOT / "benchmarks" / "mutation.py"
    spec = importlib.util.spec_from_file_location("mutation_script", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def installed_path(module: str) -> Path:
    """A module path at its import path → the repository's file (package-dir mapping)."""
    for prefix, folder in (
        ("rhc_toolbox/solvers/", "solvers/"),
        ("rhc_toolbox/scenarios/", "scenarios/"),
    ):
        if module.startswith(prefix):
            return ROOT / folder / module[len(prefix) :]
    return ROOT / module


def test_every_core_module_is_in_one_group_and_every_selected_test_exists() -> None:
    m = mutation()
    assert m.SETS["all"] == m.GROUPS + m.NEWER_GROUPS
    modules = [x for g in m.SETS["all"] for x in g.modules]
    assert len(modules) == len(set(modules)), "a module is mutated in two groups"
    for x in modules:
        assert installed_path(x).is_file(), x
    issue = ("problem", "collision", "smc", "swarm", "observer", "kalman", "gains", "lyapunov")
    issue += ("metrics", "formation", "currents", "fields", "runs")
    assert {Path(x).stem for x in modules} >= set(issue)
    newer = ("sampling", "mppi", "cem", "safe_pso", "hull", "hull_control", "forecast", "reach")
    newer += ("links", "budget", "mechanism", "passes", "fleet")
    assert {Path(x).stem for x in m.NEWER_MODULES} == set(newer)
    for group in m.NEWER_GROUPS:  # each judged by its own oracle tests, not only the core's
        own = [t for t in group.tests if t.startswith("tests/test_oracles_")]
        assert set(own) - set(m.ORACLES), group.name
    for group in m.SETS["all"]:
        options = [t for t in group.tests if t.startswith("-")]
        assert set(options) <= {"--deselect"}
        for t in group.tests:
            if not t.startswith("-"):
                path, _, name = t.partition("::")
                assert (ROOT / path).is_file(), (group.name, t)
                assert not name or f"def {name}(" in (ROOT / path).read_text(), t
        assert "tests/test_golden.py" not in group.tests  # golden-only kills never count
        assert set(m.ORACLES) <= set(group.tests), group.name


def test_verdict_lines_are_parsed_and_other_lines_skipped() -> None:
    m = mutation()
    text = (
        "Loading...\n"
        "    rhc_toolbox.sim.metrics.x_f__mutmut_1: killed\n"
        "    rhc_toolbox.solvers.swarm.xǁRepairTallyǁrecord__mutmut_12: no tests\n"
        "done: 2\n"
    )
    assert m.parse_verdicts(text) == {
        "rhc_toolbox.sim.metrics.x_f__mutmut_1": "killed",
        "rhc_toolbox.solvers.swarm.xǁRepairTallyǁrecord__mutmut_12": "no tests",
    }
    assert m.module_of("rhc_toolbox.solvers.swarm.xǁRepairTallyǁrecord__mutmut_12") == (
        "rhc_toolbox.solvers.swarm"
    )


def test_score_counts_crashes_and_timeouts_as_caught_and_leaves_unreached_out() -> None:
    m = mutation()
    counts = Counter(killed=6, timeout=1, segfault=1, survived=3, suspicious=1)
    counts["no tests"] = 50
    assert m.score(counts) == pytest.approx(8 / 12)
    assert m.score(counts, equivalent=2) == pytest.approx(8 / 10)
    assert m.score(Counter({"no tests": 4})) is None


def test_report_sets_equivalents_aside_and_names_the_unexplained_and_the_stale(
    tmp_path: Path,
) -> None:
    m = mutation()
    a, b = "rhc_toolbox.sim.metrics.x_f", "rhc_toolbox.world.formation.x_g"
    found = {f"{a}__mutmut_{i}": "killed" for i in range(1, 7)}
    found |= {f"{a}__mutmut_7": "survived", f"{a}__mutmut_8": "survived"}
    found |= {f"{b}__mutmut_1": "killed", f"{b}__mutmut_2": "survived"}
    equivalents = {
        f"{a}__mutmut_7": "a dtype on floats",
        f"{a}__mutmut_1": "was equivalent, now killed",
        "rhc_toolbox.world.currents.x_h__mutmut_1": "module not run: not stale",
    }
    out = m.report(found, equivalents, tmp_path)
    rows = {r["module"]: r for r in out["rows"]}
    assert rows["rhc_toolbox.sim.metrics"]["score"] == pytest.approx(6 / 8)
    assert rows["rhc_toolbox.sim.metrics"]["non_equivalent_score"] == pytest.approx(6 / 7)
    assert rows["rhc_toolbox.world.formation"]["non_equivalent_score"] == pytest.approx(1 / 2)
    assert out["total"]["non_equivalent_score"] == pytest.approx(7 / 9)
    assert out["unexplained_survivors"] == [f"{a}__mutmut_8", f"{b}__mutmut_2"]
    assert out["stale_equivalents"] == [f"{a}__mutmut_1"]
    text = (tmp_path / "report.md").read_text()
    assert "| **total** | 7 | 0 | 0 | 3 | 0 | 0 | 70.0 % | 1 | 77.7 % |" in text
    found[f"{b}__mutmut_3"] = "not checked"  # an interrupted run: shown, not judged
    out = m.report(found, equivalents, tmp_path)
    assert out["total"]["non_equivalent_score"] == pytest.approx(7 / 9)
    text = (tmp_path / "report.md").read_text()
    assert "| no tests | not checked | score |" in text
    assert "| **total** | 7 | 0 | 0 | 3 | 0 | 0 | 1 | 70.0 % | 1 | 77.7 % |" in text


def test_every_listed_equivalent_has_a_reason() -> None:
    m = mutation()
    equivalents = tomllib.loads(m.EQUIVALENTS.read_text())["equivalent"]
    assert equivalents
    for name, reason in equivalents.items():
        assert "__mutmut_" in name and len(str(reason).split()) >= 4, name
    assert m.read_equivalents() == {str(k): str(v) for k, v in equivalents.items()}
