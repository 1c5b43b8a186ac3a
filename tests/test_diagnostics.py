"""Uniform solver diagnostics (issue 21, item 1; DESIGN.md §5, §6): every backend's
:class:`SolveDiagnostics` when asked for, recorded by ``simulate(..., diagnostics=True)``
and ``rhc-toolbox run --diagnostics``, never changing a run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.sim.fleet import initial_snapshot
from rhc_toolbox.sim.result import SimulationResult, generations_to_converge
from rhc_toolbox.solvers import SolveDiagnostics, make
from rhc_toolbox.solvers.base import FleetJob, plan_clearance, solve_fleet
from tests.helpers import run_cli
from tests.test_golden import ENTRIES, FIELDS

SWARMS = ("pso", "rhpso", "smc-pso")


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return load_scenario("paper-square", duration=2.0)


@pytest.fixture(scope="module")
def problem(scenario) -> RHCProblem:  # type: ignore[no-untyped-def]
    return RHCProblem.from_scenario(scenario)


def _solve(name: str, problem: RHCProblem, scenario, diagnostics: bool, **options):  # type: ignore[no-untyped-def]
    base = None if options else scenario.solver.named(name).options
    solver = make(name, problem, base, **options)
    params = initial_snapshot(scenario, 1)
    return solver.solve(params, None, np.random.default_rng(5), diagnostics=diagnostics)


@pytest.mark.parametrize("name", SWARMS)
def test_swarm_history_is_best_so_far_and_ends_at_the_best_cost(name, problem, scenario) -> None:  # type: ignore[no-untyped-def]
    off = _solve(name, problem, scenario, False)
    on = _solve(name, problem, scenario, True)
    assert off.diagnostics is None
    d = on.diagnostics
    assert isinstance(d, SolveDiagnostics)
    np.testing.assert_array_equal(on.inputs, off.inputs)  # asking changes nothing
    assert on.cost == off.cost
    assert d.history.shape == (on.iterations + 1,)
    assert (np.diff(d.history) <= 0).all()
    assert d.history[-1] == pytest.approx(on.cost, rel=1e-9, abs=1e-9)
    close, slack = plan_clearance(problem, on.z, problem.pack(initial_snapshot(scenario, 1)))
    assert (d.close_steps, d.slack) == (close, slack)


@pytest.mark.parametrize("name", SWARMS)
def test_fleet_call_gives_the_single_solves_diagnostics(name, problem, scenario) -> None:  # type: ignore[no-untyped-def]
    solver = make(name, problem, scenario.solver.named(name).options)
    params = [initial_snapshot(scenario, j) for j in range(2)]
    jobs = [
        FleetJob(p, None, np.random.default_rng(j), diagnostics=True) for j, p in enumerate(params)
    ]
    batched = solve_fleet(solver, jobs)
    for j, result in enumerate(batched):
        single = solver.solve(params[j], None, np.random.default_rng(j), diagnostics=True)
        assert result.diagnostics is not None and single.diagnostics is not None
        np.testing.assert_array_equal(result.diagnostics.history, single.diagnostics.history)
        assert result.diagnostics.slack == single.diagnostics.slack
        assert result.diagnostics.initial == single.diagnostics.initial


def test_numpy_path_fills_the_history_as_the_driver(problem, scenario) -> None:  # type: ignore[no-untyped-def]
    vm = _solve("rhpso", problem, scenario, True, compiled=False, particles=12, generations=6)
    assert vm.diagnostics is not None
    assert vm.diagnostics.history.shape == (7,)
    assert (np.diff(vm.diagnostics.history) <= 0).all()
    assert vm.diagnostics.history[-1] == pytest.approx(vm.cost, rel=1e-9, abs=1e-9)


def test_ipopt_history_has_one_entry_per_iteration(problem, scenario) -> None:  # type: ignore[no-untyped-def]
    result = _solve("ipopt", problem, scenario, True)
    assert result.diagnostics is not None
    assert result.diagnostics.history.shape == (result.iterations + 1,)
    assert np.isfinite(result.diagnostics.history).all()


def test_generations_to_converge() -> None:
    assert generations_to_converge(np.array([10.0, 5.0, 1.0, 0.95, 0.91, 0.9])) == 3
    assert generations_to_converge(np.array([1.0, 1.0])) == 0
    assert generations_to_converge(np.array([np.inf, 4.0, 2.0, np.nan])) == 2
    assert generations_to_converge(np.array([1.0])) is None


@pytest.mark.parametrize("name", [*SWARMS, "ipopt"])
def test_diagnostics_never_change_a_run_and_round_trip(name, scenario, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    off = simulate(scenario, solver=name, seed=3)
    on = simulate(scenario, solver=name, seed=3, diagnostics=True)
    for field in ("states", "inputs", "current_true", "costs"):
        np.testing.assert_array_equal(getattr(on, field), getattr(off, field))
    K, N = on.costs.shape
    assert (off.close_steps == -1).all() and np.isnan(off.plan_slack).all()
    assert (on.close_steps >= 0).all() and np.isfinite(on.plan_slack).all()
    assert on.convergence_steps.tolist() == list(range(0, K, 10))
    assert on.convergence_history.shape[:2] == (len(on.convergence_steps), N)
    on.save(tmp_path / "on")
    off.save(tmp_path / "off")
    with np.load(tmp_path / "off" / "result.npz") as data:
        assert not {"close_steps", "plan_slack", "convergence_history"} & set(data.files)
    back = SimulationResult.load(tmp_path / "on")
    assert back.diagnostics
    np.testing.assert_array_equal(back.close_steps, on.close_steps)
    np.testing.assert_array_equal(back.plan_slack, on.plan_slack)
    np.testing.assert_array_equal(back.convergence_history, on.convergence_history)
    np.testing.assert_array_equal(back.convergence_steps, on.convergence_steps)
    summary = json.loads((tmp_path / "on" / "summary.json").read_text())
    assert summary["diagnostics"]["sampled_histories"] == on.convergence_history.shape[0] * N
    assert "diagnostics" not in json.loads((tmp_path / "off" / "summary.json").read_text())
    old = SimulationResult.load(tmp_path / "off")
    assert not old.diagnostics and (old.close_steps == -1).all()


def test_cli_flag_writes_the_diagnostics(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = run_cli(
        "run", "paper-square", "--set", "duration=2.0", "--out", str(out), "--diagnostics",
        "--quiet",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with np.load(out / "result.npz") as data:
        assert {"close_steps", "plan_slack", "convergence_steps", "convergence_history"} <= set(
            data.files
        )
    assert "diagnostics" in json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("entry", [e for e in ENTRIES if not e.corner], ids=lambda e: e.key)
def test_golden_runs_with_diagnostics_are_the_runs_without_bit_for_bit(entry) -> None:  # type: ignore[no-untyped-def]
    """Recording diagnostics changes no bit of a golden run, on any machine: the run with
    diagnostics against the same run without, both made here (tests/test_golden.py
    compares the run without with the recordings)."""
    scenario = load_scenario("paper-square", duration=entry.duration)
    plain = simulate(scenario, entry.solver, entry.estimator, seed=3)
    run = simulate(scenario, entry.solver, entry.estimator, seed=3, diagnostics=True)
    for attribute in FIELDS.values():
        np.testing.assert_array_equal(getattr(run, attribute), getattr(plain, attribute))
    assert (run.close_steps >= 0).all()
    assert run.diagnostics and not plain.diagnostics


def test_compare_solvers_draws_every_backends_convergence(tmp_path: Path) -> None:
    from rhc_toolbox.cli import main
    from rhc_toolbox.experiments.compare import compare_solvers
    from tests.test_compare import QUICK

    out = tmp_path / "cmp"
    assert main(["compare-solvers", "--snapshots", "2", "--quiet", "--out", str(out), *QUICK]) == 0
    assert (out / "convergence.png").stat().st_size > 0 and (out / "compare.csv").exists()
    scenario = load_scenario("paper-square", duration=2.0)
    comparison = compare_solvers(scenario, ("pso", "ipopt"), snapshots=2)
    assert set(comparison.histories) == {0, 1}
    for i, answers in comparison.by_snapshot().items():
        assert comparison.histories[i]["pso"].size == answers["pso"].iterations + 1
        assert comparison.histories[i]["ipopt"].size == answers["ipopt"].iterations + 1
    assert len(comparison.plot_convergence(1).axes[0].lines) == 2
    with pytest.raises(KeyError):
        comparison.plot_convergence(5)


@pytest.mark.parametrize("name", SWARMS)
def test_initial_swarm_statistics_are_of_the_swarm_the_solve_started_from(
    name: str, problem: RHCProblem, scenario
) -> None:  # type: ignore[no-untyped-def]
    solver = make(name, problem, scenario.solver.named(name).options)
    params = initial_snapshot(scenario, 1)
    result = solver.solve(params, None, np.random.default_rng(5), diagnostics=True)
    assert result.diagnostics is not None and result.diagnostics.initial is not None
    initial = result.diagnostics.initial
    assert initial.terminal_position_std > 0 and initial.u0_std > 0 and initial.omega0_std > 0
    assert 0.0 <= initial.close_share <= 1.0
    X0 = solver._initial_X  # type: ignore[attr-defined]
    costs, _ = solver.particle_costs(X0, problem.pack(params))  # type: ignore[attr-defined]
    assert costs.min() == result.diagnostics.history[0]  # the driver's initial best
    assert initial.u0_std == pytest.approx(X0[:, 0].std())


def test_smc_initialisation_narrows_the_initial_swarm(problem: RHCProblem, scenario) -> None:  # type: ignore[no-untyped-def]
    def initial(name: str):  # type: ignore[no-untyped-def]
        d = _solve(name, problem, scenario, True).diagnostics
        assert d is not None and d.initial is not None
        return d.initial

    assert initial("smc-pso").terminal_position_std < initial("pso").terminal_position_std
    assert _solve("ipopt", problem, scenario, True).diagnostics.initial is None  # type: ignore[union-attr]


def test_a_run_records_the_initial_swarm_and_the_repairs_of_every_solve(tmp_path: Path) -> None:
    """``simulate(..., diagnostics=True)`` with smc-pso through the first corner
    (vehicles close): per step and vehicle the initial-swarm statistics and Alg. 3's
    counts, with the invariants of the repair's geometry — bins add up to the totals,
    nothing is applied at m = 1 (that waypoint cannot move), a repaired best keeps its
    u^0 exactly — and they survive ``result.npz`` and reach ``summary.json``."""
    scenario = load_scenario("paper-square", duration=6.0)
    run = simulate(scenario, solver="smc-pso", seed=2, diagnostics=True)
    assert np.isfinite(run.initial_spread).all() and (run.initial_spread > 0).all()
    assert ((run.initial_close_share >= 0) & (run.initial_close_share <= 1)).all()
    attempted, applied = run.repairs_attempted, run.repairs_applied
    assert (attempted >= 0).all() and (applied <= attempted).all() and attempted.sum() > 0
    np.testing.assert_array_equal(run.repair_depth_attempted.sum(axis=2), attempted)
    np.testing.assert_array_equal(run.repair_step_applied.sum(axis=2), applied)
    assert (run.repair_depth_applied <= run.repair_depth_attempted).all()
    assert (run.repair_step_applied[..., 0] == 0).all()
    repaired = run.best_repaired == 1
    assert set(np.unique(run.best_repaired)) <= {0, 1}
    assert (run.best_du0[repaired] == 0).all() and np.isnan(run.best_du0[~repaired]).all()
    run.save(tmp_path)
    loaded = SimulationResult.load(tmp_path)
    for name in ("repair_depth_attempted", "best_domega0", "initial_u0_std", "best_repaired"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(run, name))
    summary = json.loads((tmp_path / "summary.json").read_text())["diagnostics"]
    assert summary["repairs"]["attempted"] == int(attempted.sum())
    assert summary["repairs"]["repaired_plans"] == int(repaired.sum())
    assert summary["initial_swarm"]["median_terminal_spread"] > 0
    other = simulate(scenario, solver="rhpso", seed=2, diagnostics=True)
    assert (other.repairs_attempted == -1).all()  # no Alg. 3
    assert other.summary()["diagnostics"]["repairs"] is None
