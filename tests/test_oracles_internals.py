"""Independent oracles for internals so far checked only against other code.

Issue 26 (3). The compiled driver was checked against the Python loop, the fleet-batched
formation against the per-vehicle path, the estimators against recorded runs: a bug in
both (or in the reference) passed. Here each is checked against numbers computed in the
test from the paper's formula, written out in numpy:

- (a) the PSO update (Eq. 13, w_l = w_start − (w_start − w_end) l/L_max, both acceleration
  terms, the velocity clamp, clipping with the damped reflection of ``run_swarm``'s
  docstring) for injected random numbers, in the compiled driver and the Python loop.
  The seam exists already: ``run_swarm(randoms=...)`` and ``CompiledSwarm.run(randoms=...)``
  take R1, R2 for every generation, shape (L, 2, n, d), instead of drawing them (the
  driver's own xoshiro256** stream is then not used); no production change was needed;
- (b) Alg. 2's Eq. 27 quantities with a non-zero current at M = 3;
- (c) the Kalman filter's F, Q, H against their closed forms and its estimate against a
  two-step Kalman filter written out here; the paper's observer (Eq. 16) two steps;
- (d) Eq. 2 on the fleet-batched path (``desired_horizons`` → ``reference_frames`` →
  ``desired_horizons_at``) at a heading of atan2(4, 3) across a pattern switch.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.config.options import KalmanOptions, ObserverOptions, PSOOptions, SMCPSOOptions
from rhc_toolbox.config.scenario import CurrentBand, MeasurementConfig
from rhc_toolbox.control.codegen import find_compiler
from rhc_toolbox.control.problem import ProblemParameters, ProblemSettings, RHCProblem
from rhc_toolbox.estimation.estimators import EstimatorSetup, StepInput
from rhc_toolbox.estimation.kalman import KalmanCurrentEstimator
from rhc_toolbox.estimation.observer import PaperObserver
from rhc_toolbox.solvers.smc import penultimate_function
from rhc_toolbox.solvers.swarm import SwarmBackend, run_swarm
from rhc_toolbox.world.formation import Formation
from rhc_toolbox.world.reference import PolylineReference
from tests.helpers import asymmetric_settings, hand_pso_generation

DT = 0.5


def settings(horizon: int, **changes: float) -> ProblemSettings:
    return asymmetric_settings(horizon=horizon, **{"dt": DT, "gamma": 1.7, **changes})


def wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


def error(eta: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """Eq. 3."""
    x, y, psi = eta
    dx, dy = eta_d[0] - x, eta_d[1] - y
    c, s = math.cos(psi), math.sin(psi)
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap(eta_d[2] - psi)])


# -- (a) the PSO update --------------------------------------------------------------------

PSO_OPTIONS = dict(particles=4, generations=3, c1=1.5, c2=2.5, w_start=0.9, w_end=0.4)
PSO_PARAMS = ProblemParameters(
    eta0=np.zeros(3),
    eta_d=np.array([[10.0, 0.0, 0.0], [10.0, 0.0, 0.0]]),
    u_d=np.array([2.0, 2.0]),
    omega_d=np.zeros(1),
    current=np.zeros(2),
    others=np.zeros((0, 2, 2)),
)
X0 = np.array([[2.0, 0.0], [1.0, 0.5], [0.3, -0.6], [1.4, 0.8]])  # rows [u_0, ω_0]


def hand_cost(x: np.ndarray) -> float:
    """Eq. 10 for PSO_PARAMS at M = 1: η¹ = δt(u, 0, ω); J = (γ/2)|η_e¹|² +
    δt(η_e⁰ᵀQη_e⁰ + r_u(u − 2)² + r_ω ω²) (u_e = u − u_d, ω_e = ω; V̂_c = 0). Its minimum
    on the box is (u, ω) = (2, 0), particle 0."""
    u, w = x
    e0 = np.array([10.0, 0.0, 0.0])
    e1 = error(np.array([DT * u, 0.0, DT * w]), np.array([10.0, 0.0, 0.0]))
    return float(
        0.5 * 1.7 * e1 @ e1 + DT * (0.3 * e0[0] ** 2 + 0.04 * (u - 2.0) ** 2 + 0.07 * w**2)
    )


def hand_pso(randoms: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> dict[str, object]:
    """Eq. 13 with the paper's inertia schedule w_l = 0.9 − 0.5·l/L, each generation by
    :func:`tests.helpers.hand_pso_generation` (written from the formula), the personal
    and global bests updated after it."""
    L, c1, c2 = 3, 1.5, 2.5
    X = X0.copy()
    V = np.zeros_like(X)
    J = np.array([hand_cost(x) for x in X])
    Y, yJ = X.copy(), J.copy()
    on_bound = reflected = 0
    for gen in range(L):
        w = 0.9 - (0.9 - 0.4) * gen / L
        g = int(np.argmin(yJ))
        landed, put_back = hand_pso_generation(
            X, V, Y, g, randoms[gen], w, (c1, c2), (lower, upper)
        )
        on_bound, reflected = on_bound + landed, reflected + put_back
        J = np.array([hand_cost(x) for x in X])
        better = yJ > J
        Y[better], yJ[better] = X[better], J[better]
    g = int(np.argmin(yJ))
    return {"X": X, "best": Y[g], "cost": yJ[g], "on_bound": on_bound, "reflected": reflected}


def pso_randoms() -> np.ndarray:
    r = np.random.default_rng(5).random((3, 2, 4, 2))
    r[0, 1, 1, 0] = 0.4  # particle 1's u: 1 + (2.5·0.4)(2 − 1) = 2 = u_max exactly
    return r


def test_hand_pso_oracle_exercises_the_edges() -> None:
    """Oracle self-check: the injected numbers make a component land exactly on a bound
    (kept, not reflected) and others leave the box (reflected), and the hand cost is
    smallest at particle 0, (2, 0)."""
    problem = RHCProblem(settings(1))
    out = hand_pso(pso_randoms(), problem.lower, problem.upper)
    assert out["on_bound"] >= 1 and out["reflected"] >= 1
    costs = [hand_cost(x) for x in X0]
    assert int(np.argmin(costs)) == 0
    p = problem.pack(PSO_PARAMS)
    np.testing.assert_allclose(problem.batch("cost", 4)(X0, p), costs, rtol=1e-13)


def test_python_swarm_loop_against_hand_pso() -> None:
    """Oracle: :func:`hand_pso` (Eq. 13, paper's inertia 0.9 − 0.5 l/L_max, c1 ≠ c2).
    The Python loop with the same injected R1, R2 ends with the same particles, best and
    best cost."""
    problem = RHCProblem(settings(1))
    p = problem.pack(PSO_PARAMS)
    randoms = pso_randoms()
    expected = hand_pso(randoms, problem.lower, problem.upper)
    X = X0.copy()
    cost = problem.batch("cost", 4)
    outcome = run_swarm(
        lambda Z: cost(Z, p), X, problem.lower, problem.upper, PSOOptions(**PSO_OPTIONS),
        np.random.default_rng(0), randoms=randoms,
    )  # fmt: skip
    np.testing.assert_allclose(X, expected["X"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(outcome.best, expected["best"], rtol=0, atol=1e-12)
    assert outcome.best_cost == pytest.approx(expected["cost"], rel=1e-12)


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler: no compiled driver")
def test_compiled_swarm_driver_against_hand_pso() -> None:
    """Oracle: :func:`hand_pso` as above, for the compiled ``rhc_swarm_run`` of the pso
    backend (its generated cost, the C generation loop) with the same injected R1, R2."""
    problem = RHCProblem(settings(1))
    backend = solvers.make("pso", problem, **PSO_OPTIONS)
    assert isinstance(backend, SwarmBackend) and backend.driver is not None
    p = problem.pack(PSO_PARAMS)
    randoms = pso_randoms()
    expected = hand_pso(randoms, problem.lower, problem.upper)
    X = X0.copy()
    outcome, _ = backend.driver.run(
        X, p, problem.lower, problem.upper, backend.options, 1, False, randoms=randoms
    )
    np.testing.assert_allclose(X, expected["X"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(outcome.best, expected["best"], rtol=0, atol=1e-12)
    assert outcome.best_cost == pytest.approx(expected["cost"], rel=1e-12)


# -- (b) Alg. 2's Eq. 27 with a current ----------------------------------------------------


def test_eq27_speed_and_turn_by_hand_with_a_current_at_m3() -> None:
    """Oracle: Alg. 2 at M = 3 by hand: η² from two Euler steps of Eq. 1 with
    V̂_c = (0.3, −0.2); need_speed = |η_d(T) − p² − δtV̂_c|/δt, need_turn =
    |wrap(ψ_d(T) − ψ²)|/δt; the Eq. 19 input at M−1 = 2 clipped to each bound; the Eq. 26
    kernel around η_μ = η_d(T) − u_d(T)δt(cos, sin)ψ_d(T), times violation_weight when
    Eq. 27 fails (here the speed, 3.3 m/s > u_max = 2)."""
    problem = RHCProblem(settings(3))
    c = np.array([0.3, -0.2])
    eta_d = np.array([[0.5, 0.1, 0.2], [1.0, 0.3, 0.3], [1.4, 0.6, 0.5], [2.9, 1.5, 0.75]])
    params = ProblemParameters(
        eta0=np.array([0.1, -0.1, 0.4]), eta_d=eta_d, u_d=np.array([0.5, 0.6, 0.7, 0.8]),
        omega_d=np.array([0.1, 0.2, -0.15]), current=c, others=np.zeros((0, 4, 2)),
    )  # fmt: skip
    z = np.array([1.0, 0.6, 1.3, 0.5, -0.4, 0.2])
    eta = params.eta0.copy()
    for m in range(2):
        eta = eta + DT * np.array(
            [z[m] * math.cos(eta[2]) + c[0], z[m] * math.sin(eta[2]) + c[1], z[3 + m]]
        )
    step = eta_d[3, :2] - eta[:2] - DT * c
    need_speed = float(np.hypot(*step)) / DT
    need_turn = abs(wrap(eta_d[3, 2] - eta[2])) / DT
    e = error(eta, eta_d[2])
    u = 0.2 * e[0] + 0.7 * math.cos(e[2]) - (c[0] * math.cos(eta[2]) + c[1] * math.sin(eta[2]))
    w = 0.35 * e[2] - 0.15
    options = SMCPSOOptions()
    centre = eta_d[3, :2] - 0.8 * DT * np.array([math.cos(0.75), math.sin(0.75)])
    kernel = math.exp(-0.5 * float((eta[:2] - centre) @ (eta[:2] - centre)) / 0.5**2)
    violates = need_speed >= 2.0 or need_turn >= 0.9
    assert violates and need_turn < 0.9  # the speed fails, the turn does not
    out = np.asarray(penultimate_function(problem, options)(z, problem.pack(params))).ravel()
    np.testing.assert_allclose(out[:3], eta, rtol=0, atol=1e-14)
    np.testing.assert_allclose(
        out[3:5], [min(max(u, 0.0), 2.0), min(max(w, -0.9), 0.9)], rtol=0, atol=1e-14
    )
    np.testing.assert_allclose(out[5:7], [need_speed, need_turn], rtol=0, atol=1e-13)
    assert options.kernel_sigma == 0.5
    assert out[7] == pytest.approx(kernel * options.violation_weight, rel=1e-12)


# -- (c) the Kalman filter and the observer ------------------------------------------------

BAND = CurrentBand(
    speed=0.4, speed_spread=0.15, direction_deg=30.0, direction_spread=0.1,
    lambda_speed=0.95, lambda_direction=0.8, sigma_speed=0.03, sigma_direction_deg=4.0,
)  # fmt: skip
MEASUREMENT = MeasurementConfig(position_std=0.05, heading_std=0.02)


def setup() -> EstimatorSetup:
    return EstimatorSetup(0, DT, BAND, MEASUREMENT)


@pytest.mark.parametrize("mean_reversion", [True, False])
def test_kalman_matrices_against_their_closed_forms(mean_reversion: bool) -> None:
    """Oracle: kalman's docstring: F = [[I, δtI], [0, F_V]], B = [[δtI, 0], [0, I − F_V]],
    H = [I, 0]; F_V has the eigenvalue λ_V = 0.95 along the mean current's direction
    (cos ψ̄, sin ψ̄) and λ_ψ = 0.8 across it (F_V = I without mean reversion); Q's current
    block is (1−λ_V²)σ_V² ddᵀ + (1−λ_ψ²)σ_ψ²V̄² nnᵀ (+ the floor), its position block
    (δt·u·σ_heading)² + floor; R = σ_position² I."""
    kf = KalmanCurrentEstimator(setup(), KalmanOptions(mean_reversion=mean_reversion))
    a = math.radians(30.0)
    d, n = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    F_V = kf.kf.F[2:, 2:]
    if mean_reversion:
        np.testing.assert_allclose(F_V @ d, 0.95 * d, rtol=0, atol=1e-14)
        np.testing.assert_allclose(F_V @ n, 0.8 * n, rtol=0, atol=1e-14)
    else:
        np.testing.assert_array_equal(F_V, np.eye(2))
    I2, O2 = np.eye(2), np.zeros((2, 2))
    np.testing.assert_allclose(kf.kf.F, np.block([[I2, DT * I2], [O2, F_V]]), atol=1e-15)
    np.testing.assert_allclose(kf.kf.B, np.block([[DT * I2, O2], [O2, I2 - F_V]]), atol=1e-15)
    np.testing.assert_array_equal(kf.kf.H, np.hstack([I2, O2]))
    np.testing.assert_allclose(kf.kf.R, 0.05**2 * I2, rtol=1e-15)
    floor = (1e-3 * KalmanOptions().position_std_floor) ** 2
    Q_V = (1 - 0.95**2) * 0.03**2 * np.outer(d, d) + (1 - 0.8**2) * (
        math.radians(4.0) * 0.4
    ) ** 2 * np.outer(n, n)
    Q = kf._process_noise(1.3, DT)
    np.testing.assert_allclose(Q[2:, 2:], Q_V + floor * I2, rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(Q[:2, :2], ((DT * 1.3 * 0.02) ** 2 + floor) * I2, rtol=1e-12)
    np.testing.assert_array_equal(Q[:2, 2:], O2)


def water(u: float, w: float, psi: float) -> np.ndarray:
    """(1/δt)∫R(ψ + ωt)[u, 0]ᵀdt over [0, δt], by hand."""
    if w == 0:
        return u * np.array([math.cos(psi), math.sin(psi)])
    return (u / (w * DT)) * np.array(
        [math.sin(psi + w * DT) - math.sin(psi), math.cos(psi) - math.cos(psi + w * DT)]
    )


STEPS = [StepInput(1.2, 0.3, 0.5, DT), StepInput(0.9, -0.2, 0.65, DT)]
Z = [np.array([1.0, 2.0, 0.5]), np.array([1.65, 2.45, 0.65]), np.array([2.1, 2.8, 0.55])]


def test_kalman_estimate_against_a_two_step_filter_by_hand() -> None:
    """Oracle: the Kalman filter written out: the first measurement sets the position
    (P_pos = R, no cross terms), then twice x⁻ = Fx + B[w, V̄], P⁻ = FPFᵀ + Q,
    K = P⁻Hᵀ(HP⁻Hᵀ + R)⁻¹, x = x⁻ + K(z − Hx⁻), P = (I − KH)P⁻(I − KH)ᵀ + KRKᵀ, with F, B,
    Q from their closed forms (test above) and w the step's mean water velocity by hand."""
    kf = KalmanCurrentEstimator(setup())
    a = math.radians(30.0)
    v_bar = 0.4 * np.array([math.cos(a), math.sin(a)])
    F, B, H, R = kf.kf.F.copy(), kf.kf.B.copy(), kf.kf.H.copy(), kf.kf.R.copy()
    s0 = KalmanOptions().initial_current_std
    x = np.concatenate([Z[0][:2], v_bar])
    P = np.diag([1.0, 1.0, s0**2, s0**2])
    P[:2, :2] = R
    kf.update(Z[0])
    for step, z in zip(STEPS, Z[1:], strict=True):
        Q = kf._process_noise(abs(step.u), DT)
        x = F @ x + B @ np.concatenate([water(step.u, step.omega, step.heading), v_bar])
        P = F @ P @ F.T + Q
        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
        x = x + K @ (z[:2] - H @ x)
        IKH = np.eye(4) - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T
        kf.predict(step)
        kf.update(z)
        np.testing.assert_allclose(kf.x, x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(kf.P, P, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kf.current, x[2:], rtol=0, atol=1e-12)


def test_paper_observer_two_steps_by_hand() -> None:
    """Oracle: Eq. 16 as pinned in DESIGN.md §3, λ = 0.9, K_c = 0.3 (not the defaults):
    ṽ(t) = (z(t) − z(t−1))/δt − (w(t) + V̂_c(t−1)); V̂_c(t) = λV̂_c(t−1) +
    (1−λ)K_cṽ(t−1) + λK_cṽ(t), from V̂_c = 0, Ṽ_c = 0; the first measurement only sets
    z(t−1)."""
    observer = PaperObserver(setup(), ObserverOptions(lambda_c=0.9, K_c=0.3))
    lam, k = 0.9, 0.3
    observer.update(Z[0])
    np.testing.assert_array_equal(observer.current, [0.0, 0.0])
    v_hat, last_gain = np.zeros(2), np.zeros(2)
    for n, step in enumerate(STEPS, start=1):
        residual = (Z[n][:2] - Z[n - 1][:2]) / DT - (
            water(step.u, step.omega, step.heading) + v_hat
        )
        v_hat = lam * v_hat + (1 - lam) * last_gain + lam * k * residual
        last_gain = k * residual
        observer.predict(step)
        observer.update(Z[n])
        np.testing.assert_allclose(observer.current, v_hat, rtol=0, atol=1e-13)
    assert observer.steady_state_gain == pytest.approx(0.3 / (1 - 0.9 + 0.3), rel=1e-15)


# -- (d) Eq. 2 on the fleet-batched path ---------------------------------------------------

HEADING = math.atan2(4.0, 3.0)
SWITCH = 10.0
PATTERN_A = np.array([[2.0, 0.5], [-1.5, 1.0], [-3.0, -2.0]])
PATTERN_B = np.array([[0.0, 3.0], [1.0, -2.5], [-2.0, 0.0]])
MU = (1, 0, 1)
NEIGHBORS = ((), (0,), (0, 1))


def formation(u_max: float = np.inf, omega_max: float = np.inf) -> Formation:
    reference = PolylineReference(np.array([[1.0, -2.0], [1.0 + 60.0, -2.0 + 80.0]]), 0.5)
    return Formation(
        reference, np.stack([PATTERN_A, PATTERN_B]), np.array([0.0, SWITCH]), ("a", "b"),
        MU, NEIGHBORS, u_max=u_max, omega_max=omega_max,
    )  # fmt: skip


def hand_eq2(t: float, positions: np.ndarray) -> np.ndarray:
    """Eq. 2 as pinned in DESIGN.md §3, positions only, N = 3 (≠ 4), μ = (1, 0, 1),
    N_2 = {1}, N_3 = {1, 2}: η_jd = (Σ_{i∈N_j}(η_i + R(ψ_r)(p_j − p_i)) +
    μ_j(η_r + R(ψ_r)p_j))/(|N_j| + μ_j), the reference moving at 0.5 m/s from (1, −2) on
    the heading atan2(4, 3), the offsets of pattern b from t = 10 s on."""
    offsets = PATTERN_B if t >= SWITCH else PATTERN_A
    c, s = math.cos(HEADING), math.sin(HEADING)
    rot = np.array([[c, -s], [s, c]])
    p_r = np.array([1.0, -2.0]) + 0.5 * t * np.array([0.6, 0.8])
    out = np.zeros((3, 2))
    for j in range(3):
        total = MU[j] * (p_r + rot @ offsets[j])
        for i in NEIGHBORS[j]:
            total = total + positions[i] + rot @ (offsets[j] - offsets[i])
        out[j] = total / (len(NEIGHBORS[j]) + MU[j])
    return out


def test_fleet_desired_horizon_eq2_eq4_across_a_pattern_switch() -> None:
    """Oracle: :func:`hand_eq2` at t_k + mδt, m = 0..M+1 (M = 3, δt = 0.5, t_k = 9 s: the
    switch at 10 s falls inside), then Eq. 4 by hand: ψ_d = atan2 of the forward
    difference, u_d = |Δp|/δt saturated to u_max = 2, ω_d = Δψ/δt (unwrapped) saturated
    to ω_max = 0.9; the raw peaks kept. Believed positions differ per step and vehicle."""
    M, t0 = 3, 9.0
    rng = np.random.default_rng(3)
    positions = rng.uniform(-5, 5, (3, M + 2, 2))
    times = t0 + DT * np.arange(M + 2)
    desired = np.array([hand_eq2(t, positions[:, m]) for m, t in enumerate(times)])  # (K, N, 2)
    desired = desired.transpose(1, 0, 2)  # (N, M+2, 2)
    f = formation(u_max=2.0, omega_max=0.9)
    got = f.desired_horizons(t0, DT, M, positions)
    np.testing.assert_allclose(got.eta_d[..., :2], desired[:, :-1], rtol=0, atol=1e-12)
    velocity = np.diff(desired, axis=1) / DT
    speed = np.hypot(velocity[..., 0], velocity[..., 1])
    psi = np.unwrap(np.arctan2(velocity[..., 1], velocity[..., 0]), axis=1)
    np.testing.assert_allclose(got.eta_d[..., 2], psi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.u_d, np.minimum(speed, 2.0), rtol=0, atol=1e-12)
    rate = np.diff(psi, axis=1) / DT
    np.testing.assert_allclose(got.omega_d, np.clip(rate, -0.9, 0.9), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.u_d_peak, speed.max(axis=1), rtol=0, atol=1e-12)
    assert (speed > 2.0).any()  # the switch makes a step the saturation cuts
    # the same through the batched frames of several horizons at once (row 1 = t0 + δt)
    frames = f.reference_frames(np.stack([times, times + DT]))
    again = f.desired_horizons_at(frames.at(0), DT, positions)
    np.testing.assert_allclose(again.eta_d, got.eta_d, rtol=0, atol=0)
    np.testing.assert_allclose(frames.psi_r, HEADING, rtol=0, atol=1e-15)
    shifted = np.array([hand_eq2(t + DT, positions[:, m]) for m, t in enumerate(times)])
    later = f.desired_horizons_at(frames.at(1), DT, positions)
    np.testing.assert_allclose(
        later.eta_d[..., :2], shifted.transpose(1, 0, 2)[:, :-1], rtol=0, atol=1e-12
    )


def test_metric_desired_positions_use_eq2_with_actual_states() -> None:
    """Oracle: :func:`hand_eq2` at two times on either side of the switch, through
    ``desired_positions_all`` (the path of the metric of Eq. 29)."""
    f = formation()
    positions = np.random.default_rng(8).uniform(-5, 5, (3, 2, 2))
    got = f.desired_positions_all([9.5, 10.0], positions)
    for m, t in enumerate([9.5, 10.0]):
        np.testing.assert_allclose(got[:, m], hand_eq2(t, positions[:, m]), rtol=0, atol=1e-12)
