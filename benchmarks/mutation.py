"""Mutation testing of the core modules with mutmut (issue 26; not run in CI).

    pip install -e ".[test,mutation]"
    python benchmarks/mutation.py                          # every group, one after the other
    python benchmarks/mutation.py --set newer              # the modules of issue 35 only
    python benchmarks/mutation.py --groups swarm,smc       # some groups
    python benchmarks/mutation.py --report-only            # re-read the finished groups

The core modules the issue names (the problem, collision repair, SMC, the swarm update,
the observer, the Kalman filter, stability, metrics, formation, currents and fields, the
study seeds) are split into :data:`GROUPS`, each with the tests that judge it: the
modules' own fast tests and the oracle tests, never the golden runs (whose kills would
count code against a recording of itself). A mutant is judged by every selected test
that reaches its function, so each group's selection is lean — a mutant of the
symbolic problem reached by a closed-loop test would recompile the swarms and run the
loop for every mutant.

mutmut expects the modules at their import paths, and the toolbox maps
``rhc_toolbox.solvers`` and ``rhc_toolbox.scenarios`` to the top-level ``solvers/`` and
``scenarios/`` folders (pyproject.toml ``package-dir``). So each group is staged as the
package is installed (``solvers/`` → ``rhc_toolbox/solvers/``, ``scenarios/`` →
``rhc_toolbox/scenarios/``) with the tests in ``mutation/<group>/`` (ignored by git),
with mutmut's configuration (the modules to mutate, the tests that judge them), and
``mutmut run`` judges it there. ``mutation/report.md`` and ``report.json`` then list per
module the mutants killed, timed out, crashed, survived and not reached, the score
caught / judged (:data:`DETECTED`), and the score over the non-equivalent mutants: the
surviving mutants named in ``benchmarks/mutation_equivalents.toml`` (each with the
reason no test can tell it from the original) are set aside, and every other survivor is
listed as unexplained. An entry of that file whose mutant was killed or no longer exists
is reported as stale (mutant numbers shift when a function changes).

``RHC_TOOLBOX_CFLAGS=-O0`` (appended to the compiler flags, part of the compile cache
key) makes the per-mutant compilations of the swarms several times faster without
changing a result (no fast-math: IEEE arithmetic either way). ``--max-children`` sets
mutmut's parallel workers; ``--resume`` continues a group's interrupted run.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import sys
import tomllib
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAGE = ROOT / "mutation"
EQUIVALENTS = Path(__file__).with_name("mutation_equivalents.toml")

ORACLES = (
    "tests/test_oracles_boundaries.py",
    "tests/test_oracles_asymmetric.py",
    "tests/test_oracles_internals.py",
    "tests/test_oracles_estimators.py",
)
"""The oracle tests of issue 26 (boundaries, asymmetric parameters, internals,
estimators), in every group's selection."""


@dataclass(frozen=True)
class Group:
    """Modules mutated together and the tests that judge them.

    Attributes
    ----------
    name
        The staging folder ``mutation/<name>``.
    modules
        Module paths at their import paths (``rhc_toolbox/solvers/swarm.py``).
    tests
        pytest arguments: test files, node ids and options (``--deselect <node id>``).
    """

    name: str
    modules: tuple[str, ...]
    tests: tuple[str, ...]


def deselect(path: str, *tests: str) -> tuple[str, ...]:
    """pytest options that leave out ``path::test_<name>`` for each name (slow tests
    whose functions other selected tests reach)."""
    return tuple(x for name in tests for x in ("--deselect", f"{path}::test_{name}"))


