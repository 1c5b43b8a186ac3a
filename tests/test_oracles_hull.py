"""Oracles for the hull's low-level controller (``world/hull_control.py``) and the 3-DOF
Otter it drives (``world/hull.py``), at bandwidths that differ from each other and from
``[plant]``'s defaults (k_u = 2, k_r = 4), so that a line using one gain in place of the
other, or a gain dropped, changes a hand-derived number.

The oracles: the documented control law τ_X = |X_u|u_c + M_11 k_u(u_c − u_r), τ_N =
d_r(ω_c) + M_33 k_r(ω_c − r) and the surge-first allocation, written out by hand; the
model's rate at states where C(ν_r)ν_r and the cross-flow drag vanish (so ν̇_r = M⁻¹(τ −
[|X_u|u_r, 0, 0])); RK4's amplification polynomial for the linear surge loop; the spin-
rate quadratic; and the steady state of the documented equations (Fossen's 3-DOF model
in the z-up frame, otter.py's data) solved by scipy from a numpy transcription that
shares no code with the toolbox."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt
import pytest
from scipy.optimize import fsolve

from rhc_toolbox.world import hull, hull_control
from tests.test_hull import M11, MASS, T_MAX, T_MIN, X_G, X_U, Y_P, strip_sum

FloatArray = npt.NDArray[np.float64]

# --- the rest of otter.py's data, by hand (the module docstring of world/hull.py) -----
I_G = 55.0 * (0.25 * 2.0) ** 2 + 55.0 * X_G**2  # hull's R_66 = L/4, shifted: 14.7898 kg m²
I_Z = I_G + MASS * X_G**2  # 16.3023 kg m²
M22 = MASS + 1.5 * 55.0  # 162.5 kg
M23 = MASS * X_G  # 11 kg m
M33 = I_Z + 1.7 * I_G  # 41.4451 kg m²
N_R = M33  # |N_r| = M_33 / T_yaw, T_yaw = 1 s
N_RR = 10 * M33  # |N_|r|r|
DRAFT = (MASS / 1025) / (2 * 0.4 * 0.25 * 2.0)  # 0.1951 m
C_D = 1.0836 + (0.9986 - 1.0836) * (0.25 / (2 * DRAFT) - 0.5585) / (0.6464 - 0.5585)
K_CF = 0.5 * 1026 * DRAFT * C_D * 0.1  # ½ρ T C_D Δx per strip point (N s²/m²)
C_CF = 0.5 * 1026 * DRAFT * C_D * strip_sum(3)  # the on-the-spot cross-flow: 60.81 N m s²
XS = np.linspace(-1.0, 1.0, 21)  # the strip points
K_U, K_R = 3.0, 7.0  # unequal, neither a default
P = hull.OTTER


def yaw_feedforward(w: float) -> float:
    """d_r(ω) = |N_r|ω + (|N_|r|r| + c_cf)|ω|ω: the yaw damping of a turn on the spot
    (u_r = v_r = 0: every strip's flow is x_i ω, so the cross-flow moment is
    −½ρTC_D Σ x_i |x_i ω| x_i ω Δx = −c_cf |ω|ω)."""
    return N_R * w + (N_RR + C_CF) * abs(w) * w


def allocation(tau_x: float, tau_n: float) -> tuple[float, float]:
    """The surge-first allocation as the module docstring states it (numpy)."""
    common = min(max(tau_x / 2, T_MIN), T_MAX)
    room = min(T_MAX - common, common - T_MIN)
    differential = min(max(tau_n / (2 * Y_P), -room), room)
    return common - differential, common + differential


def as_function(expr_of: object, *sizes: int) -> ca.Function:
    """A CasADi Function of SX symbols of the given sizes through ``expr_of``."""
    symbols = [ca.SX.sym(f"a{i}", n) for i, n in enumerate(sizes)]
    return ca.Function("f", symbols, [expr_of(*symbols)])  # type: ignore[operator]


def evaluate(expr_of: object, *args: FloatArray | list[float] | float) -> FloatArray:
    """``expr_of`` (of SX symbols) evaluated at ``args``, flattened."""
    sizes = [np.size(a) for a in args]
    return np.asarray(as_function(expr_of, *sizes)(*args), dtype=float).ravel()


# --- the control law and the allocation --------------------------------------------------


def test_otters_yaw_inertia_and_cross_flow_constants_by_hand() -> None:
    """The numbers the other oracles use, from otter.py's data (hull.py's docstring):
    I_g,zz = 55·0.5² + 55·0.1375² = 14.790, I_z = 14.790 + 80·0.1375² = 16.302, M_33 =
    I_z + 1.7 I_g,zz = 41.445; the strip sum Σ|x_i|³ = 2·Σ_{i=1}^{10}(i/10)³ = 6.05,
    times Δx = 0.605; c_cf = ½·1026·0.19512·1.00418·0.605 = 60.81 N m s²."""
    inertia, cross_flow = (I_Z, M33), C_CF
    assert inertia == pytest.approx((16.30234375, 41.445078125), abs=1e-12)
    assert strip_sum(3) == pytest.approx(0.605, abs=1e-12)
    assert cross_flow == pytest.approx(60.8124, abs=1e-4)
    m11, m22, m23, m33 = P.mass_matrix_entries
    assert (m11, m22, m23, m33) == pytest.approx((M11, M22, M23, M33), rel=1e-15)
    got = evaluate(lambda r: hull_control.yaw_damping(P, r), 0.3)
    assert got[0] == pytest.approx(N_R * 0.3 + (N_RR + C_CF) * 0.09, rel=1e-12)  # 55.47 N m


@pytest.mark.parametrize(
    ("tau_x", "tau_n", "expected"),
    [
        # common 50 N; room min(119.682 − 50, 50 + 66.708) = 69.682 (forward limit binds);
        # 300/(2·0.395) = 379.7 N wanted, 69.682 given
        (100.0, 300.0, (50.0 - 69.682, T_MAX)),
        (100.0, -300.0, (T_MAX, 50.0 - 69.682)),
        # common −30 N; room min(149.682, 36.708) = 36.708 (reverse limit binds)
        (-60.0, 100.0, (T_MIN, -30.0 + 36.708)),
        # inside: common 40, differential 15.8/0.79 = 20 N, room 79.682
        (80.0, 15.8, (20.0, 60.0)),
        # τ_X beyond 2T_max: both at T_max, nothing left for the moment
        (400.0, 50.0, (T_MAX, T_MAX)),
        # τ_X below 2T_min: both at T_min
        (-200.0, -50.0, (T_MIN, T_MIN)),
    ],
)
def test_the_surge_first_allocation_where_it_binds(
    tau_x: float, tau_n: float, expected: tuple[float, float]
) -> None:
    """Allocation (module docstring): both propellers τ_X/2 clipped to [T_min, T_max] =
    [−66.708, 119.682] N, then ±τ_N/(2y_p) clipped to what keeps each in range; values by
    hand. τ_N > 0 (a left turn, z-up) is the starboard propeller pushing harder."""
    got = evaluate(lambda x, n: hull_control.allocate(P, x, n), tau_x, tau_n)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    assert allocation(tau_x, tau_n) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize(("k_u", "k_r"), [(K_U, K_R), (K_R, K_U)])
def test_thrusts_for_a_given_error_at_unequal_gains(k_u: float, k_r: float) -> None:
    """ν_r = (0.2, −0.1, 0.01), command (0.6, 0.05): τ_X = 77.554·0.6 + 85.5 k_u·0.4,
    τ_N = d_r(0.05) + 41.445 k_r·0.04 with d_r(0.05) = 2.0723 + 475.26·0.0025 = 3.2604
    N m. At (k_u, k_r) = (3, 7): τ_X = 149.13 N, τ_N = 14.865 N m: thrusts 74.566 ∓ 18.816
    N (inside the room 45.1); at (7, 3): τ_X = 285.93 N saturates (common = T_max, room
    0): both 119.682 N. Sway (v_r) enters neither demand (no sway control)."""
    nu, command = [0.2, -0.1, 0.01], [0.6, 0.05]
    tau_x = X_U * 0.6 + M11 * k_u * 0.4
    tau_n = yaw_feedforward(0.05) + M33 * k_r * 0.04
    assert yaw_feedforward(0.05) == pytest.approx(3.2604, abs=1e-4)
    expected = allocation(tau_x, tau_n)
    if k_u == K_U:
        assert (tau_x, tau_n) == pytest.approx((149.1327, 14.8650), abs=1e-3)
        assert expected == pytest.approx((55.7498, 93.3828), abs=1e-4)
    else:
        assert expected == (T_MAX, T_MAX)
    got = evaluate(lambda n, c: hull_control.thrust(P, n, c, k_u, k_r), nu, command)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("k_u", "k_r"), [(K_U, K_R), (K_R, 1.5)])
def test_the_closed_loop_rate_at_a_straight_run_through_the_water(k_u: float, k_r: float) -> None:
    """At ν_r = (u_r, 0, 0) the Coriolis terms are zero (each has r or v_r as a factor;
    the Munk moment is left out) and so is the cross-flow drag (every strip's flow v_r +
    x r is 0), so ν̇_r = M⁻¹(τ − [|X_u|u_r, 0, 0]) with τ = [T_p + T_s, 0, y_p(T_s − T_p)]:
    u̇ = (k_u + |X_u|/M_11)(u_c − u_r) while the allocation does not bind; the yaw row of
    the 2 × 2 sway–yaw inverse gives ṙ = M_22 τ_N/det, v̇ = −M_23 τ_N/det, det = M_22 M_33 −
    M_23² = 6613.8, τ_N = d_r(ω_c) + M_33 k_r ω_c (r = 0). The pose: η̇ = (u_r cos ψ +
    V_x, u_r sin ψ + V_y, r = 0). u_c = 0.5, u_r = 0.2, ω_c = 0.04, ψ = 0.7, V_c = (0.15,
    −0.25): e.g. k = (3, 7): u̇ = 3.9071·0.3 = 1.1721 m/s², τ_N = 1.6578 + 0.7604 + 11.6046
    = 14.023 N m, ṙ = 0.34454 rad/s², v̇ = −0.023323 m/s²; k = (7, 1.5): u̇ = 7.9071·0.3 =
    2.3721 m/s²."""
    u_c, u_r, w_c, psi, current = 0.5, 0.2, 0.04, 0.7, [0.15, -0.25]
    tau_x = X_U * u_c + M11 * k_u * (u_c - u_r)
    tau_n = yaw_feedforward(w_c) + M33 * k_r * w_c
    assert max(abs(tau_x / 2 - T_MAX), abs(tau_x / 2 - T_MIN)) > abs(tau_n / (2 * Y_P))
    det = M22 * M33 - M23**2
    assert det == pytest.approx(6613.825, abs=1e-3)
    expected = [
        u_r * math.cos(psi) + current[0],
        u_r * math.sin(psi) + current[1],
        0.0,
        (k_u + X_U / M11) * (u_c - u_r),
        -M23 * tau_n / det,
        M22 * tau_n / det,
    ]
    if k_u == K_U:
        assert expected[3:] == pytest.approx([1.172121, -0.023323, 0.344538], abs=1e-5)

    def rate(state: object, command: object, vc: object) -> object:
        return hull_control.closed_loop_rate(P, state, command, vc, k_u, k_r)

    got = evaluate(rate, [1.0, -2.0, psi, u_r, 0.0, 0.0], [u_c, w_c], current)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)


# --- integration: RK4 sub-steps ------------------------------------------------------------


@pytest.mark.parametrize(("dt", "n"), [(0.2, 4), (0.05, 1), (0.0501, 2), (0.13, 3), (0.15, 3)])
def test_substeps_are_the_ceiling_of_dt_over_fifty_milliseconds(dt: float, n: int) -> None:
    """⌈δt / 0.05 s⌉ (0.15/0.05 is 2.9999999999999996 in binary: still 3 sub-steps)."""
    assert hull_control.substeps(dt) == n


@pytest.mark.parametrize("dt", [0.2, 0.13])
def test_a_straight_run_is_rk4_of_the_linear_surge_loop_bit_for_bit(dt: float) -> None:
    """From rest, command (0.3, 0) at k_u = 5, k_r = 1.5: u̇ = −λ(u − u_c), λ = k_u +
    |X_u|/M_11 = 5.90707 1/s (τ_X(0) = 151.5 N < 2T_max, so the allocation never binds),
    and v_r = r = 0 throughout. One RK4 sub-step of h multiplies u − u_c by R(−λh) = 1 −
    λh + (λh)²/2 − (λh)³/6 + (λh)⁴/24, so after step k u = u_c(1 − R^{nk}) with n =
    ⌈δt/0.05⌉ sub-steps of h = δt/n (4 of 0.05 s; at δt = 0.13, 3 of 0.04333 s). Within
    1e-4 of the exact exponential too, 1 − e^{−λt}."""
    u_c, k_u = 0.3, 5.0
    lam = k_u + X_U / M11
    assert lam == pytest.approx(5.907069, abs=1e-6)
    n = math.ceil(dt / 0.05)
    z = lam * dt / n
    factor = 1 - z + z**2 / 2 - z**3 / 6 + z**4 / 24
    step = hull_control.hull_step_function(dt, 1, lambda xy, t, th: ca.vertcat(0, 0), 0, k_u, 1.5)
    state = np.zeros((6, 1))
    for k in range(1, 11):
        state = np.asarray(step(state, np.array([[u_c], [0.0]]), np.zeros((0, 1)), 0.0))
        assert state[3, 0] == pytest.approx(u_c * (1 - factor ** (n * k)), abs=1e-14)
        assert state[3, 0] == pytest.approx(u_c * (1 - math.exp(-lam * k * dt)), abs=1e-4)
        assert state[4, 0] == state[5, 0] == state[1, 0] == state[2, 0] == 0.0


# --- steady turns: the documented model's steady state ----------------------------------


def model_residual(nu: FloatArray, u_c: float, w_c: float, k_u: float, k_r: float) -> FloatArray:
    """τ − C(ν_r)ν_r − D(ν_r)ν_r of the documented model (hull.py's docstring), written out:
    (Cν)_X = −m r v − m x_g r² + Y_v̇ v r, (Cν)_Y = m r u − X_u̇ u r, (Cν)_N = m x_g r u (the
    Munk moment (X_u̇ − Y_v̇)uv left out); D = [|X_u|u, Σ c|f|f, |N_r|r + |N_|r|r||r|r +
    Σ c x|f|f] with f = v + x r the strips' flow (Y_v = 0); τ from the controller and the
    allocation above. Zero at the steady state."""
    u, v, r = nu
    tau_x = X_U * u_c + M11 * k_u * (u_c - u)
    tau_n = yaw_feedforward(w_c) + M33 * k_r * (w_c - r)
    t_p, t_s = allocation(tau_x, tau_n)
    tau = np.array([t_p + t_s, 0.0, Y_P * (t_s - t_p)])
    coriolis = np.array(
        [-MASS * r * v - MASS * X_G * r * r - 82.5 * v * r, MASS * r * u + 5.5 * u * r, M23 * r * u]
    )
    flow = v + XS * r
    strips = K_CF * np.abs(flow) * flow
    damping = np.array([X_U * u, strips.sum(), N_R * r + N_RR * abs(r) * r + (XS * strips).sum()])
    return np.asarray(tau - coriolis - damping, dtype=float)


def settled_state(u_c: float, w_c: float, k_u: float, k_r: float) -> FloatArray:
    """The root of :func:`model_residual` (scipy), from (u_c, 0, min(ω_c, 0.2))."""
    root, _, ok, message = fsolve(
        model_residual, [u_c, 0.0, min(w_c, 0.2)], (u_c, w_c, k_u, k_r), xtol=1e-13,
        full_output=True,
    )  # fmt: skip
    assert ok == 1, message
    return np.asarray(root, dtype=float)


@pytest.mark.parametrize(
    ("u_c", "w_c", "k_u", "k_r", "expected"),
    [
        # unsaturated: the yaw loop's proportional offset depends on k_r, the surge offset
        # (the turn's drag and the Coriolis force) on k_u
        (1.0, 0.1, K_U, K_R, (0.991970, -0.184553, 0.092592)),
        (1.0, 0.1, K_R, K_U, (0.996281, -0.181096, 0.088364)),
        # saturated (ω_c = π/2 at 1.5 m/s): the forward limit leaves the moment
        (1.5, math.pi / 2, K_U, K_R, (1.465031, -0.337679, 0.222838)),
        # on the spot at k_u = 8: the reverse limit; the surge loop's demand −M_11 k_u u
        # against the CG's centripetal force shifts r from the k_u = 2 value 0.29146
        (0.0, math.pi / 2, 8.0, 3.0, (0.001196, -0.000462, 0.291207)),
    ],
)
def test_steady_turn_settles_at_the_models_steady_state(
    u_c: float, w_c: float, k_u: float, k_r: float, expected: tuple[float, float, float]
) -> None:
    """steady_turn's (u, v, r) after 60 s is the steady state of the documented model
    under the documented control law (:func:`settled_state`, tabulated to 1e-6 here), at
    bandwidths other than the defaults; swapping k_u and k_r moves r by 4.4e-3."""
    oracle = settled_state(u_c, w_c, k_u, k_r)
    np.testing.assert_allclose(oracle, expected, rtol=0, atol=1e-6)
    turn = hull_control.steady_turn(u_c, w_c, surge_bandwidth=k_u, yaw_bandwidth=k_r)
    np.testing.assert_allclose([turn.u, turn.v, turn.r], oracle, rtol=0, atol=1e-9)
    assert (turn.u_command, turn.omega_command) == (u_c, w_c)
    assert turn.settled < 1e-9


def test_the_envelope_passes_its_command_and_bandwidths_to_every_speed() -> None:
    """turn_rate_envelope([0.5, 1], ω_c = 0.1, k_u = 3, k_r = 7): each row is the model's
    steady state at that speed with that command and those gains (not the defaults, not
    π/2): r = 0.095699 at 0.5 m/s and 0.092592 at 1 m/s."""
    rows = hull_control.turn_rate_envelope(
        [0.5, 1.0], omega_command=0.1, surge_bandwidth=K_U, yaw_bandwidth=K_R
    )
    assert [(row.u_command, row.omega_command) for row in rows] == [(0.5, 0.1), (1.0, 0.1)]
    for row in rows:
        oracle = settled_state(row.u_command, 0.1, K_U, K_R)
        np.testing.assert_allclose([row.u, row.v, row.r], oracle, rtol=0, atol=1e-9)
    assert [row.r for row in rows] == pytest.approx([0.095699, 0.092592], abs=1e-6)


def test_settled_is_the_spread_over_the_last_second() -> None:
    """A straight run that has not settled: 2 s (10 steps of 0.2 s) of command (0.3, 0)
    at k_u = 5. ``settled`` is the largest change of (u, v, r) over the last second: the
    six states at t = 1.0 … 2.0 s, here u's rise u_c(R^20 − R^40) = 8.1421e-4 m/s (RK4
    factor R of the previous test, 4 sub-steps per step), while u = u_c(1 − R^40) =
    0.299998 and v = r = 0."""
    z = (5.0 + X_U / M11) * 0.05
    factor = 1 - z + z**2 / 2 - z**3 / 6 + z**4 / 24
    turn = hull_control.steady_turn(0.3, 0.0, surge_bandwidth=5.0, yaw_bandwidth=1.5, seconds=2.0)
    spread = 0.3 * (factor**20 - factor**40)
    assert spread == pytest.approx(8.1421e-4, rel=1e-4)
    assert turn.settled == pytest.approx(spread, rel=1e-9)
    assert turn.u == pytest.approx(0.3 * (1 - factor**40), rel=1e-12)
    assert turn.v == turn.r == 0.0


# --- the hull's limits at other parameters ---------------------------------------------


@pytest.mark.parametrize(
    "changes",
    [{}, {"thrust_min": -40.0, "propeller_y": 0.5, "x_g": 0.3}, {"N_rr": -100.0, "N_r": -20.0}],
)
def test_spin_rate_limit_is_the_root_of_the_moment_balance(changes: dict[str, Any]) -> None:
    """y_p(2|T_min| − m x_g r²) = |N_r| r + (|N_|r|r| + c_cf) r²: the positive root of
    a r² + b r − 2 y_p|T_min| = 0 with a = |N_|r|r| + c_cf + y_p m x_g, b = |N_r|. Otter:
    a = 414.45 + 60.81 + 4.345 = 479.61, b = 41.445, c = −52.70: r = 0.29108 rad/s (16.7
    °/s; the simulated turn on the spot is 4e-4 rad/s off, from its few mm/s of surge).
    The parameters changed move every coefficient. max_speed is 2T_max/|X_u| at each."""
    p = dataclasses.replace(P, **changes)
    a = -p.N_rr + C_CF + p.propeller_y * p.mass * p.x_g
    b, c = -p.N_r, -2 * p.propeller_y * -p.thrust_min
    root = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert a * root**2 + b * root + c == pytest.approx(0.0, abs=1e-12)
    if not changes:
        assert root == pytest.approx(0.291078, abs=1e-6)
    assert hull.spin_rate_limit(p) == pytest.approx(root, rel=1e-12)
    assert hull.max_speed(p) == pytest.approx(2 * p.thrust_max / -p.X_u, rel=1e-15)


@pytest.mark.parametrize("dt", [0.2, 0.13])
def test_the_current_is_sampled_at_every_stages_position_and_time(dt: float) -> None:
    """A hull at rest in the water under a zero command stays at rest (τ_X = M_11 k_u(0 −
    0) = 0, τ_N = d_r(0) = 0), so it moves with V_c = (a t, b x): x(t) = x₀ + a(t² −
    t₀²)/2 and y(t) = y₀ + b[(x₀ − a t₀²/2)(t − t₀) + a(t³ − t₀³)/6], cubics, which RK4
    integrates exactly whatever its step (5th derivative 0), only if every stage samples
    the field at its own time and position. a = 0.04 m/s², b = −0.3 1/s, from (1, 2) at
    t₀ = 3 s: after one δt = 0.2 s, x = 1 + 0.02·(3.2² − 9) = 1.0248 and y = 2 − 0.3·(0.82·0.2
    + 0.04·(32.768 − 27)/6) = 1.939264."""
    a, b, t0, x0, y0 = 0.04, -0.3, 3.0, 1.0, 2.0
    step = hull_control.hull_step_function(
        dt, 1, lambda xy, t, th: ca.vertcat(a * t, b * xy[0]), 0, K_U, K_R
    )
    got = np.asarray(step([x0, y0, 0.4, 0, 0, 0], [0.0, 0.0], np.zeros((0, 1)), t0)).ravel()
    t1 = t0 + dt
    x = x0 + a * (t1**2 - t0**2) / 2
    y = y0 + b * ((x0 - a * t0**2 / 2) * (t1 - t0) + a * (t1**3 - t0**3) / 6)
    if dt == 0.2:
        assert (x, y) == pytest.approx((1.0248, 1.939264), abs=1e-12)
    np.testing.assert_allclose(got, [x, y, 0.4, 0, 0, 0], rtol=0, atol=1e-13)
