"""Current estimators: analytic answers, invariants, honesty, and one contract suite
run over every registered estimator (a newly registered one is tested without edits)."""

from __future__ import annotations

import dataclasses
import inspect
import math
from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox import SimulationResult, simulate
from rhc_toolbox.config import registry
from rhc_toolbox.config.options import KalmanOptions, ObserverOptions, observer_bias
from rhc_toolbox.config.scenario import MeasurementConfig, Scenario
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.estimation.estimators import (
    Estimator,
    EstimatorSetup,
    NoCurrentEstimator,
    StepInput,
    TruthEstimator,
    make_estimator,
)
from rhc_toolbox.estimation.kalman import KalmanCurrentEstimator
from rhc_toolbox.estimation.observer import PaperObserver
from rhc_toolbox.sim.loop import ClosedLoop, run_loop
from rhc_toolbox.solvers import SolveResult, SolveStatus

ESTIMATORS = registry.names(registry.ESTIMATORS)
HONEST = tuple(name for name in ESTIMATORS if name != "truth")
DT = 0.2
# a constant current inside the paper band (0.4 m/s ± 15 %, 45° ± 10 %), off its centre
CONSTANT = 0.44 * np.array([math.cos(math.radians(49.0)), math.sin(math.radians(49.0))])


def setup_for(scenario: Scenario, position_std: float = 0.0) -> EstimatorSetup:
    return EstimatorSetup(0, DT, scenario.current, MeasurementConfig(position_std, 0.0))


def drive(
    est: Estimator,
    current: np.ndarray,
    steps: int,
    position_std: float = 0.0,
    seed: int = 0,
    u: float = 1.0,
    omega: float = 0.05,
) -> np.ndarray:
    """One vehicle on an arc (exact kinematics of Eq. 1) in a constant current; the
    estimator sees only noisy positions, the heading and the inputs. Estimates (steps, 2)."""
    rng = np.random.default_rng(seed)
    p, psi = np.zeros(2), 0.3
    est.update(np.array([*p, psi]))
    out = np.empty((steps, 2))
    for k in range(steps):
        step = StepInput(u, omega, psi, DT)
        p = p + DT * (step.water_velocity() + current)
        psi += omega * DT
        est.predict(step)
        est.update(np.array([*(p + position_std * rng.standard_normal(2)), psi]))
        out[k] = est.current
    return out


def relative_error(estimate: np.ndarray, true: np.ndarray) -> float:
    return float(np.linalg.norm(estimate - true) / np.linalg.norm(true))


# --- analytic answers ---------------------------------------------------------------


def test_water_velocity_is_the_exact_arc_displacement() -> None:
    u, omega, psi = 1.3, 0.7, 0.4
    step = StepInput(u, omega, psi, DT)
    exact = (u / omega) * np.array(
        [math.sin(psi + omega * DT) - math.sin(psi), math.cos(psi) - math.cos(psi + omega * DT)]
    )
    np.testing.assert_allclose(step.water_velocity() * DT, exact, rtol=1e-12)
    np.testing.assert_allclose(
        StepInput(u, 0.0, psi, DT).water_velocity(), u * np.array([math.cos(psi), math.sin(psi)])
    )


def test_observer_defaults_keep_the_bias_under_two_percent() -> None:
    o = ObserverOptions()
    assert observer_bias(o.lambda_c, o.K_c) < 0.02
    assert observer_bias(0.9, 0.5) == pytest.approx(0.1 / 0.6)


def test_observer_recovers_a_constant_current_within_two_percent(paper: Scenario) -> None:
    est = PaperObserver(setup_for(paper))
    estimates = drive(est, CONSTANT, 400)
    assert relative_error(estimates[-1], CONSTANT) < 0.02
    # and it converges exactly to the steady-state gain K_c/(1 − λ + K_c) of Eq. 16
    np.testing.assert_allclose(estimates[-1], est.steady_state_gain * CONSTANT, rtol=1e-9)


def test_observer_fixed_point_with_a_large_bias_matches_the_formula(paper: Scenario) -> None:
    est = PaperObserver(setup_for(paper), ObserverOptions(lambda_c=0.9, K_c=0.5))
    estimates = drive(est, CONSTANT, 300)
    np.testing.assert_allclose(estimates[-1], (0.5 / 0.6) * CONSTANT, rtol=1e-9)


