"""The closed loop's parts, each alone (issue 19): the plant, the sensing and estimators,
the fleet of controllers; the per-step quantities declared once; the stability check
run once per scenario and the estimators built once per reset."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.estimation.estimators import EstimatorSetup, StepInput
from rhc_toolbox.sim.fleet import ControllerFleet
from rhc_toolbox.sim.loop import ClosedLoop, run_loop
from rhc_toolbox.sim.plant import Plant
from rhc_toolbox.sim.quantities import VehicleQuantities, quantities
from rhc_toolbox.sim.record import StepRecord
from rhc_toolbox.sim.result import SimulationResult
from rhc_toolbox.sim.sensing import Sensing
from rhc_toolbox.solvers import SolveResult, SolveStatus
from rhc_toolbox.stability import gains

STEADY = {  # a constant current: its band has no spread, so the process is clipped flat
    "current.speed": 0.3,
    "current.speed_spread": 0.0,
    "current.direction_deg": 45.0,
    "current.direction_spread": 0.0,
}


def rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    a, b = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(a), np.random.default_rng(b)


# --- the plant -------------------------------------------------------------------------


def test_plant_moves_straight_by_speed_plus_current_exactly() -> None:
    """ω = 0 and a constant current: RK4 is exact, η⁺ = η + δt(R(ψ)[u, 0] + V_c)."""
    scenario = load_scenario("paper-square", **STEADY)
    plant = Plant(scenario)
    plant.reset(*rngs(0))
    start, dt = plant.eta.copy(), scenario.controller.dt
    inputs = np.column_stack([np.linspace(0.2, 1.4, 4), np.zeros(4)])
    for k in range(3):
        plant.step(inputs, k)
    drift = 0.3 * np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)])
    heading = start[:, 2:3]
    water = inputs[:, :1] * np.hstack([np.cos(heading), np.sin(heading)])
    np.testing.assert_allclose(
        plant.eta[:, :2], start[:, :2] + 3 * dt * (water + drift), atol=1e-12
    )
    np.testing.assert_array_equal(plant.eta[:, 2], start[:, 2])
    np.testing.assert_allclose(plant.current_true, np.tile(drift, (4, 1)), atol=1e-15)


def test_plant_turns_on_the_arc_of_constant_yaw_rate() -> None:
    """No current, u and ω constant: the circle of radius u/ω (RK4 to its order)."""
    scenario = load_scenario("paper-square", **{**STEADY, "current.speed": 0.0})
    plant = Plant(scenario)
    plant.reset(*rngs(0))
    start, dt = plant.eta.copy(), scenario.controller.dt
    u, omega, steps = 1.0, 0.5, 10
    for k in range(steps):
        plant.step(np.tile([u, omega], (4, 1)), k)
    t = steps * dt
    psi0 = start[:, 2]
    expected_x = start[:, 0] + u / omega * (np.sin(psi0 + omega * t) - np.sin(psi0))
    expected_y = start[:, 1] - u / omega * (np.cos(psi0 + omega * t) - np.cos(psi0))
    np.testing.assert_allclose(plant.eta[:, 0], expected_x, atol=1e-7)
    np.testing.assert_allclose(plant.eta[:, 1], expected_y, atol=1e-7)
    np.testing.assert_allclose(plant.eta[:, 2], psi0 + omega * t, atol=1e-12)


def test_plant_measurement_noise_has_the_scenario_std_and_none_is_exact() -> None:
    noisy = load_scenario(
        "paper-square", **{"measurement.position_std": 0.2, "measurement.heading_std": 0.05}
    )
    plant = Plant(noisy)
    plant.reset(*rngs(1))
    eta = np.zeros((20000, 3))
    z = plant.measure(eta)
    np.testing.assert_allclose(z.std(axis=0), [0.2, 0.2, 0.05], rtol=0.03)
    assert abs(z.mean(axis=0)).max() < 0.01
    exact = Plant(load_scenario("paper-square"))
    exact.reset(*rngs(1))
    assert np.array_equal(exact.measure(exact.eta), exact.eta)


def test_plant_reset_with_the_same_streams_repeats_the_current() -> None:
    plant = Plant(load_scenario("paper-square"))
    traces = []
    for _ in range(2):
        plant.reset(*rngs(7))
        trace = [plant.current_true.copy()]
        for k in range(5):
            plant.step(np.tile([0.5, 0.0], (4, 1)), k)
            trace.append(plant.current_true.copy())
        traces.append(np.array(trace))
    assert np.array_equal(traces[0], traces[1])
    assert not np.allclose(traces[0][0], traces[0][-1])  # the Gauss-Markov current moves


# --- sensing and estimators ------------------------------------------------------------


@dataclasses.dataclass
class Recording:
    """An estimator that records what it is told, and estimates a fixed current."""

    setup: EstimatorSetup
    name: str = "recording"
    calls: list[tuple[str, Any]] = dataclasses.field(default_factory=list)
    x: np.ndarray = dataclasses.field(default_factory=lambda: np.array([0.1, -0.2]))
    P: np.ndarray | None = None

    @property
    def current(self) -> np.ndarray:
        return self.x

    def predict(self, step: StepInput) -> None:
        self.calls.append(("predict", step))

    def update(self, z: np.ndarray) -> None:
        self.calls.append(("update", np.array(z)))


def test_sensing_builds_estimators_at_reset_and_predicts_before_it_updates() -> None:
    scenario = load_scenario("paper-square")
    built: list[Recording] = []

    def factory(setup: EstimatorSetup) -> Recording:
        built.append(Recording(setup))
        return built[-1]

    sensing = Sensing(scenario, factory)
    assert not built  # nothing built before a run
    eta = np.array(scenario.vehicles.initial, dtype=float)
    sensing.reset(eta, np.zeros((4, 2)))
    assert len(built) == 4 and sensing.name == "recording"
    assert [c[0] for c in built[2].calls] == ["update"]
    inputs = np.tile([0.8, 0.1], (4, 1))
    measured = eta + 0.1
    seen = sensing.observe(measured, inputs, sensing.estimates(), np.zeros((4, 2)))
    assert not seen["measurement_missing"].any()
    kinds = [c[0] for c in built[2].calls]
    assert kinds == ["update", "predict", "update"]
    step = built[2].calls[1][1]
    assert (step.u, step.omega, step.heading, step.dt) == (0.8, 0.1, eta[2, 2], 0.2)
    np.testing.assert_array_equal(sensing.pose, measured)
    sensing.reset(eta, np.zeros((4, 2)))
    assert len(built) == 8  # fresh estimators at every reset


def test_a_missing_measurement_is_dead_reckoned_with_the_estimate() -> None:
    scenario = load_scenario("paper-square")
    sensing = Sensing(scenario, Recording)
    eta = np.array(scenario.vehicles.initial, dtype=float)
    sensing.reset(eta, np.zeros((4, 2)))
    measured = eta.copy()
    measured[3] = np.nan
    inputs = np.tile([1.0, 0.0], (4, 1))
    estimate = sensing.estimates()
    seen = sensing.observe(measured, inputs, estimate, np.zeros((4, 2)))
    assert seen["measurement_missing"].tolist() == [False, False, False, True]
    psi = eta[3, 2]
    water = np.array([math.cos(psi), math.sin(psi)])
    np.testing.assert_allclose(
        sensing.pose[3, :2], eta[3, :2] + 0.2 * (water + np.array([0.1, -0.2]))
    )
    assert sensing.pose[3, 2] == psi
    with pytest.raises(ValueError, match="first measurement is missing"):
        sensing.reset(measured, np.zeros((4, 2)))


# --- the fleet of controllers ----------------------------------------------------------


@dataclasses.dataclass
class AlwaysFails:
    """A backend whose every solve fails with NaN inputs."""

    problem: RHCProblem
    name: str = "always-fails"

    def solve(self, params: ProblemParameters, warm_start=None, rng=None) -> SolveResult:
        M = self.problem.horizon
        return SolveResult(
            inputs=np.full((M, 2), np.nan),
            cost=math.nan,
            status=SolveStatus.FAILED,
            iterations=0,
            evaluations=0,
            wall_time_s=0.0,
        )


def test_fleet_falls_back_to_eq19_then_to_the_shifted_plan() -> None:
    scenario = load_scenario("paper-square")
    fleet = ControllerFleet(scenario, AlwaysFails)
    eta = np.array(scenario.vehicles.initial, dtype=float)
    solver_rngs = [np.random.default_rng(j) for j in range(4)]
    fleet.reset(eta, solver_rngs)
    estimate = np.zeros((4, 2))
    first = fleet.act(0, eta, estimate)
    assert first.quantities["fallbacks"].all()
    plans = np.stack([p for p in fleet.plans if p is not None])
    u_max, omega_max = scenario.vehicles.u_max, scenario.vehicles.omega_max
    assert (plans[..., 0] >= 0).all() and (plans[..., 0] <= u_max).all()
    assert (abs(plans[..., 1]) <= omega_max).all()
    np.testing.assert_array_equal(first.inputs, plans[:, 0])
    second = fleet.act(1, eta, estimate)  # the shifted previous plan: its second input
    assert second.quantities["fallbacks"].all()
    np.testing.assert_array_equal(second.inputs, plans[:, 1])
    assert fleet.broadcasts.shape == (4, scenario.controller.horizon + 1, 3)
    assert np.isfinite(fleet.broadcasts).all()
    assert (first.quantities["collision_others"] == 3).all()


def test_fleet_broadcast_starts_at_the_pose_and_follows_the_plan() -> None:
    """The broadcast is the prediction model's rollout of the plan (Euler, V̂_c held)."""
    scenario = load_scenario("paper-square", **{"solver.particles": 10, "solver.generations": 3})
    fleet = ControllerFleet(scenario)
    eta = np.array(scenario.vehicles.initial, dtype=float)
    fleet.reset(eta, [np.random.default_rng(j) for j in range(4)])
    estimate = np.tile([0.05, 0.02], (4, 1))
    fleet.act(0, eta, estimate)
    dt = scenario.controller.dt
    for j, plan in enumerate(fleet.plans):
        assert plan is not None
        pose = eta[j].copy()
        for m, (u, omega) in enumerate(plan):
            np.testing.assert_allclose(fleet.broadcasts[j, m], pose, atol=1e-12)
            pose = pose + dt * np.array(
                [u * math.cos(pose[2]) + 0.05, u * math.sin(pose[2]) + 0.02, omega]
            )
        np.testing.assert_allclose(fleet.broadcasts[j, -1], pose, atol=1e-12)


