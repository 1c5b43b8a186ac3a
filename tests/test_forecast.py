"""Forecast-aware prediction (``[forecast]``; issue 25, part 1): the controllers predict
with a forecast field sampled along the predicted trajectory, and the estimators
estimate the forecast's error. Oracles: hand-computed Euler rollouts of closed-form
fields, the Gaussian-process statistics the generated error must have, the observer's
fixed point, and the paper scenario unchanged without the table."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.config.scenario import ForecastConfig, VortexConfig
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.world.forecast import Forecast, ForecastRun
from tests.helpers import asymmetric_settings

# a steady, uniform field: a Lamb–Oseen vortex with negligible circulation is its drift
DRIFT = (0.3, -0.1)
UNIFORM = {
    "current.kind": "vortex",
    "current.vortex": {
        "circulation": 1e-12,
        "core_radius": 1.0,
        "centre": [1e6, 1e6],
        "drift": list(DRIFT),
    },
}
VORTEX = {
    "current.kind": "vortex",
    "current.vortex": {
        "circulation": 20.0,
        "core_radius": 6.0,
        "centre": [10.0, 10.0],
        "drift": [0.05, 0.02],
    },
}


def vortex_velocity(xy: np.ndarray, t: float, c: VortexConfig) -> np.ndarray:
    """The Lamb–Oseen vortex of the docs, written out in numpy (the oracle)."""
    rx = xy[0] - (c.centre[0] + c.drift[0] * t)
    ry = xy[1] - (c.centre[1] + c.drift[1] * t)
    r2 = rx * rx + ry * ry
    k = c.circulation / (2 * math.pi) * (1 - math.exp(-r2 / c.core_radius**2)) / r2
    return np.array([c.drift[0] - k * ry, c.drift[1] + k * rx])


def forecast_problem(horizon: int, forecast: ForecastConfig) -> RHCProblem:
    return RHCProblem(asymmetric_settings(horizon=horizon, forecast=forecast))


def params_for(problem: RHCProblem, t0: float, correction: np.ndarray) -> ProblemParameters:
    M = problem.horizon
    assert problem.forecast is not None
    return ProblemParameters(
        eta0=np.array([2.0, -1.0, 0.4]),
        eta_d=np.zeros((M + 1, 3)),
        u_d=np.zeros(M + 1),
        omega_d=np.zeros(M),
        current=correction,
        others=np.zeros((0, M + 1, 2)),
        time=np.array([t0]),
        forecast=np.zeros(problem.forecast.n_params),
    )


@pytest.mark.parametrize("horizon", [1, 4])
def test_rollout_samples_the_forecast_along_the_predicted_path(horizon: int) -> None:
    """p^{m+1} = p^m + δt(u_m[cos ψ_m, sin ψ_m] + a R(φ) F₀(p^m, t₀ + mδt + τ) + ĉ),
    computed by hand with the vortex written out: amplitude, rotation sign, phase,
    correction and the step's own time all enter (the last step included, M = 1 too)."""
    vortex = VortexConfig(circulation=20.0, core_radius=3.0, centre=(4.0, 0.0), drift=(0.1, 0.05))
    config = ForecastConfig(
        kind="vortex", vortex=vortex, amplitude=0.7, rotation_deg=30.0, time_offset=5.0
    )
    problem = forecast_problem(horizon, config)
    correction = np.array([0.02, -0.03])
    t0 = 12.0
    p = problem.pack(params_for(problem, t0, correction))
    z = np.concatenate([np.linspace(0.5, 1.2, horizon), np.linspace(0.3, -0.4, horizon)])
    got = problem.trajectory(z, p)
    phi = math.radians(30.0)
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    eta = np.array([2.0, -1.0, 0.4])
    want = [eta.copy()]
    for m in range(horizon):
        u, w = z[m], z[horizon + m]
        v = 0.7 * rot @ vortex_velocity(eta[:2], t0 + m * 0.2 + 5.0, vortex) + correction
        eta = eta + 0.2 * np.array([u * math.cos(eta[2]) + v[0], u * math.sin(eta[2]) + v[1], w])
        want.append(eta.copy())
    np.testing.assert_allclose(got, np.array(want), rtol=0, atol=1e-12)


