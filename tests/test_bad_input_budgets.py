"""Bad budgets, repeated names and an unloadable linear solver (issue 34, item 5):
``compare-solvers`` refuses them as one ``rhc-toolbox: error:`` line with exit code 2
before the recording run starts (its entry point is replaced by one that fails the test
when called), and the scenario loader refuses a linear solver IPOPT cannot load."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import pytest

from rhc_toolbox import ScenarioError, load_scenario
from rhc_toolbox.cli import main
from rhc_toolbox.config.options import (
    LINEAR_SOLVERS,
    MAX_GENERATIONS,
    MAX_IPOPT_ITERATIONS,
    available_linear_solvers,
    linear_solver_loads,
)
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.experiments import compare
from rhc_toolbox.experiments.budget import (
    MAX_EVALUATIONS,
    Budget,
    budget_options,
    check_budget,
    evaluation_range,
    family,
)


class ReachedError(Exception):
    """Raised by the stand-in recording entry point of a check that passed."""


@pytest.fixture
def never_records(monkeypatch: pytest.MonkeyPatch) -> None:
    """``compare_solvers`` (which the CLI imports when it runs) fails the test if called."""

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("compare_solvers ran: the check came after the recording")

    monkeypatch.setattr(compare, "compare_solvers", never)


def _refused(argv: list[str], field: str, capsys: pytest.CaptureFixture[str], out: Path) -> str:
    """Run ``compare-solvers`` with ``argv``; assert exit 2, one error line naming
    ``field``, nothing written; return the line."""
    code = main(["compare-solvers", *argv, "--quiet", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"rhc-toolbox: error: {field}: ")
    assert "wrote" not in captured.out and "wrote" not in captured.err
    assert not out.exists()
    return lines[0]


@pytest.mark.usefixtures("never_records")
@pytest.mark.parametrize(
    ("argv", "field", "says"),
    [
        (["--budget", "evaluations=1"], "--budget", "100..500099 evaluations per solve"),
        (["--budget", "evaluations=1e18"], "--budget", "1..10000000 per solve (got 1e+18)"),
        (["--budget", "evaluations=inf"], "--budget", "(got inf)"),
        (["--budget", "evaluations=nan"], "--budget", "(got nan)"),
        (["--budget", "evaluations=0"], "--budget", "1..10000000"),
        (["--budget", "evaluations=2.5"], "--budget", "integer"),
        (["--budget", "time=1e-300"], "--budget", "0.01..60000 ms per solve (got 1e-300)"),
        (["--budget", "time=1e300"], "--budget", "0.01..60000 ms per solve (got 1e+300)"),
        (["--budget", "time=inf"], "--budget", "(got inf)"),
        (["--budget", "time=-5"], "--budget", "(got -5)"),
        (["--budget", "time=fast"], "--budget", "not a number"),
        (["--solvers", "pso,ipopt", "--budget", "evaluations=30"], "--budget", "pso can spend"),
        (["--solvers", "ipopt", "--budget", "evaluations=20"], "--budget", "ipopt can spend"),
        (["--solvers", "mppi", "--budget", "evaluations=1000000"], "--budget", "mppi can"),
        (
            ["--budget", "evaluations=2500", "--budget", "evaluations=2500"],
            "--budget",
            "evaluations=2500 is given twice",
        ),
        (
            ["--budget", "time=5", "--budget", "time=5.0"],
            "--budget",
            "time=5ms is given twice",
        ),
        (["--solvers", "pso,pso"], "--solvers", "'pso' is named twice"),
        (["--solvers", "pso,ipopt,pso"], "--solvers", "'pso' is named twice"),
        (["--source", "all"], "--source", "exactly one backend (got 'all')"),
        (["--source", "ipopt,pso"], "--source", "exactly one backend (got 'ipopt,pso')"),
        (["--source", "nope"], "--source", "exactly one backend"),
        (["--source", ""], "--source", "exactly one backend"),
        (["--set", "solver.linear_solver=ma57"], "solver.linear_solver", "available: mumps"),
    ],
)
def test_refused_before_the_recording_run(
    argv: list[str], field: str, says: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    line = _refused(argv, field, capsys, tmp_path / "never")
    assert says in line
    assert len(line) < 300  # no 300-digit number


@pytest.mark.parametrize(
    "budgets",
    [
        ["evaluations=2500"],
        ["evaluations=2500", "evaluations=5000", "time=5"],
        ["time=0.01"],  # shorter than an iteration: known only after calibration (runs one)
        ["time=60000"],
    ],
)
def test_a_valid_budget_passes_the_checks_up_front(
    budgets: list[str],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
) -> None:
    calls: list[dict[str, object]] = []

    def reached(*args: object, **kwargs: object) -> None:
        calls.append(kwargs)
        raise ReachedError

    monkeypatch.setattr(compare, "compare_solvers", reached)
    argv = ["compare-solvers", "--solvers", "pso,mppi,ipopt,fatrop", "--source", "pso"]
    for text in budgets:
        argv += ["--budget", text]
    with pytest.raises(ReachedError):
        main([*argv, "--quiet", "--out", str(tmp_path / "out")])
    given: list[Budget] = calls[0]["budgets"]  # type: ignore[assignment]
    assert [b.label for b in given] == [Budget.parse(t).label for t in budgets]
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("name", ["pso", "smc-pso", "mppi", "cem", "ipopt", "sqp", "fatrop"])
def test_the_evaluation_range_is_what_the_conversion_accepts(
    name: str, paper: Scenario, problem: RHCProblem
) -> None:
    options = paper.solver.options_for(name)
    low, high = evaluation_range(name, options, problem.n_z)
    limit = MAX_IPOPT_ITERATIONS if family(name) == "gradient" else MAX_GENERATIONS
    assert 1 < low < high <= MAX_EVALUATIONS
    for N in (low, high):
        check_budget(name, options, Budget("evaluations", N), problem.n_z)
        converted = budget_options(name, options, Budget("evaluations", N), problem)
        count = getattr(converted, "max_iter", getattr(converted, "generations", 0))
        if low == N:
            assert count == 1
        elif high < MAX_EVALUATIONS:
            assert count == limit
    for N in (low - 1, high + 1):
        if N > MAX_EVALUATIONS:
            continue
        with pytest.raises(ScenarioError, match=f"{low}..{high} evaluations"):
            check_budget(name, options, Budget("evaluations", N), problem.n_z, "--budget")
        with pytest.raises(ScenarioError, match="budget"):
            budget_options(name, options, Budget("evaluations", N), problem)


@pytest.mark.parametrize(
    ("kind", "value"),
    [
        ("evaluations", math.inf),
        ("evaluations", 1e18),
        ("evaluations", MAX_EVALUATIONS + 1),
        ("time", math.nan),
        ("time", 1e-300),
        ("time", 1e300),
        ("time", 0.009),
        ("time", 60_001),
    ],
)
def test_a_budget_out_of_range_is_refused_naming_the_range(kind: str, value: float) -> None:
    bound = "1..10000000" if kind == "evaluations" else "0.01..60000 ms"
    with pytest.raises(ScenarioError, match=f"^budget: .*{bound}"):
        Budget(kind, value)
    with pytest.raises(ScenarioError, match=f"^--budget: .*{bound}"):
        Budget.parse(f"{kind}={value!r}")


def test_a_calibrated_time_budget_out_of_reach_runs_one_or_the_most_with_a_warning(
    paper: Scenario, problem: RHCProblem
) -> None:
    options = paper.solver.options_for("pso")
    budget = Budget("time", 0.01)
    with pytest.warns(UserWarning, match="less than one iteration of pso.*it runs 1"):
        short = budget_options("pso", options, budget, problem, 0.5, clamp=True)
    assert short.generations == 1
    with pytest.warns(UserWarning, match=f"more than {MAX_GENERATIONS}.*it runs"):
        long = budget_options("pso", options, Budget("time", 60_000), problem, 1e-3, clamp=True)
    assert long.generations == MAX_GENERATIONS
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fits = budget_options("pso", options, Budget("time", 5), problem, 0.5, clamp=True)
    assert fits.generations == 10
    with pytest.raises(ScenarioError, match="less than one iteration of pso"):
        budget_options("pso", options, budget, problem, 0.5)


@pytest.mark.parametrize(
    ("names", "budgets", "match"),
    [
        (("pso", "pso"), (), "solvers: 'pso' is named twice"),
        (("pso",), (Budget("evaluations", 1),), "budget: evaluations=1 is outside"),
        (("pso",), (Budget("time", 2), Budget("time", 2)), "budget: time=2ms is given twice"),
    ],
)
def test_the_api_refuses_before_recording(
    names: tuple[str, ...],
    budgets: tuple[Budget, ...],
    match: str,
    short: Scenario,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("record_snapshots ran")

    monkeypatch.setattr(compare, "record_snapshots", never)
    with pytest.raises(ScenarioError, match=f"^{match}"):
        compare.compare_solvers(short, names, snapshots=2, budgets=budgets)


@pytest.mark.parametrize("name", ["ma57", "ma97", "pardiso"])
def test_a_linear_solver_ipopt_cannot_load_is_refused_at_load_time(name: str) -> None:
    if linear_solver_loads(name):
        pytest.skip(f"{name} is installed here")
    overrides = {"solver.name": "ipopt", "solver.linear_solver": name}
    with pytest.raises(ScenarioError, match=r"^solver\.linear_solver: .*available: mumps"):
        load_scenario("paper-square", **overrides)


def test_mumps_loads_and_the_check_is_cached() -> None:
    scenario = load_scenario(
        "paper-square", **{"solver.name": "ipopt", "solver.linear_solver": "mumps"}
    )
    assert scenario.solver.options_for("ipopt").linear_solver == "mumps"
    assert "mumps" in available_linear_solvers()
    assert set(available_linear_solvers()) <= set(LINEAR_SOLVERS)
    before = linear_solver_loads.cache_info()
    load_scenario("paper-square", **{"solver.name": "ipopt"})
    after = linear_solver_loads.cache_info()
    assert after.misses == before.misses and after.hits > before.hits
