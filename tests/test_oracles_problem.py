"""Independent oracles for the one symbolic RHC problem (rhc_toolbox/control/problem.py).

Every expected value is written out here from the paper's formulas as pinned in
DESIGN.md §3, never taken from other toolbox code: Eq. 1 (forward-Euler prediction
model), Eq. 3 (body-frame error, heading wrapped to (−π, π]), Eq. 5 (control split),
Eq. 10 (the discretised cost with the collision term of steps 1..M), Eq. 17 (the
decision vector) and Eq. 19 (terminal controller). No two of Q, R, γ, P, the gains, the
current components, the desired speeds or yaw rates are equal, the headings are away
from 0 and π/2 (and one heading error wraps), so a swapped pair, a dropped term or an
index off by one changes the answer. Parameter layouts are checked by reading back
values placed by hand. The CasADi Functions are evaluated directly (no compiled code).
"""

from __future__ import annotations

import dataclasses
import math
import re

import casadi as ca
import numpy as np
import pytest

from rhc_toolbox import load_scenario
from rhc_toolbox.config.scenario import ForecastConfig, VortexConfig
from rhc_toolbox.control.problem import (
    BatchEvaluator,
    BufferedFunction,
    ProblemParameters,
    ProblemSettings,
    RHCProblem,
    map_particles,
)
from tests.helpers import ASYMMETRIC, asymmetric_settings

Q, R = ASYMMETRIC.Q, ASYMMETRIC.R
GAMMA = 1.6
DT = 0.3
PENALTY = 40.0
D_SAFE = 1.4


# -- the formulas, by hand ---------------------------------------------------------------


def euler(eta: np.ndarray, u: float, w: float, c: np.ndarray, dt: float = DT) -> np.ndarray:
    """Eq. 1 with zero sway, one forward-Euler step (the prediction model)."""
    x, y, psi = eta
    return np.array(
        [x + dt * (u * math.cos(psi) + c[0]), y + dt * (u * math.sin(psi) + c[1]), psi + dt * w]
    )