@pytest.mark.parametrize("mean_reversion", [True, False])
@pytest.mark.parametrize("position_std", [0.0, 0.05])
def test_kalman_recovers_a_constant_current_within_two_percent(
    paper: Scenario, position_std: float, mean_reversion: bool
) -> None:
    est = KalmanCurrentEstimator(
        setup_for(paper, position_std), KalmanOptions(mean_reversion=mean_reversion)
    )
    estimates = drive(est, CONSTANT, 3000, position_std, seed=1)
    assert relative_error(estimates[-500:].mean(axis=0), CONSTANT) < 0.02
    if position_std == 0.0:
        assert relative_error(estimates[-1], CONSTANT) < 0.01


def test_kalman_beats_the_observer_under_position_noise(paper: Scenario) -> None:
    kalman = drive(KalmanCurrentEstimator(setup_for(paper, 0.05)), CONSTANT, 2000, 0.05)
    observer = drive(PaperObserver(setup_for(paper, 0.05)), CONSTANT, 2000, 0.05)

    def rmse(e: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((e[200:] - CONSTANT) ** 2, axis=1))))

    assert rmse(kalman) < 0.5 * rmse(observer)


@pytest.mark.parametrize("sigma", [0.02, 0.0])
def test_kalman_covariance_stays_symmetric_positive_definite(paper: Scenario, sigma: float) -> None:
    current = dataclasses.replace(paper.current, sigma_speed=sigma, sigma_direction_deg=sigma)
    setup = EstimatorSetup(0, DT, current, MeasurementConfig(0.0, 0.0))  # R at its floor
    est = KalmanCurrentEstimator(setup)
    rng = np.random.default_rng(0)
    p, psi = np.zeros(2), 0.0
    est.update(np.array([*p, psi]))
    for k in range(10_000):
        step = StepInput(1.0 + 0.5 * math.sin(k / 50), 0.3 * math.cos(k / 70), psi, DT)
        p = p + DT * (step.water_velocity() + CONSTANT)
        psi += step.omega * DT
        est.predict(step)
        est.update(np.array([*(p + 1e-3 * rng.standard_normal(2)), psi]))
        P = est.P
        assert np.allclose(P, P.T, rtol=0, atol=1e-15 * max(1.0, np.abs(P).max()))
        assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0, k


def test_a_nan_measurement_is_a_predict_only_step(paper: Scenario) -> None:
    for make in (KalmanCurrentEstimator, PaperObserver):
        est = make(setup_for(paper, 0.05))
        drive(est, CONSTANT, 50, 0.05)
        before_x, before_P = np.array(est.x), None if est.P is None else np.array(est.P)
        step = StepInput(1.0, 0.0, 0.0, DT)
        est.predict(step)
        predicted = np.array(est.x)
        est.update(np.array([np.nan, 1.0, 0.0]))
        np.testing.assert_array_equal(est.x, predicted)  # the update did nothing
        assert np.isfinite(est.x).all()
        if before_P is not None:
            assert np.trace(est.P) > np.trace(before_P)  # uncertainty grew
            assert not np.array_equal(est.x, before_x)  # position propagated


class ConstantInputs:
    """A backend that always asks for u = 0.8, ω = 0.1: the loop without an optimiser."""

    name = "constant"

    def __init__(self, problem: RHCProblem) -> None:
        self.problem = problem

    def solve(self, params: ProblemParameters, warm_start=None, rng=None) -> SolveResult:
        M = self.problem.horizon
        return SolveResult(
            inputs=np.column_stack([np.full(M, 0.8), np.full(M, 0.1)]),
            cost=0.0,
            status=SolveStatus.SUCCESS,
            iterations=1,
            evaluations=1,
            wall_time_s=1e-6,
        )


class DropoutLoop(ClosedLoop):
    """Vehicle 2's measurement is missing after control steps 3 and 4."""

    def measure(self, eta: np.ndarray) -> np.ndarray:
        z = super().measure(eta)
        if self.seed is not None and getattr(self, "k", 0) in (3, 4) and hasattr(self, "pose"):
            z[1] = np.nan
        return z