STABILITY_TESTS = (
    "tests/test_stability.py",
    "tests/test_formation.py",
    "tests/test_metrics.py",
    "tests/test_currents.py",
    *ORACLES,
)
GROUPS = (
    Group(
        "estimators",
        ("rhc_toolbox/estimation/observer.py", "rhc_toolbox/estimation/kalman.py"),
        ("tests/test_estimators.py", *ORACLES),
    ),
    Group(
        "currents",
        ("rhc_toolbox/world/currents.py",),
        ("tests/test_metrics.py", "tests/test_currents.py", "tests/test_simulate.py", *ORACLES),
    ),
    Group(
        "gains",
        ("rhc_toolbox/stability/gains.py",),
        (*STABILITY_TESTS, "tests/test_oracles_gains.py"),
    ),
    Group(
        "lyapunov",
        ("rhc_toolbox/stability/lyapunov.py",),
        (*STABILITY_TESTS, "tests/test_oracles_lyapunov.py"),
    ),
    Group(
        "problem",
        ("rhc_toolbox/control/problem.py",),
        (
            "tests/test_problem.py",
            "tests/test_model.py",
            *ORACLES,
            "tests/test_oracles_problem.py",
        ),
    ),
    Group(
        "swarm",
        ("rhc_toolbox/solvers/swarm.py",),
        (
            "tests/test_pso.py",
            "tests/test_repair.py",
            "tests/test_c_boundary.py",
            *ORACLES,
            "tests/test_oracles_swarm.py",
            *deselect("tests/test_c_boundary.py", "sanitizers_find_no_out_of_bounds_access"),
        ),
    ),
    Group(
        "smc-collision",
        ("rhc_toolbox/solvers/smc.py", "rhc_toolbox/solvers/collision.py"),
        (
            "tests/test_repair.py",
            "tests/test_smc.py",
            "tests/test_pso.py",
            *ORACLES,
            "tests/test_oracles_smc.py",
        ),
    ),
    Group(
        "fields-runs",
        ("rhc_toolbox/world/fields.py", "rhc_toolbox/experiments/runs.py"),
        (
            "tests/test_currents.py",
            "tests/test_forecast.py",
            "tests/test_study.py",
            *ORACLES,
            "tests/test_oracles_fields.py",
            "tests/test_oracles_runs.py",
            *deselect(
                "tests/test_study.py",
                "bundled_studies_validate_and_the_paper_study_runs_quick",
                "serial_pool_and_dask_give_identical_results",
                "scaling_study_quick_reports_every_swarm_size",
                "bad_study_file_on_the_command_line",
                "quick_figures_say_quick",
            ),
            *deselect(
                "tests/test_forecast.py",
                "the_forecast_study_runs_quick_with_its_figure",
                "the_observer_estimates_the_forecast_error",
                "every_family_solves_with_a_forecast",
                "pruning_stays_exact_with_a_forecast",
                "the_cli_refuses_a_bad_forecast_in_one_line",
            ),
        ),
    ),
    Group(
        "metrics-formation",
        ("rhc_toolbox/sim/metrics.py", "rhc_toolbox/world/formation.py"),
        (*STABILITY_TESTS, "tests/test_oracles_metrics.py", "tests/test_oracles_formation.py"),
    ),
)
"""The core modules in groups, each with its selection: the modules issue 26 names
(:data:`CORE_MODULES`)."""

CORE_MODULES = tuple(m for g in GROUPS for m in g.modules)
"""The modules issue 26 names, at their import paths."""

