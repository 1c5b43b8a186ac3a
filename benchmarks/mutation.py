"""Mutation testing of the core modules with mutmut (issue 26; not run in CI).

    pip install -e ".[test,mutation]"
    python benchmarks/mutation.py                       # every core module
    python benchmarks/mutation.py --modules rhc_toolbox/sim/metrics.py --max-children 2

mutmut expects the package's modules at their import paths, and the toolbox maps
``rhc_toolbox.solvers`` and ``rhc_toolbox.scenarios`` to the top-level ``solvers/`` and
``scenarios/`` folders (pyproject.toml ``package-dir``). So the script first lays the
package out as it is installed (``solvers/`` → ``rhc_toolbox/solvers/``, ``scenarios/``
→ ``rhc_toolbox/scenarios/``) with the tests in a staging folder (``mutation/``,
ignored by git), writes mutmut's configuration there (the modules to mutate, the tests
that judge them: :data:`TESTS`, never the golden runs, whose kills would count code
against a recording of itself), runs ``mutmut run`` in it and writes
``mutation/report.json`` and ``mutation/report.md``: per module the mutants killed,
timed out, crashed, survived and not covered, and the score caught / judged
(:data:`DETECTED`; uncovered mutants are not judged) — before the surviving mutants are sorted into equivalent ones (which no
test can kill) and test gaps; the docs' design notes (Testing) record that sorting.

The compiled C of the swarms is built per mutant when a mutant changes the symbolic
problem (the cache key is the generated source), so a full run takes hours on two
cores; ``--max-children`` sets mutmut's parallel workers.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CORE_MODULES = (
    "rhc_toolbox/control/problem.py",
    "rhc_toolbox/solvers/collision.py",
    "rhc_toolbox/solvers/smc.py",
    "rhc_toolbox/solvers/swarm.py",
    "rhc_toolbox/estimation/observer.py",
    "rhc_toolbox/estimation/kalman.py",
    "rhc_toolbox/stability/gains.py",
    "rhc_toolbox/stability/lyapunov.py",
    "rhc_toolbox/sim/metrics.py",
    "rhc_toolbox/world/formation.py",
    "rhc_toolbox/world/currents.py",
    "rhc_toolbox/world/fields.py",
    "rhc_toolbox/experiments/runs.py",
)
"""The modules the issue names (the problem, collision repair, SMC, the swarm update,
the observer, the Kalman filter, stability, metrics, formation, currents, the study
seeds), at their import paths."""

TESTS = (
    "tests/test_problem.py",
    "tests/test_model.py",
    "tests/test_repair.py",
    "tests/test_smc.py",
    "tests/test_pso.py",
    "tests/test_estimators.py",
    "tests/test_stability.py",
    "tests/test_metrics.py",
    "tests/test_formation.py",
    "tests/test_desired_motion.py",
    "tests/test_currents.py",
    "tests/test_reach.py",
    "tests/test_forecast.py",
    "tests/test_study.py",
    "tests/test_oracles_boundaries.py",
    "tests/test_oracles_asymmetric.py",
    "tests/test_oracles_internals.py",
    "tests/test_oracles_estimators.py",
)
"""The tests that judge the mutants (those that exist are used): the modules' own
tests and the oracle tests; not the golden runs. ``tests/test_fields.py`` is left out:
its netCDF writer fails under mutmut's forked runner (scipy's ``netcdf_file`` given a
variable of another length than its dimension), so mutmut's clean run refuses to start;
the fields are judged by ``tests/test_currents.py`` and the forecast's own tests."""

STAGE = ROOT / "mutation"


def stage(modules: list[str], tests: list[str]) -> Path:
    """Lay the package out at its import paths in :data:`STAGE` with mutmut's config."""
    if STAGE.exists():
        shutil.rmtree(STAGE)
    STAGE.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.so", "*.egg-info")
    shutil.copytree(ROOT / "rhc_toolbox", STAGE / "rhc_toolbox", ignore=ignore)
    shutil.copytree(ROOT / "solvers", STAGE / "rhc_toolbox" / "solvers", ignore=ignore)
    shutil.copytree(ROOT / "scenarios", STAGE / "rhc_toolbox" / "scenarios", ignore=ignore)
    shutil.copytree(ROOT / "tests", STAGE / "tests", ignore=ignore)
    for folder in ("scenarios", "docs", "notebooks"):  # files the tests read
        shutil.copytree(ROOT / folder, STAGE / folder, ignore=ignore)
    shutil.copy2(ROOT / "conftest.py", STAGE / "conftest.py")
    text = (ROOT / "pyproject.toml").read_text()
    text = re.sub(r"(?ms)^\[tool\.mutmut\].*?(?=^\[|\Z)", "", text)
    quoted = ", ".join(f'"{m}"' for m in modules)
    selection = ", ".join(f'"{t}"' for t in tests)
    text += (
        "\n[tool.mutmut]\n"
        'source_paths = ["rhc_toolbox"]\n'
        'also_copy = ["scenarios/", "docs/", "notebooks/", "conftest.py"]\n'
        f"only_mutate = [{quoted}]\n"
        f'pytest_add_cli_args_test_selection = [{selection}, "-p", "no:cacheprovider"]\n'
        'pytest_add_cli_args = ["-x", "-q"]\n'
    )
    (STAGE / "pyproject.toml").write_text(text)
    return STAGE