def test_cost_uses_the_forecast_in_the_input_error_of_eq5() -> None:
    """u_e = u − u_d cos ψ_e + V̂·[cos ψ, sin ψ] with V̂ the forecast at p^m plus ĉ: at
    M = 1 the cost is γ/2|η_e¹|² + δt(η_e⁰ᵀQη_e⁰ + u_eᵀRu_e), by hand."""
    vortex = VortexConfig(circulation=1e-12, core_radius=1.0, centre=(1e6, 1e6), drift=(0.3, -0.1))
    problem = forecast_problem(1, ForecastConfig(kind="vortex", vortex=vortex, amplitude=2.0))
    correction = np.array([0.05, 0.04])
    params = params_for(problem, 0.0, correction)
    p = problem.pack(params)
    z = np.array([0.9, 0.2])
    v = 2.0 * np.array([0.3, -0.1]) + correction
    x, y, psi = params.eta0
    eta1 = np.array(
        [x + 0.2 * (0.9 * math.cos(psi) + v[0]), y + 0.2 * (0.9 * math.sin(psi) + v[1])]
    )
    eta1 = np.append(eta1, psi + 0.2 * 0.2)

    def body(eta: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
        c, s = math.cos(eta[2]), math.sin(eta[2])
        d = eta_d[:2] - eta[:2]
        e3 = (eta_d[2] - eta[2] + math.pi) % (2 * math.pi) - math.pi
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], e3])

    e0, e1 = body(params.eta0, np.zeros(3)), body(eta1, np.zeros(3))
    u_e = np.array([0.9 - 0.0 + v @ [math.cos(psi), math.sin(psi)], 0.2])
    Q, R = np.diag([0.3, 0.2, 0.05]), np.diag([0.04, 0.07])
    want = 0.5 * 2.0 * e1 @ e1 + 0.2 * (e0 @ Q @ e0 + u_e @ R @ u_e)
    assert problem.evaluate_cost(z, p) == pytest.approx(want, rel=1e-12)


def test_generated_error_has_the_gaussian_process_statistics() -> None:
    """Over draws, e has variance σ² per component at any point and correlation
    exp(−d²/(2ℓ²)) between points d apart (the squared-exponential kernel), the x and y
    components independent."""
    sigma, ell = 0.2, 15.0
    vortex = VortexConfig(circulation=1e-12, core_radius=1.0, centre=(1e6, 1e6))
    config = ForecastConfig(
        kind="vortex", vortex=vortex, error_speed=sigma, error_length=ell, error_modes=8
    )
    forecast = Forecast(config)
    rng = np.random.default_rng(7)
    points = np.array([[3.0, 4.0], [3.0 + ell, 4.0], [3.0, 4.0 + 2 * ell]])
    draws = np.stack([forecast.velocity(points, 0.0, forecast.draw(rng)) for _ in range(6000)])
    assert draws[:, 0].var(axis=0) == pytest.approx([sigma**2] * 2, rel=0.06)
    corr = np.mean(draws[:, 0, 0] * draws[:, 1, 0]) / sigma**2
    assert corr == pytest.approx(math.exp(-0.5), abs=0.05)
    far = np.mean(draws[:, 0, 1] * draws[:, 2, 1]) / sigma**2
    assert far == pytest.approx(math.exp(-2.0), abs=0.05)
    cross = np.mean(draws[:, 0, 0] * draws[:, 0, 1]) / sigma**2
    assert abs(cross) < 0.05
    # the speed bound used by the pruning holds at every sampled point
    for theta in (forecast.draw(rng) for _ in range(50)):
        xy = rng.uniform(-100, 100, (200, 2))
        assert np.hypot(*forecast.velocity(xy, 0.0, theta).T).max() <= forecast.bound(theta)


def test_forecasts_are_issued_at_every_refresh_and_held_between() -> None:
    """A new θ exactly when kδt reaches a multiple of ``refresh`` (step 25 at 5 s,
    δt = 0.2), the same θ before it; one θ per run without a refresh."""
    vortex = VortexConfig(circulation=1e-12, core_radius=1.0, centre=(1e6, 1e6))
    config = ForecastConfig(kind="vortex", vortex=vortex, error_speed=0.1, refresh=5.0)
    run = ForecastRun(Forecast(config), 0.2)
    run.reset(np.random.default_rng(3))
    assert [run.issue(k) for k in (0, 24, 25, 49, 50)] == [0, 0, 1, 1, 2]
    assert np.array_equal(run.theta(0), run.theta(24))
    assert not np.array_equal(run.theta(24), run.theta(25))
    once = ForecastRun(Forecast(ForecastConfig(kind="vortex", vortex=vortex, error_speed=0.1)), 0.2)
    once.reset(np.random.default_rng(3))
    assert once.issue(10_000) == 0 and np.array_equal(once.theta(0), run.theta(0))


def test_without_the_table_the_paper_scenario_is_unchanged() -> None:
    paper = load_scenario("paper-square")
    assert "forecast" not in paper.to_dict()
    assert RHCProblem.from_scenario(paper).forecast is None
    same = load_scenario("paper-square", **{"forecast.kind": "none"})
    assert same == paper and same.to_dict() == paper.to_dict()


