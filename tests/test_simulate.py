"""Closed loop (Alg. 1): determinism, save/load, fallback on solver failure."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox import ScenarioError, SimulationResult, load_scenario, simulate
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.sim.loop import ClosedLoop, run_loop
from rhc_toolbox.sim.result import CONTRACT_KEYS
from rhc_toolbox.solvers import SolveResult, SolveStatus


@pytest.fixture(scope="module")
def run0(short: Scenario) -> SimulationResult:
    return simulate(short, seed=0)


def test_same_seed_is_bit_identical_and_other_seed_differs(
    short: Scenario, run0: SimulationResult
) -> None:
    again = simulate(short, seed=0)
    np.testing.assert_array_equal(again.states, run0.states)
    np.testing.assert_array_equal(again.inputs, run0.inputs)
    other = simulate(short, seed=1)
    assert not np.array_equal(other.states, run0.states)


def test_shapes_and_bounds(short: Scenario, run0: SimulationResult) -> None:
    K, N = short.steps, short.vehicles.count
    assert run0.states.shape == (K + 1, N, 3) and run0.inputs.shape == (K, N, 2)
    assert run0.errors.shape == (K + 1,) and run0.distances.shape == (K + 1, 6)
    u, w = run0.inputs[..., 0], run0.inputs[..., 1]
    assert np.all((u >= 0) & (u <= 2.0)) and np.all(np.abs(w) <= np.pi / 2)
    assert not run0.fallbacks.any() and set(run0.statuses.ravel()) == {"success"}
    np.testing.assert_allclose(run0.time[-1], short.duration)


def test_save_and_load_round_trip(tmp_path: Path, run0: SimulationResult) -> None:
    run0.save(tmp_path)
    loaded = SimulationResult.load(tmp_path)
    for name in ("states", "inputs", "errors", "distances", "statuses", "fallbacks"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(run0, name))
    assert loaded.scenario == run0.scenario
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(CONTRACT_KEYS) <= set(summary), set(CONTRACT_KEYS) - set(summary)
    assert set(summary["solve_time_ms"]) == {"median", "p95", "max"}
    assert len(summary["collisions_per_window"]) == 3
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


@dataclasses.dataclass
class Broken:
    """A backend that fails every other call, returning NaN inputs."""

    problem: RHCProblem
    name: str = "broken"
    calls: int = 0

    def solve(self, params: ProblemParameters, warm_start=None, rng=None) -> SolveResult:
        self.calls += 1
        M = self.problem.horizon
        bad = self.calls % 2 == 0 or self.calls <= 4
        inputs = np.full((M, 2), np.nan) if bad else np.column_stack([np.full(M, 0.5), np.zeros(M)])
        return SolveResult(
            inputs=inputs,
            cost=float("nan"),
            status=SolveStatus.FAILED if bad else SolveStatus.SUCCESS,
            iterations=0,
            evaluations=0,
            wall_time_s=0.0,
        )


def test_failed_solves_fall_back_and_are_recorded(short: Scenario) -> None:
    result = simulate(short, solver=Broken)
    assert result.solver == "broken"
    assert result.fallbacks[0].all()  # first step: no previous plan → Eq. 19 controller
    assert result.fallbacks.sum() > short.steps  # every other call failed
    assert np.isfinite(result.inputs).all() and np.isfinite(result.states).all()
    assert "failed" in set(result.statuses.ravel())
    assert result.summary()["fallbacks"] == int(result.fallbacks.sum())


def test_unknown_solver_and_estimator_names(short: Scenario) -> None:
    with pytest.raises(ScenarioError, match="available: pso"):
        simulate(short, solver="nope")
    with pytest.raises(ScenarioError, match="truth"):
        simulate(short, estimator="nope")


def test_components_are_recorded_and_saved(tmp_path: Path, run0: SimulationResult) -> None:
    assert run0.solver == "smc-pso"
    assert {"initialisation", "collision_check", "optimisation"} <= set(run0.components)
    assert all(v.shape == run0.solve_times.shape for v in run0.components.values())
    total = sum(run0.components.values())
    np.testing.assert_allclose(total, 1e3 * run0.solve_times, rtol=1e-6)
    run0.save(tmp_path)
    loaded = SimulationResult.load(tmp_path)
    assert set(loaded.components) == set(run0.components)
    assert (
        "initialisation"
        in json.loads((tmp_path / "summary.json").read_text())["solve_components_ms"]
    )


def test_solver_override_by_name(short: Scenario) -> None:
    result = simulate(short, solver="pso", seed=0)
    assert result.solver == "pso" and not result.components


def test_truth_estimator_reports_true_current(run0: SimulationResult) -> None:
    np.testing.assert_array_equal(run0.current_estimate[1:], run0.current_true[1:-1])


def test_first_seconds_close_the_gap() -> None:
    # 10 s of the paper scenario: vehicles start 6 m behind; e(t) must fall clearly
    scenario = load_scenario("paper-square", duration=10.0)
    result = simulate(scenario, seed=0)
    assert result.errors[-1] < 0.5 * result.errors[0]


@pytest.mark.parametrize("solver", ["smc-pso", "ipopt"])
def test_loop_reset_reuses_problem_and_backend_and_repeats_runs(
    short: Scenario, solver: str
) -> None:
    loop = ClosedLoop(short, solver=solver)
    problem, backend = loop.problem, loop.backend
    first = run_loop(loop, seed=4)
    other = run_loop(loop, seed=5)
    again = run_loop(loop, seed=4)
    assert loop.problem is problem and loop.backend is backend  # nothing rebuilt
    fresh = simulate(short, solver=solver, seed=4)
    for name in ("states", "inputs", "costs", "statuses"):
        np.testing.assert_array_equal(getattr(again, name), getattr(fresh, name))
        np.testing.assert_array_equal(getattr(first, name), getattr(fresh, name))
    assert not np.array_equal(other.states, first.states)


def test_loop_steps_one_at_a_time(short: Scenario) -> None:
    loop = ClosedLoop(short, solver="pso")
    with pytest.raises(RuntimeError, match="reset"):
        loop.step()
    eta0, current0 = loop.reset(seed=0)
    np.testing.assert_array_equal(eta0, np.array(short.vehicles.initial))
    assert current0.shape == (short.vehicles.count, 2)
    records = []
    while not loop.done:
        records.append(loop.step())
    assert [r.step for r in records] == list(range(short.steps))
    assert all(len(r.results) == short.vehicles.count for r in records)
    with pytest.raises(RuntimeError, match="over"):
        loop.step()
    reference = simulate(short, solver="pso", seed=0)
    np.testing.assert_array_equal(np.stack([r.inputs for r in records]), reference.inputs)
    np.testing.assert_array_equal(records[-1].states, reference.states[-1])


def test_simulate_warns_once_when_a_stability_condition_fails(short: Scenario) -> None:
    import warnings

    from rhc_toolbox.errors import StabilityWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate(short, solver="pso", seed=0)
    assert not [w for w in caught if issubclass(w.category, StabilityWarning)]
    bad = load_scenario(
        "paper-square", duration=0.4, **{"controller.K_x": 60.0, "solver.compiled": False}
    )
    with pytest.warns(StabilityWarning, match=r"Eq\. 21") as record:
        result = simulate(bad, solver="pso", seed=0)
    assert len([w for w in record if issubclass(w.category, StabilityWarning)]) == 1
    assert np.isfinite(result.states).all()  # warned, not failed