NEWER_GROUPS = (
    Group(
        "sampling",
        (
            "rhc_toolbox/solvers/sampling.py",
            "rhc_toolbox/solvers/mppi.py",
            "rhc_toolbox/solvers/cem.py",
        ),
        ("tests/test_sampling.py", *ORACLES, "tests/test_oracles_sampling.py"),
    ),
    Group(
        "safe-pso",
        ("rhc_toolbox/solvers/safe_pso.py",),
        (
            "tests/test_safe_pso.py",
            *ORACLES,
            "tests/test_oracles_safe_pso.py",
            *deselect("tests/test_safe_pso.py", "the_safe_ablation_study_runs_quick"),
        ),
    ),
    Group(
        "hull",
        ("rhc_toolbox/world/hull.py", "rhc_toolbox/world/hull_control.py"),
        (
            "tests/test_hull.py",
            "tests/test_hull_speed.py",
            *ORACLES,
            "tests/test_oracles_hull.py",
            *deselect(
                "tests/test_hull_speed.py", "the_quick_study_writes_its_envelope_table_and_findings"
            ),
        ),
    ),
    Group(
        "forecast-reach",
        ("rhc_toolbox/world/forecast.py", "rhc_toolbox/control/reach.py"),
        (
            "tests/test_forecast.py",
            "tests/test_reach.py",
            *ORACLES,
            "tests/test_oracles_forecast.py",
            *deselect(
                "tests/test_forecast.py",
                "the_forecast_study_runs_quick_with_its_figure",
                "the_cli_refuses_a_bad_forecast_in_one_line",
            ),
        ),
    ),
    Group(
        "links",
        ("rhc_toolbox/sim/links.py",),
        ("tests/test_links.py", *ORACLES, "tests/test_oracles_links.py"),
    ),
    Group(
        "budget",
        ("rhc_toolbox/experiments/budget.py",),
        (
            "tests/test_budget.py",
            "tests/test_bad_input_budgets.py",
            *ORACLES,
            "tests/test_oracles_budget.py",
            *deselect("tests/test_budget.py", "cli_compares_all_backends_at_budgets"),
        ),
    ),
    Group(
        "mechanism",
        ("rhc_toolbox/experiments/mechanism.py", "rhc_toolbox/experiments/passes.py"),
        (
            "tests/test_mechanism.py",
            "tests/test_passes.py",
            *ORACLES,
            "tests/test_oracles_mechanism.py",
            *deselect("tests/test_mechanism.py", "the_bundled_mechanism_study_runs_quick"),
            *deselect(
                "tests/test_passes.py", "the_quick_passes_study_replays_its_cases_and_resumes_them"
            ),
        ),
    ),
    Group(
        "fleet",
        ("rhc_toolbox/sim/fleet.py",),
        (
            "tests/test_loop_parts.py",
            "tests/test_fleet.py",
            *ORACLES,
            "tests/test_oracles_fleet.py",
        ),
    ),
)
"""The modules added since the core run (issue 35: sampling, safe-pso, the hull, the
forecast and reach, the links, the budgets, the mechanism audit, the fleet), each with
its lean selection: the modules' own fast tests and their oracle tests
(``tests/test_oracles_<module>.py``), the bundled studies' quick runs left out."""

NEWER_MODULES = tuple(m for g in NEWER_GROUPS for m in g.modules)
"""The modules issue 35 names, at their import paths."""

SETS = {"core": GROUPS, "newer": NEWER_GROUPS, "all": GROUPS + NEWER_GROUPS}
"""The groups ``--set`` runs: the core modules (issue 26), the newer ones (issue 35), or
both."""

DETECTED = ("killed", "timeout", "segfault")
"""Verdicts that count as caught: a failing test, a run past mutmut's time limit, a
crashed test process (a mutant that breaks a bound check the compiled driver relies on)."""


def stage(group: Group) -> Path:
    """Lay the package out at its import paths in ``mutation/<group>`` with mutmut's
    configuration for the group."""
    folder = STAGE / group.name
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.so", "*.egg-info")
    shutil.copytree(ROOT / "rhc_toolbox", folder / "rhc_toolbox", ignore=ignore)
    shutil.copytree(ROOT / "solvers", folder / "rhc_toolbox" / "solvers", ignore=ignore)
    shutil.copytree(ROOT / "scenarios", folder / "rhc_toolbox" / "scenarios", ignore=ignore)
    shutil.copytree(ROOT / "tests", folder / "tests", ignore=ignore)
    for name in ("scenarios", "docs", "notebooks"):  # files the tests read
        shutil.copytree(ROOT / name, folder / name, ignore=ignore)
    shutil.copy2(ROOT / "conftest.py", folder / "conftest.py")
    text = (ROOT / "pyproject.toml").read_text()
    text = re.sub(r"(?ms)^\[tool\.mutmut\].*?(?=^\[|\Z)", "", text)
    quoted = ", ".join(json.dumps(m) for m in group.modules)
    selection = ", ".join(json.dumps(t) for t in group.tests)
    text += (
        "\n[tool.mutmut]\n"
        'source_paths = ["rhc_toolbox"]\n'
        'also_copy = ["scenarios/", "docs/", "notebooks/", "conftest.py"]\n'
        f"only_mutate = [{quoted}]\n"
        f'pytest_add_cli_args_test_selection = [{selection}, "-p", "no:cacheprovider"]\n'
        'pytest_add_cli_args = ["-x", "-q"]\n'
    )
    (folder / "pyproject.toml").write_text(text)
    return folder