def test_the_observer_estimates_the_forecast_error() -> None:
    """In a uniform current V with a forecast 0.5·V (amplitude error), the observer's
    correction tends to its fixed point K_c/(1 − λ + K_c)·(V − F) = 0.5·g·V, not g·V: it
    estimates what the forecast gets wrong; the recorded estimate is F + ĉ."""
    scenario = load_scenario(
        "paper-square",
        duration=60.0,
        **UNIFORM,
        **{"forecast.kind": "truth", "forecast.amplitude": 0.5, "estimator.name": "observer"},
        **{"estimator.lambda_c": 0.9, "estimator.K_c": 0.5},
    )
    result = simulate(scenario, seed=0)
    gain = 0.5 / (1 - 0.9 + 0.5)
    want = 0.5 * np.array(DRIFT) + gain * 0.5 * np.array(DRIFT)
    np.testing.assert_allclose(result.current_estimate[-1], np.tile(want, (4, 1)), atol=2e-3)


def test_a_perfect_forecast_with_the_oracle_predicts_the_true_current() -> None:
    """The oracle reveals the forecast's error V − F at the measured pose, so F + ĉ is
    the true current at every recorded step."""
    truth = simulate(
        load_scenario(
            "paper-square",
            duration=4.0,
            **VORTEX,
            **{"forecast.kind": "truth", "forecast.amplitude": 0.6, "estimator.name": "truth"},
        ),
        seed=0,
    )
    K = truth.current_estimate.shape[0]
    np.testing.assert_allclose(truth.current_estimate, truth.current_true[:K], atol=1e-12)
    assert truth.summary()["fallbacks"] == 0


@pytest.mark.parametrize("solver", ["smc-pso", "ipopt", "ipopt-ms", "mppi"])
def test_every_family_solves_with_a_forecast(solver: str) -> None:
    """Swarm (compiled lanes), gradient single and multiple shooting, sampling: a short
    closed loop with a forecast and a generated error runs without a fallback and tracks
    about as well as the paper's prediction does (the error model is mild)."""
    scenario = load_scenario(
        "paper-square",
        duration=6.0,
        **VORTEX,
        **{
            "forecast.kind": "truth",
            "forecast.amplitude": 0.8,
            "forecast.error_speed": 0.05,
            "forecast.refresh": 2.0,
            "solver.name": solver,
            "estimator.name": "observer",
        },
    )
    result = simulate(scenario, seed=1)
    summary = result.summary()
    assert summary["fallbacks"] == 0
    assert np.isfinite(result.states).all()
    without = load_scenario(
        "paper-square",
        duration=6.0,
        **VORTEX,
        **{"solver.name": solver, "estimator.name": "observer"},
    )
    assert summary["mean_error"] < 1.25 * simulate(without, seed=1).summary()["mean_error"]


def test_pruning_stays_exact_with_a_forecast() -> None:
    """collision_slots with a forecast: the reach grows by the forecast's bound, so a
    run with pruning is the run without it, bit for bit."""
    base = {
        **VORTEX,
        "forecast.kind": "truth",
        "forecast.error_speed": 0.1,
        "estimator.name": "none",
    }
    full = simulate(load_scenario("paper-square", duration=6.0, **base), seed=2)
    pruned = simulate(
        load_scenario("paper-square", duration=6.0, **base, **{"controller.collision_slots": 1}),
        seed=2,
    )
    np.testing.assert_array_equal(full.states, pruned.states)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"forecast.kind": "nowcast"}, r"forecast\.kind: must be one of none, truth"),
        ({"forecast.kind": "truth"}, r"forecast\.kind: 'truth' forecasts the scenario's current"),
        ({"forecast.amplitude": 0.5}, r"forecast\.amplitude: applies to a forecast only"),
        (
            {**VORTEX, "forecast.kind": "truth", "forecast.amplitude": -1.0},
            r"forecast\.amplitude: must be in \[0, 10\]",
        ),
        (
            {**VORTEX, "forecast.kind": "truth", "forecast.error_modes": 0},
            r"forecast\.error_modes: must be an integer in 1\.\.256",
        ),
        (
            {**VORTEX, "forecast.kind": "truth", "forecast.error_length": 0.0},
            r"forecast\.error_length: must be in \(0, 1e6\] m",
        ),
        (
            {**VORTEX, "forecast.kind": "truth", "forecast.refresh": -1.0},
            r"forecast\.refresh: must be ≥ 0 s",
        ),
        ({**VORTEX, "forecast.kind": "vortex"}, r"forecast\.vortex: required with kind = 'vortex'"),
        ({**VORTEX, "forecast.kind": "truth", "forecast.lead": 1}, r"forecast\.lead: unknown key"),
    ],
)
def test_bad_forecast_input_names_the_field(overrides: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ScenarioError, match=message):
        load_scenario("paper-square", **overrides)