def body_error(eta: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """Eq. 3: R(ψ)ᵀ(η_d − η), the heading error wrapped to (−π, π]."""
    x, y, psi = eta
    dx, dy = eta_d[0] - x, eta_d[1] - y
    e_psi = math.remainder(eta_d[2] - psi, 2 * math.pi)
    c, s = math.cos(psi), math.sin(psi)
    return np.array([c * dx + s * dy, -s * dx + c * dy, e_psi])


def input_error(u, w, psi, psi_e, u_d, w_d, c) -> np.ndarray:
    """Eq. 5: u_e = u − u_d cos ψ_e + V̂_c·(cos ψ, sin ψ), ω_e = ω − ω_d."""
    return np.array([u - u_d * math.cos(psi_e) + c[0] * math.cos(psi) + c[1] * math.sin(psi),
                     w - w_d])  # fmt: skip


def settings(horizon: int, n_others: int, **changes: object) -> ProblemSettings:
    return asymmetric_settings(
        horizon=horizon,
        dt=DT,
        gamma=GAMMA,
        collision_penalty=PENALTY,
        d_safe=D_SAFE,
        n_others=n_others,
        **changes,
    )


def tracking_cost(errors: list[np.ndarray], inputs: list[np.ndarray]) -> float:
    """Eq. 10 without the collision term, by hand: (γ/2)|e_M|² + δt Σ_m (e_mᵀ Q e_m +
    ũ_mᵀ R ũ_m) over the M = len(inputs) steps."""
    M = len(inputs)
    running = sum(errors[m] @ np.diag(Q) @ errors[m] + inputs[m] @ np.diag(R) @ inputs[m]
                  for m in range(M))  # fmt: skip
    return float(0.5 * GAMMA * errors[M] @ errors[M] + DT * running)


# a plan for up to M = 3: headings near 2.2 rad (second quadrant), turning inputs
ETA0 = np.array([0.4, -0.3, 2.2])
U = np.array([1.1, 0.8, 0.6])
W = np.array([0.3, -0.4, 0.5])
CURRENT = np.array([0.15, -0.08])
# the desired heading −3.0 at step 1 is 2π away from the vehicle's: its error wraps
ETA_D = np.array([[-0.5, 0.6, 2.6], [-0.7, 0.8, -3.0], [-0.9, 1.1, -2.8], [-1.2, 1.3, 2.9]])
U_D = np.array([0.5, 0.6, 0.55, 0.65])
OMEGA_D = np.array([0.2, -0.1, 0.15])
NEAR = np.array([0.6, -0.8])  # 1.0 m away: inside d_safe
FAR = np.array([5.0, 4.0])


def hand_plan(M: int, n_o: int, close: set[tuple[int, int]]):
    """The plan's rollout, errors, input errors and cost by hand (Eq. 1, 3, 5, 10).
    Other vehicle i sits 1 m from the predicted position at step m when (i, m) is in
    ``close``, else > 6 m away; at step 0 they are all close (never charged)."""
    etas = [ETA0]
    for m in range(M):
        etas.append(euler(etas[-1], U[m], W[m], CURRENT))
    errors = [body_error(etas[m], ETA_D[m]) for m in range(M + 1)]
    inputs = [
        input_error(U[m], W[m], etas[m][2], errors[m][2], U_D[m], OMEGA_D[m], CURRENT)
        for m in range(M)
    ]
    others = np.zeros((n_o, M + 1, 2))
    for i in range(n_o):
        for m in range(M + 1):
            near = m == 0 or (i, m) in close
            others[i, m] = etas[m][:2] + (NEAR if near else FAR + i)
    tracking = tracking_cost(errors, inputs)
    h = [float(any((i, m) in close for i in range(n_o))) for m in range(1, M + 1)]
    margins = [
        float(np.sum((etas[m][:2] - others[i, m]) ** 2) - D_SAFE**2)
        for m in range(1, M + 1)
        for i in range(n_o)
    ]
    params = ProblemParameters(
        eta0=ETA0,
        eta_d=ETA_D[: M + 1],
        u_d=U_D[: M + 1],
        omega_d=OMEGA_D[:M],
        current=CURRENT,
        others=others,
    )
    z = np.concatenate([U[:M], W[:M]])
    return params, z, etas, errors, inputs, tracking, h, margins


CASES = [
    (3, 2, {(0, 3), (1, 2)}),  # N = 3: the last step and a middle one charged
    (1, 0, set()),  # horizon 1, a single vehicle
    (2, 1, {(0, 1)}),  # N = 2, step 1 charged, the last (M = 2) not
    (3, 3, {(2, 3)}),  # N = 4, only the last vehicle at the last step
]


@pytest.mark.parametrize(("M", "n_o", "close"), CASES)
def test_cost_terms_of_a_hand_computed_plan(M: int, n_o: int, close: set) -> None:
    """Oracle: Eq. 10 by hand, J = (γ/2)|η_e^M|² + Σ_{m<M} δt(η_eᵐᵀQη_eᵐ + u_eᵐᵀRu_eᵐ)
    + δt·P·Σ_{m=1}^{M} h^m, with the rollout of Eq. 1, errors of Eq. 3 and Eq. 5, h^m = 1
    when any other vehicle is strictly closer than d_safe at step m (not step 0), the
    margins |p^m − o_i^m|² − d_safe² m-major, and [y_e^M, x_e^M] for Ω (Eq. 22)."""
    problem = RHCProblem(settings(M, n_o))
    params, z, etas, errors, inputs, tracking, h, margins = hand_plan(M, n_o, close)
    p = problem.pack(params)
    exact = {"rtol": 0, "atol": 1e-13}
    np.testing.assert_allclose(np.asarray(problem.rollout(z, p)).T, etas, **exact)
    np.testing.assert_allclose(problem.trajectory(z, p), etas, **exact)
    np.testing.assert_allclose(np.asarray(problem.errors(z, p)).T, errors, **exact)
    assert abs(errors[1][2]) < 1.2  # the wrapped heading error of step 1
    got_inputs = np.asarray(problem.input_errors(z, p)).T
    np.testing.assert_allclose(got_inputs, inputs, **exact)
    cost = tracking + DT * PENALTY * sum(h)
    assert float(problem.tracking_cost(z, p)) == pytest.approx(tracking, abs=1e-12)
    assert float(problem.cost(z, p)) == pytest.approx(cost, abs=1e-12)
    assert problem.evaluate_cost(z, p) == pytest.approx(cost, abs=1e-12)
    np.testing.assert_array_equal(np.asarray(problem.collision_indicator(z, p)).ravel(), h)
    assert float(problem.collision_count(z, p)) == sum(h)
    total, n = (float(v) for v in problem.cost_and_count(z, p))
    assert n == sum(h)
    assert total == pytest.approx(cost, abs=1e-12)
    total, n = (float(v) for v in problem.tracking_and_count(z, p))
    assert n == sum(h)
    assert total == pytest.approx(tracking, abs=1e-12)
    g = np.asarray(problem.collision_margins(z, p)).ravel()
    np.testing.assert_allclose(g, margins, rtol=0, atol=1e-12)
    r = np.asarray(problem.terminal_residuals(z, p)).ravel()
    np.testing.assert_allclose(r, [errors[M][1], errors[M][0]], **exact)
    # the same through the batch evaluator: two particles, the plan and the plan again
    Z = np.vstack([z, z])
    J2, n2 = problem.batch("cost_and_count", 2).evaluate(Z, p)
    np.testing.assert_allclose(J2, [cost, cost], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(n2, [sum(h), sum(h)])
    rolled = problem.batch("rollout", 2)(Z, p)
    assert rolled.shape == (2, 3 * (M + 1))
    np.testing.assert_allclose(rolled[1], np.ravel(etas), **exact)


@pytest.mark.parametrize("M", [1, 3])
def test_free_pose_functions_by_hand(M: int) -> None:
    """Oracle: the multiple-shooting terms (``poses``) on poses that are *not* the
    rollout: Eq. 10's tracking cost, the margins and [y_e^M, x_e^M] computed by hand from
    the given poses (errors at each given pose, Eq. 5 with each given heading)."""
    n_o = 2
    problem = RHCProblem(settings(M, n_o))
    params, z, *_ = hand_plan(M, n_o, set())
    poses = [ETA0 + np.array([0.1 * m, -0.2 * m, 0.3 * m]) for m in range(M + 1)]
    X = np.column_stack(poses)
    errors = [body_error(poses[m], ETA_D[m]) for m in range(M + 1)]
    inputs = [
        input_error(U[m], W[m], poses[m][2], errors[m][2], U_D[m], OMEGA_D[m], CURRENT)
        for m in range(M)
    ]
    want = tracking_cost(errors, inputs)
    p = problem.pack(params)
    f = problem.poses
    assert float(f.tracking_cost(X, z, p)) == pytest.approx(want, abs=1e-12)
    margins = [
        np.sum((poses[m][:2] - params.others[i, m]) ** 2) - D_SAFE**2
        for m in range(1, M + 1)
        for i in range(n_o)
    ]
    g = np.asarray(f.collision_margins(X, z, p)).ravel()
    np.testing.assert_allclose(g, margins, rtol=0, atol=1e-12)
    r = np.asarray(f.terminal_residuals(X, z, p)).ravel()
    np.testing.assert_allclose(r, [errors[M][1], errors[M][0]], rtol=0, atol=1e-13)
    assert problem.poses is f  # built once


def layout_params(M: int, n_o: int, base: float = 0.0) -> ProblemParameters:
    """Distinct known values in every field: η⁰ 1..3, η_d 10.., u_d 20.., ω_d 30..,
    V̂_c 40, 41, others 50.. (all + ``base``)."""
    return ProblemParameters(
        eta0=base + np.array([1.0, 2.0, 3.0]),
        eta_d=base + 10.0 + np.arange(3.0 * (M + 1)).reshape(M + 1, 3),
        u_d=base + 20.0 + np.arange(M + 1.0),
        omega_d=base + 30.0 + np.arange(float(M)),
        current=base + np.array([40.0, 41.0]),
        others=base + 50.0 + np.arange(2.0 * n_o * (M + 1)).reshape(n_o, M + 1, 2),
    )


def test_pack_layout_read_back_by_hand() -> None:
    """Oracle: ``p`` is [η⁰, η_d row by row (step-major), u_d, ω_d, V̂_c, others
    vehicle-major then step then (x, y)] (ProblemParameters docstring), written out
    here for M = 2 and two others (n_p = 3 + 9 + 3 + 2 + 2 + 12 = 31); the symbolic
    side reads each value back where the docstrings say (η_d column m is step m, other
    vehicle i at step m is column i·(M+1) + m)."""
    problem = RHCProblem(settings(2, 2))
    assert (problem.n_z, problem.n_p) == (4, 31)
    p = problem.pack(layout_params(2, 2))
    want = [1, 2, 3, *range(10, 19), 20, 21, 22, 30, 31, 40, 41, *range(50, 62)]
    np.testing.assert_array_equal(p, want)
    s = problem.symbols
    read = ca.Function(
        "read",
        [s.p],
        [s.etas[0], s.eta_d, s.u_d, s.omega_d, s.current, s.others, s.other(1, 2), s.other(0, 1)],
    )
    eta0, eta_d, u_d, omega_d, current, others, o12, o01 = (np.asarray(v) for v in read(p))
    np.testing.assert_array_equal(eta0.ravel(), [1, 2, 3])
    np.testing.assert_array_equal(eta_d, [[10, 13, 16], [11, 14, 17], [12, 15, 18]])
    np.testing.assert_array_equal(u_d.ravel(), [20, 21, 22])
    np.testing.assert_array_equal(omega_d.ravel(), [30, 31])
    np.testing.assert_array_equal(current.ravel(), [40, 41])
    np.testing.assert_array_equal(others, [[50, 52, 54, 56, 58, 60], [51, 53, 55, 57, 59, 61]])
    np.testing.assert_array_equal(o12.ravel(), [60, 61])
    np.testing.assert_array_equal(o01.ravel(), [52, 53])
    assert len(s.etas) == 3 and len(s.currents) == 3
    cur = ca.Function("cur", [s.z, s.p], list(s.currents))
    for c in cur(np.zeros(4), p):  # no forecast: V̂_c held at every step, M included
        np.testing.assert_array_equal(np.asarray(c).ravel(), [40, 41])


def test_pack_names_the_field_of_a_wrong_shape() -> None:
    """Oracle: each field's shape as documented, checked one field at a time: a wrong
    one is a ValueError naming the field and both shapes; the right ones pack."""
    problem = RHCProblem(settings(2, 1))
    good = layout_params(2, 1)
    shapes = {"eta0": (4,), "eta_d": (2, 3), "u_d": (2,), "omega_d": (3,), "current": (3,)}
    shapes["others"] = (2, 3, 2)
    for name, shape in shapes.items():
        bad = dataclasses.replace(good, **{name: np.zeros(shape)})
        got = re.escape(f"got {shape}")
        with pytest.raises(ValueError, match=rf"ProblemParameters\.{name}: expected .*{got}"):
            problem.pack(bad)
    assert problem.pack(good).dtype == np.float64
    ints = ProblemParameters(
        **{k: np.asarray(v, dtype=int) for k, v in vars(good).items() if v is not None}
    )
    packed = problem.pack(ints)
    assert packed.dtype == np.float64 and packed[2] == 3.0
    np.testing.assert_array_equal(packed, problem.pack(good))


def test_pack_fleet_rows_and_views_by_hand() -> None:
    """Oracle: ``pack_fleet`` row v is vehicle v's ``p`` (the hand layout above, the
    second vehicle's values + 100) and each view's fields read back those values."""
    problem = RHCProblem(settings(2, 2))
    fleet = [layout_params(2, 2), layout_params(2, 2, base=100.0)]
    fields = ("eta0", "eta_d", "u_d", "omega_d", "current", "others")
    P, views = problem.pack_fleet(*(np.stack([getattr(q, f) for q in fleet]) for f in fields))
    want = np.array([1, 2, 3, *range(10, 19), 20, 21, 22, 30, 31, 40, 41, *range(50, 62)], float)
    np.testing.assert_array_equal(P, [want, want + 100])
    assert P.shape == (2, 31) and not P.flags.writeable
    for view, params in zip(views, fleet, strict=True):
        for f in fields:
            got = getattr(view, f)
            assert got.shape == getattr(params, f).shape, f
            np.testing.assert_array_equal(got, getattr(params, f))
        assert view.time is None and view.forecast is None
    np.testing.assert_array_equal(views[1].others[1, 2], [160, 161])
    stacked = [np.stack([getattr(q, f) for q in fleet]) for f in fields]
    for k, name in enumerate(fields):
        wrong = [a if j != k else a[:, ..., :1] for j, a in enumerate(stacked)]
        with pytest.raises(ValueError, match=f"pack_fleet: {name}: expected shape"):
            problem.pack_fleet(*wrong)


# -- with a forecast (issue 25): V̂_c(p^m, t_k + mδt) = F(p^m, t_k + mδt; θ) + ĉ -----------

VORTEX = VortexConfig(circulation=8.0, core_radius=2.0, centre=(1.0, 0.5), drift=(0.1, -0.05))
SIGMA, SMOOTH = 0.1, 1.0
FORECAST = ForecastConfig(
    kind="vortex", vortex=VORTEX, error_speed=SIGMA, error_modes=1, smoothing=SMOOTH
)
THETA = np.array([0.3, -0.2, 0.7, 1.5, -0.6])  # κ_x, κ_y, β, a_x, a_y of the one mode


def vortex(xy: np.ndarray, t: float) -> np.ndarray:
    """The Lamb–Oseen vortex of the docs: drift + Γ/(2πr²)(1 − e^{−r²/r_c²})(−r_y, r_x)
    about the centre c(t) = centre + drift·t."""
    c = VORTEX
    rx = xy[0] - (c.centre[0] + c.drift[0] * t)
    ry = xy[1] - (c.centre[1] + c.drift[1] * t)
    r2 = rx * rx + ry * ry
    k = c.circulation / (2 * math.pi) * (1 - math.exp(-r2 / c.core_radius**2)) / r2
    return np.array([c.drift[0] - k * ry, c.drift[1] + k * rx])


def forecast(xy: np.ndarray, t: float, theta: np.ndarray = THETA) -> np.ndarray:
    """F = the vortex box-smoothed over the 3 × 3 points p + (L/2)(i, j), plus the one
    Fourier mode σ√2·a·cos(κ·p + β) (forecast module docstring)."""
    h = SMOOTH / 2
    base = sum(vortex(xy + h * np.array([i, j]), t) for i in (-1, 0, 1) for j in (-1, 0, 1)) / 9
    kx, ky, beta, ax, ay = theta
    phase = math.cos(kx * xy[0] + ky * xy[1] + beta)
    return base + SIGMA * math.sqrt(2.0) * np.array([ax * phase, ay * phase])


def forecast_problem(M: int, n_o: int = 1) -> RHCProblem:
    return RHCProblem(settings(M, n_o, forecast=FORECAST))


def test_rollout_parameters_layout_with_a_forecast_by_hand() -> None:
    """Oracle: the layout for M = 2, one other vehicle: η⁰ at 0..2, V̂_c at 17, 18
    (after η_d 3..11, u_d 12..14, ω_d 15, 16), others 19..24, t_k at 25, θ at 26..30
    (n_p = 31); everything else zero. Without t_k or θ it is a ValueError."""
    problem = forecast_problem(2)
    assert problem.n_p == 31
    eta0 = np.array([[0.4, -0.3, 2.2], [1.0, 2.0, -0.5]])
    current = np.array([[0.02, -0.03], [0.04, 0.01]])
    time = np.array([[12.0], [3.5]])
    theta = np.stack([THETA, THETA[::-1]])
    P = problem.rollout_parameters(eta0, current, time, theta)
    want = np.zeros((2, 31))
    want[:, 0:3], want[:, 17:19], want[:, 25:26], want[:, 26:31] = eta0, current, time, theta
    np.testing.assert_array_equal(P, want)
    P1 = problem.rollout_parameters(eta0, current, time.ravel(), theta)  # t_k as (K,)
    np.testing.assert_array_equal(P1, want)
    # θ may also come flat, vehicle by vehicle (K·n_θ,)
    np.testing.assert_array_equal(
        problem.rollout_parameters(eta0, current, time, theta.ravel()), want
    )
    for missing in ({"time": None, "forecast": theta}, {"time": time, "forecast": None}):
        msg = "^rollout_parameters: a forecast problem needs time and forecast$"
        with pytest.raises(ValueError, match=msg):
            problem.rollout_parameters(eta0, current, **missing)
    plain = RHCProblem(settings(2, 1))
    want = np.zeros((2, 25))
    want[:, 0:3], want[:, 17:19] = eta0, current
    np.testing.assert_array_equal(plain.rollout_parameters(eta0, current), want)


def forecast_params(problem: RHCProblem, t0: float, theta: np.ndarray) -> ProblemParameters:
    M, n_o = problem.horizon, problem.settings.n_others
    return ProblemParameters(
        eta0=ETA0,
        eta_d=ETA_D[: M + 1],
        u_d=U_D[: M + 1],
        omega_d=OMEGA_D[:M],
        current=CURRENT,
        others=np.full((n_o, M + 1, 2), 30.0),
        time=np.array([t0]),
        forecast=theta,
    )


@pytest.mark.parametrize("M", [1, 3])
def test_forecast_rollout_currents_and_cost_by_hand(M: int) -> None:
    """Oracle: Eq. 1 with the current F(p^m, t_k + mδt) + ĉ at every step m (the step's
    own position and time, m = M included in ``symbols.currents``), Eq. 5 with the same
    current at step m, Eq. 10 from those; ``current_now`` is F(η⁰, t_k) + ĉ. Here
    ĉ = (0.15, −0.08), t_k = 12 s, the vortex drifting, smoothing and one error mode on."""
    problem = forecast_problem(M)
    t0 = 12.0
    params = forecast_params(problem, t0, THETA)
    p = problem.pack(params)
    z = np.concatenate([U[:M], W[:M]])
    etas, currents = [ETA0], []
    for m in range(M):
        currents.append(forecast(etas[-1][:2], t0 + m * DT) + CURRENT)
        etas.append(euler(etas[-1], U[m], W[m], currents[-1]))
    currents.append(forecast(etas[-1][:2], t0 + M * DT) + CURRENT)
    exact = {"rtol": 0, "atol": 1e-12}
    np.testing.assert_allclose(problem.trajectory(z, p), etas, **exact)
    s = problem.symbols
    got = ca.Function("cur", [s.z, s.p], list(s.currents))(z, p)
    np.testing.assert_allclose([np.asarray(c).ravel() for c in got], currents, **exact)
    errors = [body_error(etas[m], ETA_D[m]) for m in range(M + 1)]
    inputs = [
        input_error(U[m], W[m], etas[m][2], errors[m][2], U_D[m], OMEGA_D[m], currents[m])
        for m in range(M)
    ]
    np.testing.assert_allclose(np.asarray(problem.input_errors(z, p)).T, inputs, **exact)
    want = tracking_cost(errors, inputs)
    assert problem.evaluate_cost(z, p) == pytest.approx(want, abs=1e-12)
    now = problem.current_now(params)
    assert now.dtype == np.float64
    np.testing.assert_allclose(now, currents[0], **exact)
    # the rollout reads only η⁰, ĉ, t_k and θ
    (P,) = problem.rollout_parameters(ETA0[None], CURRENT[None], np.array([t0]), THETA[None])
    np.testing.assert_allclose(problem.trajectory(z, P), etas, **exact)
    # and the free-pose cost uses the forecast at the given poses
    X = np.column_stack(etas)
    assert float(problem.poses.tracking_cost(X, z, p)) == pytest.approx(want, abs=1e-12)


def test_current_now_needs_both_time_and_forecast() -> None:
    """Oracle: with a forecast, ``current_now`` needs t_k and θ (each alone is an error,
    naming ProblemParameters); without one it is V̂_c itself, as floats."""
    problem = forecast_problem(1)
    good = forecast_params(problem, 2.0, THETA)
    for missing in ({"time": None}, {"forecast": None}):
        msg = "^ProblemParameters: a forecast problem needs time and forecast$"
        with pytest.raises(ValueError, match=msg):
            problem.current_now(dataclasses.replace(good, **missing))
    plain = RHCProblem(settings(1, 0))
    params = dataclasses.replace(good, current=np.array([1, -2]), others=np.zeros((0, 2, 2)))
    now = plain.current_now(params)
    assert now.dtype == np.float64
    np.testing.assert_array_equal(now, [1.0, -2.0])
    # a correction given as Python numbers (an object array) still comes back as floats
    boxed = dataclasses.replace(good, current=np.array([0.15, -0.08], dtype=object))
    now = problem.current_now(boxed)
    assert now.dtype == np.float64
    np.testing.assert_allclose(now, forecast(ETA0[:2], 2.0) + CURRENT, rtol=0, atol=1e-12)
    # t_k matters: the vortex has drifted between 2 s and 40 s
    later = problem.current_now(dataclasses.replace(good, time=np.array([40.0])))
    np.testing.assert_allclose(later, forecast(ETA0[:2], 40.0) + CURRENT, rtol=0, atol=1e-12)


def test_pack_fleet_with_a_forecast_reads_time_and_theta_back() -> None:
    """Oracle: with a forecast the rows end with t_k then θ (after the hand layout of
    M = 2, two others: 31 entries, then 31 and 32..36), and the views hold them; a
    missing t_k is a ValueError naming it."""
    problem = RHCProblem(settings(2, 2, forecast=FORECAST))
    fleet = [layout_params(2, 2), layout_params(2, 2, base=100.0)]
    fields = ("eta0", "eta_d", "u_d", "omega_d", "current", "others")
    stacked = [np.stack([getattr(q, f) for q in fleet]) for f in fields]
    time = np.array([[7.0], [8.0]])
    theta = np.array([70.0 + np.arange(5), 80.0 + np.arange(5)])
    P, views = problem.pack_fleet(*stacked, time, theta)
    assert P.shape == (2, 37)
    head = np.array([1, 2, 3, *range(10, 19), 20, 21, 22, 30, 31, 40, 41, *range(50, 62)], float)
    np.testing.assert_array_equal(P[0], [*head, 7, *range(70, 75)])
    np.testing.assert_array_equal(P[1], [*(head + 100), 8, *range(80, 85)])
    for v, view in enumerate(views):
        np.testing.assert_array_equal(view.time, time[v])
        np.testing.assert_array_equal(view.forecast, theta[v])
        np.testing.assert_array_equal(view.current, fleet[v].current)
        np.testing.assert_array_equal(view.others, fleet[v].others)
        np.testing.assert_array_equal(problem.pack(view), P[v])
    with pytest.raises(ValueError, match=r"pack_fleet: time: expected shape \(2, 1\), got None"):
        problem.pack_fleet(*stacked, None, theta)
    with pytest.raises(
        ValueError, match=r"^pack_fleet: forecast: expected shape \(2, 5\), got \(2, 4\)$"
    ):
        problem.pack_fleet(*stacked, time, theta[:, :4])


def test_terminal_plan_compensates_the_forecast_current_at_the_measured_pose() -> None:
    """Oracle: Eq. 19 through Eq. 5 at η⁰ with step 0's desired values (u_d⁰ = 0.5,
    ω_d⁰ = 0.2, not step 1's) and the current F(η⁰, t_k) + ĉ: u = K_x x_e + u_d cos ψ_e −
    V̂·(cos ψ, sin ψ), ω = K_ψ ψ_e + ω_d, held over M = 3 and clipped to Eq. 12b–c."""
    problem = forecast_problem(3)
    params = forecast_params(problem, 5.0, THETA)
    s = problem.settings
    e = body_error(ETA0, ETA_D[0])
    c = forecast(ETA0[:2], 5.0) + CURRENT
    u = s.K_x * e[0] + 0.5 * math.cos(e[2]) - (c[0] * math.cos(2.2) + c[1] * math.sin(2.2))
    w = s.K_psi * e[2] + 0.2
    assert 0 < u < s.u_max and abs(w) < s.omega_max
    np.testing.assert_allclose(problem.terminal_plan(params), [u] * 3 + [w] * 3, atol=1e-12)


def test_terminal_plan_zeroes_a_non_finite_input_before_clipping() -> None:
    """Oracle: a NaN current makes Eq. 19's u NaN (ω = K_ψψ_e + ω_d stays finite): u is
    replaced by 0 (= u_min here, so not moved by the clip), ω is the controller's."""
    problem = RHCProblem(settings(2, 0))
    params, *_ = hand_plan(2, 0, set())
    broken = dataclasses.replace(params, current=np.array([np.nan, 0.1]))
    e = body_error(ETA0, ETA_D[0])
    w = problem.settings.K_psi * e[2] + OMEGA_D[0]
    np.testing.assert_allclose(problem.terminal_plan(broken), [0, 0, w, w], rtol=0, atol=1e-14)


def test_settings_from_a_scenario_with_a_forecast() -> None:
    """Oracle: ``from_scenario`` resolves ``forecast.kind = "truth"`` to the current's
    field (kind and sub-table) and keeps the forecast's own errors; the problem then has
    t_k and θ in ``p`` (5K = 40 entries for the default 8 modes)."""
    vortex = {"circulation": 20.0, "core_radius": 6.0, "centre": [10.0, 10.0]}
    scenario = load_scenario(
        "paper-square",
        **{
            "current.kind": "vortex",
            "current.vortex": vortex,
            "forecast.kind": "truth",
            "forecast.amplitude": 0.5,
            "forecast.error_speed": 0.05,
        },
    )
    settings_ = ProblemSettings.from_scenario(scenario)
    assert settings_.forecast is not None
    assert settings_.forecast.kind == "vortex" and settings_.forecast.amplitude == 0.5
    assert settings_.forecast.vortex == scenario.current.vortex
    problem = RHCProblem.from_scenario(scenario)
    assert problem.forecast is not None and problem.forecast.n_params == 40
    M, n_o = 10, 3
    assert problem.n_p == 3 + 3 * (M + 1) + (M + 1) + M + 2 + 2 * n_o * (M + 1) + 1 + 40


# -- Eq. 17 vectors, the warm start, the Functions' interface ----------------------------


def test_split_join_and_shift_by_hand() -> None:
    """Oracle: Eq. 17, z = [u_0..u_{M−1}, ω_0..ω_{M−1}]; the warm start drops each
    block's first entry and repeats its last. Integers come back as floats."""
    problem = RHCProblem(settings(3, 0))
    inputs = problem.split([1, 2, 3, 7, 8, 9])
    assert inputs.dtype == np.float64
    np.testing.assert_array_equal(inputs, [[1, 7], [2, 8], [3, 9]])
    z = RHCProblem.join([[1, 7], [2, 8], [3, 9]])
    assert z.dtype == np.float64
    np.testing.assert_array_equal(z, [1, 2, 3, 7, 8, 9])
    shifted = RHCProblem.shift([1, 2, 3, 7, 8, 9])
    assert shifted.dtype == np.float64
    np.testing.assert_array_equal(shifted, [2, 3, 3, 8, 9, 9])
    np.testing.assert_array_equal(RHCProblem.shift(np.arange(6), blocks=3), [1, 1, 3, 3, 5, 5])
    np.testing.assert_array_equal(RHCProblem.shift([4, 5, 6], blocks=1), [5, 6, 6])
    traj = problem.trajectory(["1", 0, 1, 0, 0, 0], problem.rollout_parameters(
        np.zeros((1, 3)), np.zeros((1, 2)))[0])  # fmt: skip
    np.testing.assert_allclose(traj[:, 0], [0, DT, DT, 2 * DT], rtol=0, atol=1e-15)


def test_functions_answer_to_their_documented_names() -> None:
    """Oracle: the module docstring's Function names, called by keyword (z=, p=) with
    their named outputs, as a user of the CasADi objects does."""
    problem = RHCProblem(settings(1, 1))
    params, z, etas, *_ = hand_plan(1, 1, {(0, 1)})
    p = problem.pack(params)
    outputs = {
        "rollout": ("eta",),
        "errors": ("eta_e",),
        "input_errors": ("u_e",),
        "tracking_cost": ("J",),
        "collision_indicator": ("h",),
        "collision_count": ("n",),
        "cost": ("J",),
        "cost_and_count": ("J", "n"),
        "tracking_and_count": ("J", "n"),
        "collision_margins": ("g",),
        "terminal_residuals": ("r",),
    }
    for name, outs in outputs.items():
        f = getattr(problem, name)
        assert f.name() == name
        assert f.name_in() == ["z", "p"] and f.name_out() == list(outs), name
        assert set(f(z=z, p=p)) == set(outs)
    np.testing.assert_allclose(np.asarray(problem.rollout(z=z, p=p)["eta"]).T, etas, atol=1e-13)
    assert float(problem.cost_and_count(z=z, p=p)["n"]) == 1.0
    poses = problem.poses
    for f, name in zip(poses.__dict__.values(), ("tracking_cost", "collision_margins",
                                                 "terminal_residuals"), strict=True):  # fmt: skip
        assert f.name() == f"{name}_poses" and f.name_in() == ["eta", "z", "p"]
    assert [problem.symbols.z[0].name(), problem.symbols.p[0].name()] == ["z_0", "p_0"]
    assert problem.symbols.current.shape == (2, 1)


def test_bounds_of_eq12_and_clip() -> None:
    """Oracle: Eq. 12b–c with u_min = 0.1 < u_max = 2.0 and ω_max = 0.9 (no two
    equal): lower [0.1, 0.1, −0.9, −0.9], upper [2, 2, 0.9, 0.9] for M = 2, and the clip
    moves each entry onto its own bound."""
    problem = RHCProblem(settings(2, 0, u_min=0.1))
    np.testing.assert_array_equal(problem.lower, [0.1, 0.1, -0.9, -0.9])
    np.testing.assert_array_equal(problem.upper, [2.0, 2.0, 0.9, 0.9])
    np.testing.assert_array_equal(problem.clip(np.array([-1, 3, -1, 1.0])), [0.1, 2, -0.9, 0.9])


def test_batch_evaluator_shapes_counts_and_errors() -> None:
    """Oracle: scalar outputs come back (n,), vector outputs (n × size); ``calls``
    counts evaluations one by one; a particle array or a ``p`` of a wrong shape (either
    alone) is a ValueError with both given shapes; the result is a fresh array."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 3)
    f = ca.Function("f", [x, p], [x[0] * p[0] + x[1] * p[1] + p[2], ca.vertcat(x, 2 * x, p[2])])
    batch = BatchEvaluator(map_particles(f, 3), 3)
    assert map_particles(f, 3).name() == "f_x3"
    Z = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    P = np.array([10.0, 100.0, 0.5])
    first, second = batch.evaluate(Z, P)
    np.testing.assert_array_equal(first, [210.5, 430.5, 650.5])
    np.testing.assert_array_equal(second[1], [3, 4, 6, 8, 0.5])
    assert second.shape == (3, 5) and batch.calls == 1
    again = batch(Z.astype(np.float32), P)
    assert again is not first and batch.calls == 2
    first[0] = -1.0
    np.testing.assert_array_equal(batch(Z, P), [210.5, 430.5, 650.5])
    assert batch.calls == 3
    expected = r"^f_x3: expected particles of shape \(3, 2\) and p of shape \(3,\), "
    with pytest.raises(ValueError, match=expected + r"got \(2, 2\) and \(3,\)$"):
        batch(Z[:2], P)
    with pytest.raises(ValueError, match=r"got \(3, 2\) and \(4,\)"):
        batch(Z, np.zeros(4))
    assert batch.calls == 3


def test_buffered_function_converts_and_checks_its_arguments() -> None:
    """Oracle: ``function(*args)`` on numpy arrays of the Function's shapes; arguments
    are converted as ``np.asarray(·, float)`` converts them (numeric text included); a
    missing or extra argument is an error, not a silently reused buffer."""
    x, y = ca.SX.sym("x", 2, 2), ca.SX.sym("y")
    f = ca.Function("f", [x, y], [x * y, ca.trace(x)])
    call = BufferedFunction(f)
    prod, trace = call([["1", "2"], ["3", "4.5"]], "2")
    np.testing.assert_array_equal(prod, [[2, 4], [6, 9]])
    assert trace.shape == (1, 1) and trace[0, 0] == 5.5
    with pytest.raises(ValueError):
        call(np.eye(2))
    with pytest.raises(ValueError):
        call(np.eye(2), 1.0, 2.0)


def test_each_distinct_cosine_is_evaluated_once() -> None:
    """Oracle: the Functions are built with common-subexpression elimination (the
    swarms' generated C evaluates them per particle), so each distinct cosine is one
    instruction. Counted by hand for M = 3: the errors of Eq. 3 need cos ψ_m for
    m = 0..M (4); the tracking cost also needs cos ψ_e^m of Eq. 5 for m < M (3 more; the
    current term's cos ψ_m is the error's): 2M + 1 = 7 — shared by every cost Function."""
    problem = RHCProblem(settings(3, 2))

    def cosines(f: ca.Function) -> int:
        return sum(f.instruction_id(k) == ca.OP_COS for k in range(f.n_instructions()))

    assert cosines(problem.errors) == 4
    for name in ("tracking_cost", "cost", "cost_and_count", "tracking_and_count"):
        assert cosines(getattr(problem, name)) == 7, name
    assert cosines(problem.poses.tracking_cost) == 7


def test_batch_evaluator_edges_one_and_zero_particles() -> None:
    """Oracle: n = 1 is (1 × n_z) particles, outputs (1,); n = 0 (an evaluator over no
    particles, of a Function with empty inputs and outputs) takes (0 × 0) and returns
    empty (0,) results instead of dividing by zero; ``n`` is kept."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 3)
    one = BatchEvaluator(map_particles(ca.Function("f", [x, p], [x[0] * p[0] - x[1]]), 1), 1)
    assert one.n == 1
    np.testing.assert_array_equal(one(np.array([[2.0, 0.5]]), np.array([3.0, 0, 0])), [5.5])
    empty = ca.Function("e", [ca.SX.sym("z", 0), ca.SX.sym("p", 2)], [ca.SX(0, 1)])
    none = BatchEvaluator(empty, 0)
    assert none.n == 0
    (out,) = none.evaluate(np.zeros((0, 0)), np.zeros(2))
    assert out.shape == (0,)
    with pytest.raises(ValueError, match=r"expected particles of shape \(0, 0\)"):
        none.evaluate(np.zeros((0, 1)), np.zeros(2))


def test_batch_cache_holds_each_function_and_size() -> None:
    """Oracle: ``batch`` builds one evaluator per (Function, n) and keeps them all: two
    different Functions of the same name and two sizes, requested in turn, each come
    back as the same object every time (and each evaluates itself)."""
    problem = RHCProblem(settings(1, 0))
    z, p = problem.symbols.z, problem.symbols.p
    f = ca.Function("same", [z, p], [ca.sum1(z)])
    g = ca.Function("same", [z, p], [2 * ca.sum1(z)])
    first = {(h, n): problem.batch(h, n) for h in (f, g) for n in (2, 3)}
    for _ in range(2):
        for (h, n), evaluator in first.items():
            assert problem.batch(h, n) is evaluator
    assert problem.batch("cost", 2) is problem.batch("cost", 2)
    np.testing.assert_array_equal(first[(g, 2)](np.ones((2, 2)), np.zeros(problem.n_p)), [4, 4])


def test_buffered_function_refuses_sparse_inputs_by_name() -> None:
    """Oracle: the bound buffers are dense: a sparse input is a ValueError naming the
    Function and the input; the Function is kept as ``function``."""
    s = ca.SX.sym("s", ca.Sparsity.diag(2))
    with pytest.raises(ValueError, match="g: input 0 is not dense"):
        BufferedFunction(ca.Function("g", [s], [ca.sum1(ca.sum2(s))]))
    f = ca.Function("h", [ca.SX.sym("x", 2)], [ca.SX(ca.DM([1.0]))])
    call = BufferedFunction(f)
    assert call.function is f
    call.run()
    np.testing.assert_array_equal(call.outputs[0], [1.0])


def test_forecast_smoothing_points_share_their_offsets() -> None:
    """Oracle: with the 3 × 3 box smoothing of the forecast, the nine points
    p + (L/2)(i, j) have only three distinct x and three distinct y offsets from the
    vortex centre; built with common-subexpression elimination each predicted step
    squares those 3 + 3 once: 6M squares in the rollout (M = 3: 18; steps 0..M−1 need
    the current), and the collision terms add |p^m − o_i^m|² as two squares for each
    of the n_o = 2 others at steps 1..M: 18 + 12 = 30."""
    problem = forecast_problem(3, n_o=2)

    def squares(f: ca.Function) -> int:
        return sum(f.instruction_id(k) == ca.OP_SQ for k in range(f.n_instructions()))

    assert squares(problem.rollout) == 18
    assert squares(problem.collision_indicator) == 30
    assert squares(problem.collision_count) == 30