def verdicts(folder: Path) -> dict[str, str]:
    """mutmut's verdict per mutant in a staged ``folder``: ``mutmut results --all true``
    lines ``<module>.x_<function>__mutmut_<n>: <status>``."""
    done = subprocess.run(
        [sys.executable, "-m", "mutmut", "results", "--all", "true"],
        cwd=folder,
        capture_output=True,
        text=True,
        check=False,
    )
    return parse_verdicts(done.stdout)


def parse_verdicts(text: str) -> dict[str, str]:
    """The mutant → status lines of ``mutmut results`` (other lines are skipped)."""
    out = {}
    for line in text.splitlines():
        name, _, status = line.strip().rpartition(": ")
        if "__mutmut_" in name:
            out[name] = status.strip()
    return out


def module_of(mutant: str) -> str:
    """``rhc_toolbox.sim.metrics.x_f__mutmut_3`` → ``rhc_toolbox.sim.metrics``."""
    return mutant.rsplit(".", 1)[0]


def read_equivalents(path: Path = EQUIVALENTS, table: str = "equivalent") -> dict[str, str]:
    """The surviving mutants explained as equivalent (``table = "equivalent"``), or the
    explained survivors that are not equivalent (``"artefact"``: a plain pytest run kills
    them, mutmut's trampoline hides the difference): name → reason."""
    if not path.exists():
        return {}
    entries = tomllib.loads(path.read_text(encoding="utf-8")).get(table, {})
    return {str(k): str(v) for k, v in entries.items()}


def score(counts: Counter[str], equivalent: int = 0) -> float | None:
    """Caught (:data:`DETECTED`) / judged, judged = caught + survived + suspicious −
    ``equivalent`` (surviving mutants set aside as equivalent); None if nothing is judged."""
    caught = sum(counts.get(s, 0) for s in DETECTED)
    judged = caught + counts.get("survived", 0) + counts.get("suspicious", 0) - equivalent
    return caught / judged if judged > 0 else None


def report(
    found: dict[str, str],
    equivalents: dict[str, str],
    folder: Path,
    artefacts: dict[str, str] | None = None,
) -> dict[str, object]:
    """The scores per module and in total, written as ``report.json`` and ``report.md``
    into ``folder``: all verdicts, the score, the equivalent survivors set aside and the
    score over the non-equivalent mutants, the unexplained survivors (the ``artefacts``,
    explained but not equivalent, still count as survivors) and stale entries."""
    artefacts = artefacts or {}
    per: dict[str, Counter[str]] = {}
    for name, status in found.items():
        per.setdefault(module_of(name), Counter())[status] += 1
    equivalent = {n for n, s in found.items() if n in equivalents and s == "survived"}
    listed = {**equivalents, **artefacts}
    stale = sorted(
        n for n in listed if module_of(n) in per and found.get(n) not in ("survived", "suspicious")
    )
    survivors = sorted(n for n, s in found.items() if s == "survived" and n not in equivalent)
    survivors += sorted(n for n, s in found.items() if s == "suspicious")
    unexplained = [n for n in survivors if n not in artefacts]
    explained = [n for n in survivors if n in artefacts]

    def row(module: str, counts: Counter[str]) -> dict[str, object]:
        eq = sum(1 for n in equivalent if module in ("total", module_of(n)))
        return {
            "module": module,
            **dict(counts),
            "equivalent": eq,
            "score": score(counts),
            "non_equivalent_score": score(counts, eq),
        }

    total = Counter[str]()
    for counts in per.values():
        total.update(counts)
    rows = [row(m, c) for m, c in sorted(per.items())]
    out: dict[str, object] = {
        "rows": rows,
        "total": row("total", total),
        "unexplained_survivors": unexplained,
        "artefact_survivors": explained,
        "stale_equivalents": stale,
    }
    (folder / "report.json").write_text(json.dumps(out, indent=1, ensure_ascii=False))
    columns = ("killed", "timeout", "segfault", "survived", "suspicious", "no tests")
    columns += tuple(sorted({s for s in total if s not in columns}))  # e.g. "not checked"
    lines = [
        "| module | " + " | ".join(columns) + " | score | equivalent | non-equivalent killed |",
        "|---|" + "---|" * (len(columns) + 3),
    ]
    for r in [*rows, {**row("total", total), "module": "**total**"}]:
        cells = " | ".join(str(r.get(c, 0)) for c in columns)
        lines.append(
            f"| {r['module']} | {cells} | {_percent(r['score'])} | {r['equivalent']} "
            f"| {_percent(r['non_equivalent_score'])} |"
        )
    lines += ["", f"Unexplained survivors ({len(unexplained)}):"]
    lines += [f"- `{n}`" for n in unexplained]
    if explained:
        lines += ["", f"Survivors a plain pytest run kills ({len(explained)}):"]
        lines += [f"- `{n}`: {artefacts[n]}" for n in explained]
    if stale:
        lines += ["", f"Stale equivalents ({len(stale)}):", *(f"- `{n}`" for n in stale)]
    (folder / "report.md").write_text("\n".join(lines) + "\n")
    return out