def test_a_forecast_grid_must_cover_the_used_region(tmp_path) -> None:  # type: ignore[no-untyped-def]
    small = tmp_path / "small.npz"
    x, y, t = np.linspace(0, 5, 6), np.linspace(0, 5, 6), np.array([0.0])
    np.savez(small, x=x, y=y, t=t, u=np.zeros((1, 6, 6)), v=np.zeros((1, 6, 6)))
    with pytest.raises(ScenarioError, match=r"forecast\.grid\.file: .*must cover the used region"):
        load_scenario(
            "paper-square",
            **VORTEX,
            **{"forecast.kind": "grid", "forecast.grid": {"file": str(small)}},
        )
    with pytest.raises(ScenarioError, match=r"forecast\.grid\.file: no such file"):
        load_scenario(
            "paper-square",
            **VORTEX,
            **{"forecast.kind": "grid", "forecast.grid": {"file": str(tmp_path / "none.npz")}},
        )


def test_the_cli_refuses_a_bad_forecast_in_one_line() -> None:
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "rhc_toolbox.cli",
            "run",
            "paper-square",
            "--set",
            "forecast.kind=truth",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1
    assert "forecast.kind" in done.stderr


def test_the_forecast_study_runs_quick_with_its_figure(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A ``cells`` report: the table with the held-current error and the figure."""
    import csv

    from rhc_toolbox.experiments.study import run_study

    result = run_study("forecast-vortex", tmp_path, quick=True, progress=False)
    assert result.failed == 0 and all(c.complete for c in result.cells)
    assert (tmp_path / "forecast-vortex.png").stat().st_size > 1000
    with (tmp_path / "table.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 5
    held = [float(r["held_displacement"]) for r in rows]
    assert all(h >= 0 for h in held)  # the same currents (paired seeds), any prediction


def test_box_smoothing_keeps_linear_fields_and_damps_waves_by_the_closed_form() -> None:
    """The 3 × 3 box of width L: a field linear in space is unchanged; cos(kx) becomes
    (1 + 2 cos(kL/2))/3 · cos(kx) (the mean of cos over x − L/2, x, x + L/2)."""
    import casadi as ca

    from rhc_toolbox.world.forecast import box_smoothed

    xy, t = ca.SX.sym("xy", 2), ca.SX.sym("t")

    def linear(p: ca.SX, time: ca.SX) -> ca.SX:
        return ca.vertcat(0.3 + 0.02 * p[0] - 0.01 * p[1] + 0.001 * time, -0.1 + 0.04 * p[1])

    def wave(p: ca.SX, time: ca.SX) -> ca.SX:
        return ca.vertcat(0.2 * ca.cos(0.5 * p[0]), 0.1 * ca.cos(0.25 * p[1]))

    L = 3.0
    for field in (linear, wave):
        f = ca.Function("f", [xy, t], [box_smoothed(field, xy, t, L)])
        point = np.array([4.0, -7.0])
        got = np.asarray(f(point, 12.0)).ravel()
        if field is linear:
            want = np.asarray(ca.Function("g", [xy, t], [linear(xy, t)])(point, 12.0)).ravel()
        else:
            damp = lambda k: (1 + 2 * math.cos(k * L / 2)) / 3  # noqa: E731
            want = np.array(
                [0.2 * damp(0.5) * math.cos(0.5 * 4.0), 0.1 * damp(0.25) * math.cos(0.25 * -7.0)]
            )
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def test_a_smoothed_forecast_runs_and_misses_the_vortex_core() -> None:
    """Smoothing the vortex over 8 m (more than its 6 m core) lowers the forecast's
    speed inside the core: the predicted current at the vehicles differs from the
    truth, which the oracle's correction then makes up (F + ĉ = V, as unsmoothed)."""
    scenario = load_scenario(
        "paper-square",
        duration=4.0,
        **VORTEX,
        **{"forecast.kind": "truth", "forecast.smoothing": 8.0, "estimator.name": "truth"},
    )
    result = simulate(scenario, seed=0)
    K = result.current_estimate.shape[0]
    np.testing.assert_allclose(result.current_estimate, result.current_true[:K], atol=1e-12)
    config = ForecastConfig(
        kind="vortex",
        vortex=VortexConfig(circulation=20.0, core_radius=6.0, centre=(0, 0)),
        smoothing=8.0,
    )
    sharp = Forecast(dataclasses.replace(config, smoothing=0.0))
    smooth = Forecast(config)
    ring = np.array([[6.7, 0.0], [0.0, 6.7]])  # where the swirl peaks
    assert np.all(
        np.hypot(*smooth.velocity(ring, 0.0, np.zeros(0)).T)
        < np.hypot(*sharp.velocity(ring, 0.0, np.zeros(0)).T)
    )
