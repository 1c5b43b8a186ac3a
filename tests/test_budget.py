"""Equal budgets across the families (compare-solvers --budget; issue 23): the
conversion into each backend's options, what the built backends then spend, and the
comparison and Pareto figure over several budgets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox import ScenarioError, compare_solvers, solvers
from rhc_toolbox.cli import main
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.experiments.budget import Budget, budget_options, family, needs_calibration
from tests.helpers import straight_params


@pytest.mark.parametrize(
    ("text", "kind", "value", "label"),
    [
        ("evaluations=2500", "evaluations", 2500, "evaluations=2500"),
        ("time=2.5", "time", 2.5, "time=2.5ms"),
        (" time = 10 ", "time", 10, "time=10ms"),
    ],
)
def test_budgets_parse(text: str, kind: str, value: float, label: str) -> None:
    budget = Budget.parse(text)
    assert (budget.kind, budget.value, budget.label) == (kind, value, label)


@pytest.mark.parametrize(
    "text", ["2500", "evaluations", "evaluations=", "evaluations=-1", "evaluations=2.5",
             "time=0", "time=nan", "iterations=5", "time=fast"],
)  # fmt: skip
def test_bad_budgets_are_refused_naming_the_field(text: str) -> None:
    with pytest.raises(ScenarioError, match="budget"):
        Budget.parse(text)


def test_every_backend_has_a_family() -> None:
    families = {name: family(name) for name in solvers.available()}
    assert {n for n, f in families.items() if f == "sampling"} == {"mppi", "cem"}
    assert {n for n, f in families.items() if f == "gradient"} == {
        "ipopt",
        "ipopt-ms",
        "sqp",
        "fatrop",
        "uno",
    }
    assert {n for n, f in families.items() if f == "swarm"} == {
        "pso",
        "rhpso",
        "smc-pso",
        "safe-pso",
    }


@pytest.mark.parametrize("N", [120, 999, 2500, 7777])
@pytest.mark.parametrize("name", ["pso", "rhpso", "safe-pso", "mppi", "cem"])
def test_an_evaluation_budget_is_what_the_backend_then_spends(
    problem: RHCProblem, paper: Scenario, name: str, N: int
) -> None:
    """The converted options spend at most N evaluations, and less than one iteration's
    worth fewer (the result's own count)."""
    options = budget_options(
        name, paper.solver.options_for(name), Budget("evaluations", N), problem
    )
    result = solvers.make(name, problem, options).solve(
        straight_params(problem), None, np.random.default_rng(0)
    )
    assert N - options.particles < result.evaluations <= N


def test_a_gradient_iteration_costs_n_z_plus_one_evaluations(
    problem: RHCProblem, paper: Scenario
) -> None:
    for name in ("ipopt", "sqp", "fatrop", "uno", "ipopt-ms"):
        options = budget_options(
            name, paper.solver.options_for(name), Budget("evaluations", 2500), problem
        )
        assert options.max_iter == 2500 // (problem.n_z + 1) == 119
    with pytest.raises(ScenarioError, match="less than one iteration of sqp"):
        budget_options("sqp", paper.solver.options_for("sqp"), Budget("evaluations", 20), problem)
    with pytest.raises(ScenarioError, match="less than one iteration of pso"):
        budget_options("pso", paper.solver.options_for("pso"), Budget("evaluations", 99), problem)


def test_a_time_budget_sets_the_own_limit_or_needs_a_measured_iteration(
    problem: RHCProblem, paper: Scenario
) -> None:
    budget = Budget("time", 4.0)
    for name in ("ipopt", "ipopt-ms", "sqp", "uno"):
        options = paper.solver.options_for(name)
        assert not needs_calibration(name, options, budget)
        assert budget_options(name, options, budget, problem).max_cpu_time == 0.004
    for name in ("pso", "smc-pso", "mppi", "fatrop"):
        options = paper.solver.options_for(name)
        assert needs_calibration(name, options, budget)
        with pytest.raises(ValueError, match="time per iteration"):
            budget_options(name, options, budget, problem)
        converted = budget_options(name, options, budget, problem, per_iteration=0.3)
        assert getattr(converted, "generations", getattr(converted, "max_iter", None)) == 13
    with pytest.raises(ScenarioError, match="more than"):
        budget_options("pso", paper.solver.options_for("pso"), budget, problem, 1e-9)


def test_a_comparison_over_budgets(short: Scenario) -> None:
    names = ("pso", "mppi", "ipopt", "fatrop")
    budgets = [Budget("evaluations", 250), Budget("evaluations", 1000), Budget("time", 2.0)]
    comparison = compare_solvers(short, names, snapshots=3, seed=1, budgets=budgets)
    labels = ("evaluations=250", "evaluations=1000", "time=2ms")
    assert comparison.budgets == labels
    assert len(comparison.rows) == 3 * len(names) * 3
    best = comparison.best_costs()
    for row in comparison.rows:  # the best answer is the best under any budget
        assert row.cost >= best[row.snapshot]
        assert row.plan_du >= 0 and row.plan_domega >= 0
    points = comparison.pareto()
    assert [(p["budget"], p["solver"]) for p in points] == [(b, n) for b in labels for n in names]
    for p in points:
        assert float(p["median_cost_gap"]) >= 0
    evaluations = {(p["budget"], p["solver"]): p["median_evaluations"] for p in points}
    n = short.solver.options_for("pso").particles  # 12: the short scenario's swarm
    assert evaluations[("evaluations=250", "pso")] == (250 // n) * n  # L + 1 rounds of n
    assert evaluations[("evaluations=1000", "pso")] == (1000 // n) * n
    options = comparison.budget_options
    assert options["evaluations=250"]["ipopt"]["max_iter"] == 250 // 21
    assert options["time=2ms"]["ipopt"]["max_cpu_time"] == 0.002
    assert options["time=2ms"]["pso"]["generations"] >= 1
    fig = comparison.plot_pareto()
    assert len(fig.axes[0].lines) == len(names)
    assert all(len(line.get_xdata()) == 3 for line in fig.axes[0].lines)
    assert "Budget time=2ms" in comparison.table()


def test_cli_compares_all_backends_at_budgets(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["compare-solvers", "--solvers", "all", "--snapshots", "1", "--quiet"]
    args += ["--set", "duration=0.6", "--out", str(tmp_path)]
    args += ["--budget", "evaluations=250", "--budget", "evaluations=500"]
    assert main(args) == 0
    assert (tmp_path / "pareto.png").stat().st_size > 0
    options = json.loads((tmp_path / "options.json").read_text())
    assert set(options) == {"evaluations=250", "evaluations=500"}
    assert set(options["evaluations=500"]) == set(solvers.available())
    assert options["evaluations=500"]["cem"]["generations"] == (500 - 2) // 50
    out = capsys.readouterr().out
    assert "Budget evaluations=500" in out and "wrote" in out


def test_cli_bad_budget_exits_2_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    code = main(["compare-solvers", "--budget", "evaluations=lots", "--out", str(out)])
    assert code == 2 and not out.exists()
    assert "budget" in capsys.readouterr().err