def _percent(value: object) -> str:
    """A score in per cent, rounded down to 0.1 % (so 100.0 % means every mutant)."""
    if not isinstance(value, float):
        return "—"
    return f"{math.floor(1000 * value + 1e-9) / 10:.1f} %"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--groups",
        help="comma-separated group names (default: every group of --set): "
        + ", ".join(g.name for g in SETS["all"]),
    )
    parser.add_argument(
        "--set",
        choices=sorted(SETS),
        default="all",
        help="the groups to run without --groups: core (issue 26), newer (issue 35) or all "
        "(default: all)",
    )
    parser.add_argument(
        "--modules", help="comma-separated module paths: an ad-hoc group 'custom' with --tests"
    )
    parser.add_argument(
        "--tests",
        help="comma-separated pytest arguments for --modules: test files, node ids, options "
        "such as --deselect,<node id>",
    )
    parser.add_argument("--max-children", type=int, default=2, help="mutmut workers (default 2)")
    parser.add_argument(
        "--report-only", action="store_true", help="only summarise the staged groups in mutation/"
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue interrupted groups in mutation/ (mutmut skips the mutants it judged)",
    )
    args = parser.parse_args(argv)
    known = {g.name: g for g in SETS["all"]}
    if args.modules:
        if not args.tests:
            parser.error("--modules needs --tests")
        groups = [Group("custom", tuple(args.modules.split(",")), tuple(args.tests.split(",")))]
    elif args.groups:
        unknown = sorted(set(args.groups.split(",")) - set(known))
        if unknown:
            parser.error(f"--groups: unknown {', '.join(unknown)}; known: {', '.join(known)}")
        groups = [known[n] for n in args.groups.split(",")]
    else:
        groups = list(SETS[args.set])
    if not args.report_only:
        for group in groups:
            folder = STAGE / group.name
            if not (args.resume and folder.exists()):
                folder = stage(group)
            print(f"mutation group {group.name}: {', '.join(group.modules)}", flush=True)
            command = [sys.executable, "-m", "mutmut", "run"]
            command += ["--max-children", str(args.max_children)]
            done = subprocess.run(command, cwd=folder, check=False)
            if done.returncode not in (0, 1):
                return done.returncode
    found: dict[str, str] = {}
    for folder in sorted(p for p in STAGE.glob("*") if (p / "mutants").is_dir()):
        found.update(verdicts(folder))
    out = report(found, read_equivalents(), STAGE, read_equivalents(table="artefact"))
    print((STAGE / "report.md").read_text())
    total = out["total"]
    assert isinstance(total, dict)
    print(f"score: {total['score']}; non-equivalent: {total['non_equivalent_score']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