# --- quantities declared once ----------------------------------------------------------


def test_every_declared_quantity_reaches_the_record_the_result_and_the_file(
    tmp_path: Path,
) -> None:
    scenario = load_scenario(
        "paper-square", duration=1.0, **{"solver.particles": 8, "solver.generations": 2}
    )
    loop = ClosedLoop(scenario, solver="pso")
    loop.reset(0)
    record = loop.step()
    declared = [q.name for q in quantities()]
    assert {f.name for f in dataclasses.fields(VehicleQuantities)} == set(declared)
    for q in quantities():
        assert getattr(record, q.name).shape == (4, *q.dims(4)), q.name
    result = run_loop(loop, seed=0)
    K = scenario.steps
    for q in quantities():
        assert getattr(result, q.name).shape == (K + q.sample, 4, *q.dims(4)), q.name
        assert getattr(result, q.name).dtype == np.dtype(q.dtype), q.name
    result.save(tmp_path)
    with np.load(tmp_path / "result.npz") as data:  # diagnostics: only when recorded
        assert {q.name for q in quantities() if not q.diagnostic} <= set(data.files)
        assert not {q.name for q in quantities() if q.diagnostic} & set(data.files)
    summary = json.loads((tmp_path / "summary.json").read_text())
    for q in quantities():
        if q.summary_key is not None:
            assert q.summary_key in summary
    assert summary["fallbacks"] == 0 and summary["statuses"] == {"success": K * 4}
    loaded = SimulationResult.load(tmp_path)
    for q in quantities():
        np.testing.assert_array_equal(getattr(loaded, q.name), getattr(result, q.name))
    assert (loaded.collision_others == 3).all()


