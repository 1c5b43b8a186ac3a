"""compare-solvers: faithful snapshots, shared-cost judging, CSV/figure, CLI errors."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox import Comparison, ScenarioError, compare_solvers, simulate, solvers
from rhc_toolbox.cli import main
from rhc_toolbox.config.options import IpoptOptions
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.experiments.compare import ComparisonRow, record_snapshots, snapshot_steps
from rhc_toolbox.solvers.ipopt import IpoptSolver

QUICK = ["--set", "duration=2", "--set", "solver.particles=12", "--set", "solver.generations=8"]


@pytest.fixture(scope="module")
def comparison(short: Scenario) -> Comparison:
    return compare_solvers(short, snapshots=4, seed=0)


def test_snapshots_are_the_problems_the_run_solved(short: Scenario) -> None:
    options = IpoptOptions(warm_start_duals=False)  # each solve depends on its inputs only

    def factory(problem: RHCProblem) -> IpoptSolver:
        return IpoptSolver(problem, options)

    result = simulate(short, solver=factory, seed=0, snapshot_steps=[3, 7])
    assert [(s.step, s.vehicle) for s in result.snapshots] == [
        (k, j) for k in (3, 7) for j in range(short.vehicles.count)
    ]
    ipopt = factory(RHCProblem.from_scenario(short))
    for snap in result.snapshots:
        again = ipopt.solve(snap.params, snap.warm_start)
        np.testing.assert_array_equal(again.inputs[0], result.inputs[snap.step, snap.vehicle])


def test_snapshot_steps_are_validated(short: Scenario) -> None:
    assert snapshot_steps(10, 3) == [1, 5, 9]
    with pytest.raises(ScenarioError, match="snapshots"):
        snapshot_steps(10, 0)
    with pytest.raises(ScenarioError, match="snapshots"):
        snapshot_steps(10, 10)
    with pytest.raises(ScenarioError, match="snapshot_steps"):
        simulate(short, snapshot_steps=[short.steps])


def test_record_cycles_over_vehicles(short: Scenario) -> None:
    snaps = record_snapshots(short, 5, "pso", seed=0)
    assert [s.vehicle for s in snaps] == [0, 1, 2, 3, 0]
    assert [s.step for s in snaps] == snapshot_steps(short.steps, 5)
    assert all(s.warm_start is not None for s in snaps)


def test_every_backend_answers_every_snapshot(comparison: Comparison) -> None:
    assert comparison.snapshots == 4
    assert len(comparison.rows) == 4 * len(solvers.available())
    for answers in comparison.by_snapshot().values():
        assert set(answers) == set(solvers.available())
        best = min(r.cost for r in answers.values())
        for r in answers.values():
            assert r.cost >= best and r.tracking_cost <= r.cost + 1e-12
            assert r.violation_m >= 0 and r.solve_ms > 0 and r.evaluations >= 1


def test_ipopt_is_no_worse_than_the_small_swarms(comparison: Comparison) -> None:
    wins, total = comparison.ipopt_no_worse()
    assert total >= 1 and wins == total
    assert "IPOPT cost" in comparison.table()


def test_csv_and_figure(tmp_path: Path, comparison: Comparison) -> None:
    path = comparison.to_csv(tmp_path / "sub" / "compare.csv")
    with path.open(encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(comparison.rows)
    assert list(rows[0]) == list(ComparisonRow.__dataclass_fields__)
    assert float(rows[0]["cost"]) == comparison.rows[0].cost
    fig = comparison.plot()
    assert len(fig.axes) == 2
    fig.savefig(tmp_path / "compare.png")


def test_unknown_solver_is_named(short: Scenario) -> None:
    with pytest.raises(ScenarioError, match="unknown solver 'cmaes'"):
        compare_solvers(short, ("pso", "cmaes"), snapshots=2)


def test_cli_writes_csv_and_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    code = main(["compare-solvers", "--snapshots", "3", "--quiet", "--out", str(out), *QUICK])
    assert code == 0
    assert (out / "compare.csv").exists() and (out / "compare.png").exists()
    assert "| ipopt |" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--solvers", "pso,nope"], "--solvers"),
        (["--source", "nope"], "--source"),
        (["--snapshots", "0"], "snapshots"),
        (["--set", "controller.horizon=0"], "controller.horizon"),
    ],
)
def test_cli_bad_input_exits_2_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], field: str
) -> None:
    out = tmp_path / "cmp"
    assert main(["compare-solvers", "--quiet", "--out", str(out), *QUICK, *args]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err
    assert not out.exists()