def test_a_missing_measurement_in_the_loop_is_flagged_and_survived(short: Scenario) -> None:
    loop = DropoutLoop(short, solver=ConstantInputs, estimator="kalman")
    result = run_loop(loop, seed=0)
    flagged = np.argwhere(result.measurement_missing)
    assert flagged.tolist() == [[3, 1], [4, 1]]
    assert np.isfinite(result.current_estimate).all() and np.isfinite(result.states).all()
    assert result.summary()["measurement_missing"] == 2
    # predict-only steps: vehicle 2's covariance grows while it is blind
    trace = result.current_covariance_trace[:, 1]
    assert trace[5] > trace[4] > trace[3]


# --- honesty: only truth can reach the true current ---------------------------------


def test_what_estimators_are_given_has_no_true_current(paper: Scenario) -> None:
    given = {f.name for cls in (EstimatorSetup, StepInput) for f in dataclasses.fields(cls)}
    # drift is the forecast's velocity ([forecast]): a published field, never the truth
    assert given == {"vehicle", "dt", "current", "measurement", "u", "omega", "heading", "drift"}
    # ``current`` is the scenario's published [current] table: no per-run draw, no state
    assert {f.name for f in dataclasses.fields(setup_for(paper).current)} == {
        "speed",
        "speed_spread",
        "direction_deg",
        "direction_spread",
        "lambda_speed",
        "lambda_direction",
        "sigma_speed",
        "sigma_direction_deg",
    }
    for spec in registry.ESTIMATORS:  # the protocol's inputs are a step and a pose
        cls = spec.load()
        assert list(inspect.signature(cls.predict).parameters) == ["self", "step"]
        assert list(inspect.signature(cls.update).parameters) == ["self", "z"]


class FrozenWorld(ClosedLoop):
    """Every measurement shows the vehicles where they started: a zero-motion world."""

    def measure(self, eta: np.ndarray) -> np.ndarray:
        return np.array(self.scenario.vehicles.initial, dtype=float)


def test_honest_estimators_cannot_follow_the_true_current(short: Scenario) -> None:
    """Same measurements and inputs, different true currents (seeds 0 and 1 draw other
    currents): every estimator but truth must give the same estimates in both runs."""
    for name in ESTIMATORS:
        loop = FrozenWorld(short, solver=ConstantInputs, estimator=name)
        a, b = run_loop(loop, seed=0), run_loop(loop, seed=1)
        assert not np.allclose(a.current_true, b.current_true)
        if name == "truth":
            np.testing.assert_array_equal(a.current_estimate, a.current_true[:-1])
            assert not np.allclose(a.current_estimate, b.current_estimate)
        else:
            np.testing.assert_array_equal(a.current_estimate, b.current_estimate)


def test_only_the_truth_class_is_revealed_the_current(short: Scenario) -> None:
    """A custom estimator with a ``reveal`` method of its own is not handed the truth."""

    class Snooper(NoCurrentEstimator):
        name = "snooper"

        def reveal(self, current_true: np.ndarray) -> None:
            self.x = np.array(current_true, dtype=float)

    result = simulate(short, solver=ConstantInputs, estimator=Snooper, seed=0)
    assert result.estimator == "snooper"
    np.testing.assert_array_equal(result.current_estimate, 0.0)


def test_custom_estimator_factory_gets_a_setup_per_vehicle(short: Scenario) -> None:
    seen: list[EstimatorSetup] = []

    def factory(setup: EstimatorSetup) -> Estimator:
        seen.append(setup)
        return PaperObserver(setup, ObserverOptions(lambda_c=0.5, K_c=0.5))

    result = simulate(short, solver=ConstantInputs, estimator=factory, seed=0)
    N = short.vehicles.count
    assert [s.vehicle for s in seen[-N:]] == list(range(N))
    assert result.estimator == "observer" and result.current_estimate.shape[1:] == (N, 2)


# --- contract suite over every registered estimator ---------------------------------