def test_results_saved_before_a_quantity_existed_load_with_its_fill(tmp_path: Path) -> None:
    scenario = load_scenario(
        "paper-square", duration=0.6, **{"solver.particles": 8, "solver.generations": 2}
    )
    result = simulate(scenario, solver="pso", seed=1)
    result.save(tmp_path)
    path = tmp_path / "result.npz"
    with np.load(path) as data:
        kept = {k: data[k] for k in data.files if k != "collision_others"}
    np.savez_compressed(path, **kept)
    loaded = SimulationResult.load(tmp_path)
    assert loaded.collision_others.shape == (3, 4) and (loaded.collision_others == -1).all()
    np.testing.assert_array_equal(loaded.states, result.states)


def test_a_step_record_without_a_declared_quantity_is_an_error() -> None:
    with pytest.raises(TypeError, match="collision_others"):
        StepRecord(  # type: ignore[call-arg]
            step=0,
            results=(),
            **{q.name: np.zeros(4) for q in quantities() if q.name != "collision_others"},
        )


# --- built once ------------------------------------------------------------------------


def test_the_stability_check_runs_once_per_scenario(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    original = gains.check_gains

    def counting(scenario: Scenario, **kw: Any) -> gains.GainReport:
        calls.append(scenario.name)
        return original(scenario, **kw)

    monkeypatch.setattr(gains, "check_gains", counting)
    gains._deterministic_report.cache_clear()
    scenario = load_scenario("paper-square", duration=1.0)
    for solver, seed in (("pso", 0), ("rhpso", 1), ("pso", 2)):
        loop = ClosedLoop(dataclasses.replace(scenario, seed=seed), solver=solver)
        assert loop.gain_report.holds
    assert calls == ["paper-square"]
    ClosedLoop(load_scenario("paper-square", duration=1.0, **{"controller.K_x": 0.3}), "pso")
    assert calls == ["paper-square", "paper-square"]  # another gain: checked again


def test_estimators_are_built_once_per_reset_not_at_construction() -> None:
    built: list[int] = []

    def factory(setup: EstimatorSetup) -> Recording:
        built.append(setup.vehicle)
        return Recording(setup)

    scenario = load_scenario(
        "paper-square", duration=0.4, **{"solver.particles": 8, "solver.generations": 2}
    )
    loop = ClosedLoop(scenario, solver="pso", estimator=factory)
    assert built == []
    run_loop(loop, seed=0)
    run_loop(loop, seed=1)
    assert built == [0, 1, 2, 3, 0, 1, 2, 3]