def results(folder: Path) -> dict[str, Counter[str]]:
    """mutmut's verdict per module: ``mutmut results --all true`` lines
    ``<module>.x_<function>__mutmut_<n>: <status>``."""
    done = subprocess.run(
        [sys.executable, "-m", "mutmut", "results", "--all", "true"],
        cwd=folder,
        capture_output=True,
        text=True,
        check=False,
    )
    per: dict[str, Counter[str]] = {}
    for line in done.stdout.splitlines():
        name, _, status = line.strip().rpartition(": ")
        if "__mutmut_" not in name:
            continue
        module = name.rsplit(".", 1)[0]
        per.setdefault(module, Counter())[status.strip()] += 1
    return per


DETECTED = ("killed", "timeout", "segfault")
"""Verdicts that count as caught: a failing test, a run past mutmut's time limit, a
crashed test process (a mutant that breaks a bound check the compiled driver relies on)."""


def report(per: dict[str, Counter[str]], folder: Path) -> dict[str, object]:
    """The scores, written as ``report.json`` and ``report.md`` into ``folder``: caught
    (:data:`DETECTED`) / (caught + survived + suspicious); mutants no selected test
    reaches are listed, not scored."""

    def score(counts: Counter[str]) -> float | None:
        caught = sum(counts.get(s, 0) for s in DETECTED)
        judged = caught + counts.get("survived", 0) + counts.get("suspicious", 0)
        return caught / judged if judged else None

    rows = [
        {"module": module, **dict(counts), "score": score(counts)}
        for module, counts in sorted(per.items())
    ]
    total = Counter[str]()
    for counts in per.values():
        total.update(counts)
    out = {"rows": rows, "total": dict(total), "score": score(total)}
    (folder / "report.json").write_text(json.dumps(out, indent=1))
    columns = ("killed", "timeout", "segfault", "survived", "suspicious", "no tests")
    lines = [
        "| module | " + " | ".join(columns) + " | score |",
        "|---|" + "---|" * (len(columns) + 1),
    ]
    for r in [*rows, {"module": "**total**", **dict(total), "score": out["score"]}]:
        value = r["score"]
        text = "—" if not isinstance(value, float) else f"{100 * value:.1f} %"
        cells = " | ".join(str(r.get(c, 0)) for c in columns)
        lines.append(f"| {r['module']} | {cells} | {text} |")
    (folder / "report.md").write_text("\n".join(lines) + "\n")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--modules", help="comma-separated module paths (default: the core)")
    parser.add_argument(
        "--tests",
        help="comma-separated test files or node ids, and pytest options such as "
        "--deselect,<node id> (default: TESTS)",
    )
    parser.add_argument("--max-children", type=int, default=2, help="mutmut workers (default 2)")
    parser.add_argument(
        "--report-only", action="store_true", help="only summarise an existing mutation/ run"
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run in mutation/ (mutmut skips the mutants it judged)",
    )
    args = parser.parse_args(argv)
    modules = args.modules.split(",") if args.modules else list(CORE_MODULES)
    tests = [
        t
        for t in (args.tests.split(",") if args.tests else TESTS)
        if t.startswith("-") or (ROOT / t.split("::")[0]).exists()
    ]
    if not args.report_only:
        folder = STAGE if args.resume and STAGE.exists() else stage(modules, tests)
        command = [sys.executable, "-m", "mutmut", "run", "--max-children", str(args.max_children)]
        done = subprocess.run(command, cwd=folder, check=False)
        if done.returncode not in (0, 1):
            return done.returncode
    out = report(results(STAGE), STAGE)
    print((STAGE / "report.md").read_text())
    print(f"score: {out['score']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
