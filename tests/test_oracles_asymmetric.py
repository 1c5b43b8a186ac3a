"""Asymmetric parameters: analytic tests in which no two weights, gains or rates are equal.

Issue 26 (2). The paper's R = diag(0.04, 0.04), K_x = K_ψ = 0.2 and ω_d = 0 on straight
segments hide a swapped r_u/r_ω, a swapped gain or a dropped ω_d term. Here Q = (0.3, 0.2,
0.05), R = (0.04, 0.07), K_x = 0.2, K_ψ = 0.35, ω_d ≠ 0, a current with both components
non-zero and headings away from 0 and π/2. Every expected value is computed in the test
with numpy from the paper's formula as pinned in DESIGN.md §3 (Eq. 1, 3, 5, 10, 19, 21,
22, 24, 25, 30–31), never by other toolbox code and never from a recorded file.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rhc_toolbox.config.scenario import CurrentBand, Scenario
from rhc_toolbox.control.desired_motion import MotionBounds
from rhc_toolbox.control.problem import ProblemParameters, ProblemSettings, RHCProblem
from rhc_toolbox.stability.gains import (
    eq21_conditions,
    eq24_condition,
    eq25_condition,
    gain_interval,
)
from rhc_toolbox.world import model
from rhc_toolbox.world.currents import GaussMarkovCurrent
from tests.helpers import ASYMMETRIC, asymmetric_settings

Q, R = ASYMMETRIC.Q, ASYMMETRIC.R
GAMMA = 1.7
K_X, K_PSI = 0.2, 0.35
DT = 0.5
U_MAX, OMEGA_MAX = 2.0, 0.9


def settings(horizon: int) -> ProblemSettings:
    return asymmetric_settings(
        horizon=horizon,
        dt=DT,
        gamma=GAMMA,
        u_max=U_MAX,
        omega_max=OMEGA_MAX,
        K_x=K_X,
        K_psi=K_PSI,
    )


# -- the formulas, written out by hand ------------------------------------------------------


def euler(eta: np.ndarray, u: float, w: float, current: np.ndarray) -> np.ndarray:
    """Eq. 1 with zero sway, one forward-Euler step of δt (the prediction model)."""
    x, y, psi = eta
    return np.array(
        [x + DT * (u * math.cos(psi) + current[0]), y + DT * (u * math.sin(psi) + current[1]),
         psi + DT * w]
    )  # fmt: skip


def error(eta: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """Eq. 3: R(ψ)ᵀ(η_d − η), the heading error wrapped to (−π, π]."""
    x, y, psi = eta
    dx, dy = eta_d[0] - x, eta_d[1] - y
    e_psi = math.remainder(eta_d[2] - psi, 2 * math.pi)
    return np.array([math.cos(psi) * dx + math.sin(psi) * dy,
                     -math.sin(psi) * dx + math.cos(psi) * dy, e_psi])  # fmt: skip


def split(u: float, w: float, psi: float, psi_e: float, u_d: float, w_d: float, c: np.ndarray):
    """Eq. 5: u_e = u − u_d cos ψ_e + V̂_c·(cos ψ, sin ψ), ω_e = ω − ω_d."""
    return np.array([u - u_d * math.cos(psi_e) + c[0] * math.cos(psi) + c[1] * math.sin(psi),
                     w - w_d])  # fmt: skip


EXAMPLE = ProblemParameters(
    eta0=np.array([0.3, -0.2, 0.6]),
    eta_d=np.array([[1.1, 0.4, 0.9], [1.5, 0.7, 1.0], [1.8, 1.1, 1.25]]),
    u_d=np.array([0.5, 0.6, 0.55]),
    omega_d=np.array([0.2, -0.1]),
    current=np.array([0.15, -0.1]),
    others=np.zeros((0, 3, 2)),
)
Z = np.array([1.2, 0.7, 0.4, -0.3])  # [u_0, u_1, ω_0, ω_1]


def hand_rollout(p: ProblemParameters, z: np.ndarray) -> list[np.ndarray]:
    M = len(p.omega_d)
    etas = [p.eta0]
    for m in range(M):
        etas.append(euler(etas[-1], z[m], z[M + m], p.current))
    return etas


def test_tracking_cost_of_eq10_with_asymmetric_weights_and_turning_reference() -> None:
    """Oracle: Eq. 10 as pinned in DESIGN.md §3, by hand for M = 2:
    J = (γ/2)|η_e²|² + Σ_{m=0,1} δt(η_eᵐᵀQη_eᵐ + u_eᵐᵀRu_eᵐ), rollout by Eq. 1 (Euler),
    η_e by Eq. 3, u_e by Eq. 5 with ω_d = (0.2, −0.1) and V̂_c = (0.15, −0.1). Swapping
    r_u/r_ω, q_x/q_y or dropping ω_d changes J by more than the tolerance (checked)."""
    problem = RHCProblem(settings(2))
    p = problem.pack(EXAMPLE)
    etas = hand_rollout(EXAMPLE, Z)
    errors = [error(etas[m], EXAMPLE.eta_d[m]) for m in range(3)]
    inputs = [
        split(Z[m], Z[2 + m], etas[m][2], errors[m][2], EXAMPLE.u_d[m], EXAMPLE.omega_d[m],
              EXAMPLE.current)
        for m in range(2)
    ]  # fmt: skip

    def J(q: tuple[float, ...], r: tuple[float, ...], inputs: list[np.ndarray]) -> float:
        running = sum(
            errors[m] @ np.diag(q) @ errors[m] + inputs[m] @ np.diag(r) @ inputs[m]
            for m in range(2)
        )
        return float(0.5 * GAMMA * errors[2] @ errors[2] + DT * running)

    expected = J(Q, R, inputs)
    np.testing.assert_allclose(np.asarray(problem.rollout(Z, p)).T, etas, rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.asarray(problem.errors(Z, p)).T, errors, rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.asarray(problem.input_errors(Z, p)).T, inputs, rtol=0, atol=1e-14)
    assert float(problem.tracking_cost(Z, p)) == pytest.approx(expected, abs=1e-13)
    assert problem.evaluate_cost(Z, p) == pytest.approx(expected, abs=1e-13)
    no_omega_d = [v + np.array([0.0, EXAMPLE.omega_d[m]]) for m, v in enumerate(inputs)]
    for wrong in (J(Q, R[::-1], inputs), J((0.2, 0.3, 0.05), R, inputs), J(Q, R, no_omega_d)):
        assert abs(wrong - expected) > 1e-4


def test_terminal_residuals_are_y_e_then_x_e_of_the_last_step() -> None:
    """Oracle: Eq. 22, Ω = {y_e = 0, x_e ≥ 0}: ``terminal_residuals`` is [y_e^M, x_e^M]
    (problem docstring), here by hand from the M = 2 rollout above."""
    problem = RHCProblem(settings(2))
    e = error(hand_rollout(EXAMPLE, Z)[2], EXAMPLE.eta_d[2])
    r = np.asarray(problem.terminal_residuals(Z, problem.pack(EXAMPLE))).ravel()
    np.testing.assert_allclose(r, [e[1], e[0]], rtol=0, atol=1e-14)
    assert e[0] != pytest.approx(e[1], abs=1e-3)


def test_terminal_controller_eq19_through_eq5() -> None:
    """Oracle: Eq. 19 u_e = K_x x_e, ω_e = K_ψ ψ_e with Eq. 5 solved for the absolute
    inputs: u = K_x x_e + u_d cos ψ_e − V̂_c·(cos ψ, sin ψ), ω = K_ψ ψ_e + ω_d, with
    K_x = 0.2 ≠ K_ψ = 0.35 and ω_d = 0.25 ≠ 0."""
    eta, eta_d = np.array([1.0, 2.0, 0.7]), np.array([2.5, 1.2, 1.1])
    u_d, w_d, c = 0.6, 0.25, np.array([0.2, -0.15])
    e = error(eta, eta_d)
    u = K_X * e[0] + u_d * math.cos(e[2]) - (c[0] * math.cos(0.7) + c[1] * math.sin(0.7))
    w = K_PSI * e[2] + w_d
    got = np.asarray(model.terminal_control_function(K_X, K_PSI)(eta, eta_d, u_d, w_d, c))
    np.testing.assert_allclose(got.ravel(), [u, w], rtol=0, atol=1e-15)
    # its input errors are exactly the feedback of Eq. 19
    np.testing.assert_allclose(split(u, w, 0.7, e[2], u_d, w_d, c), [K_X * e[0], K_PSI * e[2]],
                               rtol=0, atol=1e-15)  # fmt: skip


def test_terminal_plan_holds_eq19_and_clips_each_input_to_its_own_bound() -> None:
    """Oracle: ``terminal_plan``: Eq. 19 at the measured pose, held over the horizon and
    clipped to Eq. 12b–c. Here ψ_e = 2.4 rad gives ω = 0.35·2.4 + 0.1 = 0.94 > ω_max = 0.9:
    clipped to 0.9 (not to u_max); u stays inside."""
    problem = RHCProblem(settings(3))
    params = ProblemParameters(
        eta0=np.array([0.0, 0.0, 0.3]),
        eta_d=np.tile([3.0, 1.0, 2.7], (4, 1)),
        u_d=np.full(4, 0.2),
        omega_d=np.full(3, 0.1),
        current=np.array([0.1, 0.05]),
        others=np.zeros((0, 4, 2)),
    )
    e = error(params.eta0, params.eta_d[0])
    assert e[2] == pytest.approx(2.4, abs=1e-15)
    u = K_X * e[0] + 0.2 * math.cos(e[2]) - (0.1 * math.cos(0.3) + 0.05 * math.sin(0.3))
    assert 0 < u < U_MAX and K_PSI * e[2] + 0.1 > OMEGA_MAX
    np.testing.assert_allclose(
        problem.terminal_plan(params), [u] * 3 + [OMEGA_MAX] * 3, rtol=0, atol=1e-14
    )


# -- stability conditions with asymmetric values -------------------------------------------


def test_eq21_uses_each_axis_its_own_weights(paper: Scenario) -> None:
    """Oracle: Eq. 21 by hand with γ = 1.7: x_e: γK_x − q_x − r_uK_x² = 0.34 − 0.3 − 0.0016
    = 0.0384; ψ_e: γK_ψ − q_ψ − r_ωK_ψ² = 0.595 − 0.05 − 0.008575 = 0.536425 (q_y does not
    enter); and the admissible K_x is the root pair of r_uK² − γK + q_x = 0."""
    controller = dataclasses.replace(paper.controller, gamma=GAMMA, Q=Q, R=R, K_x=K_X, K_psi=K_PSI)
    x, psi = eq21_conditions(controller)
    assert x.value == pytest.approx(0.0384, abs=1e-15)
    assert psi.value == pytest.approx(0.536425, abs=1e-15)
    disc = math.sqrt(GAMMA**2 - 4 * 0.04 * 0.3)
    lo, hi = (GAMMA - disc) / (2 * 0.04), (GAMMA + disc) / (2 * 0.04)
    k_x = x.admissible[0]
    assert (k_x.low, k_x.high) == (pytest.approx(lo, rel=1e-12), pytest.approx(hi, rel=1e-12))
    interval = gain_interval("controller.K_psi", "K_ψ", GAMMA, 0.05, 0.07)
    disc = math.sqrt(GAMMA**2 - 4 * 0.07 * 0.05)
    assert interval.low == pytest.approx((GAMMA - disc) / 0.14, rel=1e-12)
    assert interval.high == pytest.approx((GAMMA + disc) / 0.14, rel=1e-12)


def _motion(sup_u_d: float, sup_omega_d: float, top: float) -> MotionBounds:
    return MotionBounds(
        sup_u_d=sup_u_d, sup_u_d_raw=sup_u_d, sup_omega_d=sup_omega_d, top_current=top,
        transients=(), samples=1,
    )  # fmt: skip


def test_eq25_bound_subtracts_the_desired_yaw_rate(paper: Scenario) -> None:
    """Oracle: Eq. 23b with ω = ω_jd + K_ψψ_e, |ψ_e| ≤ π: K_ψ ≤ (ω_max − sup|ω_jd|)/π.
    With ω_max = π/2 and sup|ω_jd| = 0.3: bound (π/2 − 0.3)/π = 0.40451; K_ψ = 0.45 fails
    it although it passes the printed ω_max/π = 0.5 (a bound that ignored ω_jd)."""
    controller = dataclasses.replace(paper.controller, K_psi=0.45)
    c = eq25_condition(controller, paper.vehicles, _motion(0.5, 0.3, 0.46))
    assert c.bound == pytest.approx((math.pi / 2 - 0.3) / math.pi, rel=1e-15)
    assert c.margin == pytest.approx((math.pi / 2 - 0.3) / math.pi - 0.45, rel=1e-12)
    assert not c.holds
    assert eq25_condition(controller, paper.vehicles, _motion(0.5, 0.0, 0.46)).holds


def test_eq24_adds_desired_speed_and_top_current(paper: Scenario) -> None:
    """Oracle: u_max ≥ 2 sup(u_jd + V_c) with sup u_jd = 0.55 and top V_c = 0.4: bound
    1.9, margin 2 − 1.9 = 0.1; the x_e band of Eq. 24 is [0.95/K_x, (2 − 0.95)/K_x]."""
    controller = dataclasses.replace(paper.controller, K_x=0.25)
    c = eq24_condition(controller, paper.vehicles, _motion(0.55, 0.3, 0.4))
    assert c.bound == pytest.approx(1.9, abs=1e-15) and c.holds
    assert c.margin == pytest.approx(0.1, abs=1e-15)
    assert f"x_e ∈ [{0.95 / 0.25:.4g}, {1.05 / 0.25:.4g}] m" in c.note


# -- the Gauss–Markov current of Eq. 30–31 -------------------------------------------------

BAND = CurrentBand(
    speed=0.4,
    speed_spread=0.15,
    direction_deg=45.0,
    direction_spread=0.1,
    lambda_speed=0.9,
    lambda_direction=0.6,
    sigma_speed=0.02,
    sigma_direction_deg=2.0,
)


def test_gauss_markov_two_steps_by_hand_distinct_lambdas() -> None:
    """Oracle: Eq. 30–31 as pinned in DESIGN.md §3: V(k+1) = λV(k) + (1−λ)V̄ +
    √(1−λ²)σw(k), the same for ψ_c with its own λ, clipped to the band; each vehicle's
    mean uniform in the band. The seam: the process draws from the generator it is given
    (means of speed, then of direction, then w ~ N(0, 1) as (2, N) per step); the test
    draws the same numbers from an equally seeded generator and applies the formula
    itself. λ_V = 0.9 ≠ λ_ψ = 0.6: swapping them changes the second step."""
    N = 3
    process = GaussMarkovCurrent(BAND, N, np.random.default_rng(11))
    rng = np.random.default_rng(11)
    v_band = (0.4 * (1 - 0.15), 0.4 * (1 + 0.15))  # V̄(1 ± spread)
    a = math.radians(45.0)
    a_band = (a * (1 - 0.1), a * (1 + 0.1))
    v_mean, a_mean = rng.uniform(*v_band, size=N), rng.uniform(*a_band, size=N)
    np.testing.assert_array_equal(process.speed_mean, v_mean)
    np.testing.assert_array_equal(process.direction_mean, a_mean)
    v, psi = v_mean.copy(), a_mean.copy()
    sv = math.sqrt(1 - 0.9**2) * 0.02
    sa = math.sqrt(1 - 0.6**2) * math.radians(2.0)
    for _ in range(2):
        w = rng.standard_normal((2, N))
        v = np.clip(0.9 * v + 0.1 * v_mean + sv * w[0], *v_band)
        psi = np.clip(0.6 * psi + 0.4 * a_mean + sa * w[1], *a_band)
        process.step()
        np.testing.assert_allclose(process.speed, v, rtol=0, atol=1e-15)
        np.testing.assert_allclose(process.direction, psi, rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        process.velocity(), np.column_stack([v * np.cos(psi), v * np.sin(psi)]), atol=1e-15
    )


def test_gauss_markov_is_clipped_to_the_band() -> None:
    """Oracle: DESIGN.md §3 "clipped to [V_min, V_max]" (the band is the clip range):
    with σ large, after a step every speed and direction lies in its band and the ones
    the formula pushes out sit exactly on its edge."""
    band = dataclasses.replace(BAND, sigma_speed=5.0, sigma_direction_deg=500.0)
    process = GaussMarkovCurrent(band, 50, np.random.default_rng(2))
    rng = np.random.default_rng(2)
    lo, hi = 0.4 * (1 - 0.15), 0.4 * (1 + 0.15)
    a = math.radians(45.0)
    v_mean = rng.uniform(lo, hi, 50)
    rng.uniform(a * (1 - 0.1), a * (1 + 0.1), 50)  # the direction means
    w = rng.standard_normal((2, 50))
    raw = 0.9 * v_mean + 0.1 * v_mean + math.sqrt(1 - 0.9**2) * 5.0 * w[0]
    process.step()
    assert np.all(process.speed >= lo) and np.all(process.speed <= hi)
    np.testing.assert_array_equal(process.speed[raw > hi], hi)
    np.testing.assert_array_equal(process.speed[raw < lo], lo)
    inside = (raw >= lo) & (raw <= hi)
    np.testing.assert_allclose(process.speed[inside], raw[inside], rtol=0, atol=1e-15)
    assert (raw > hi).any() and (raw < lo).any()