@pytest.mark.parametrize("name", ESTIMATORS)
def test_contract_finite_estimates_of_the_right_shape(
    name: str, short: Scenario, tmp_path: Path
) -> None:
    noisy = dataclasses.replace(short, measurement=MeasurementConfig(0.05, 0.0))
    result = simulate(noisy, solver=ConstantInputs, estimator=name, seed=2)
    K, N = noisy.steps, noisy.vehicles.count
    assert result.estimator == name
    assert result.current_estimate.shape == (K, N, 2)
    assert np.isfinite(result.current_estimate).all()
    assert result.current_covariance_trace.shape == (K, N)
    trace = result.current_covariance_trace
    assert np.isnan(trace).all() or (np.isfinite(trace).all() and (trace > 0).all())
    summary = result.summary()
    assert len(summary["current_rmse"]["per_vehicle"]) == N
    assert summary["current_rmse"]["mean"] == pytest.approx(
        np.mean(summary["current_rmse"]["per_vehicle"])
    )
    result.save(tmp_path)
    loaded = SimulationResult.load(tmp_path)
    for array in ("current_estimate", "current_covariance_trace", "measurement_missing"):
        np.testing.assert_array_equal(getattr(loaded, array), getattr(result, array))


@pytest.mark.parametrize("name", ESTIMATORS)
def test_contract_deterministic_and_reset_between_runs(name: str, short: Scenario) -> None:
    noisy = dataclasses.replace(short, measurement=MeasurementConfig(0.05, 0.0))
    loop = ClosedLoop(noisy, solver=ConstantInputs, estimator=name)
    first = run_loop(loop, seed=4)
    built = list(loop.estimators)
    other = run_loop(loop, seed=5)
    again = run_loop(loop, seed=4)
    assert all(a is not b for a, b in zip(built, loop.estimators, strict=True))  # rebuilt
    fresh = simulate(noisy, solver=ConstantInputs, estimator=name, seed=4)
    for run in (again, fresh):
        np.testing.assert_array_equal(run.current_estimate, first.current_estimate)
        np.testing.assert_array_equal(run.current_covariance_trace, first.current_covariance_trace)
    if name not in ("none",):
        assert not np.array_equal(other.current_estimate, first.current_estimate)


@pytest.mark.parametrize("name", ESTIMATORS)
def test_contract_registered_factory_builds_the_protocol(name: str, paper: Scenario) -> None:
    est = make_estimator(name, setup_for(paper))
    assert isinstance(est, Estimator) and est.name == name
    assert isinstance(est.current, np.ndarray)
    assert est.P is None or est.P.shape == (len(est.x), len(est.x))


def test_truth_rmse_is_zero_and_none_rmse_is_the_current_speed(short: Scenario) -> None:
    truth = simulate(short, solver=ConstantInputs, estimator="truth", seed=0)
    assert truth.summary()["current_rmse"]["mean"] == 0.0
    none = simulate(short, solver=ConstantInputs, estimator="none", seed=0)
    speeds = np.linalg.norm(none.current_true[:-1], axis=-1)
    np.testing.assert_allclose(none.current_rmse(), np.sqrt(np.mean(speeds**2, axis=0)))
    assert isinstance(make_estimator("truth", setup_for(short)), TruthEstimator)


def test_current_rmse_is_the_root_mean_squared_vector_error() -> None:
    from rhc_toolbox.sim.metrics import current_rmse

    true = np.zeros((4, 2, 2))
    estimate = true.copy()
    estimate[:, 0] = [0.3, 0.4]  # |error| = 0.5 at every step for vehicle 1
    estimate[:2, 1] = [0.0, 1.0]  # vehicle 2: error 1 at half the steps → √0.5
    np.testing.assert_allclose(current_rmse(estimate, true), [0.5, math.sqrt(0.5)])


def test_results_saved_before_estimators_still_load(short: Scenario, tmp_path: Path) -> None:
    result = simulate(short, solver=ConstantInputs, estimator="none", seed=0)
    result.save(tmp_path)
    with np.load(tmp_path / "result.npz") as data:
        old = {
            k: data[k]
            for k in data.files
            if k not in ("current_covariance_trace", "measurement_missing")
        }
    np.savez_compressed(tmp_path / "result.npz", **old)
    loaded = SimulationResult.load(tmp_path)
    assert np.isnan(loaded.current_covariance_trace).all()
    assert not loaded.measurement_missing.any()
    assert loaded.measurement_missing.shape == result.measurement_missing.shape
