"""The dynamic hull (``[plant] model = "dynamic"``; issue 25, part 3) against analytic
oracles: the damping balances of a straight run and of a turn on the spot solved by hand
from otter.py's data, the closed-form surge decay, the kinematic circle and straight
line of Eq. 1, the structure of M, C and D; a short closed loop with two backends; bad
input through the command line; the kinematic default unchanged in the scenario data."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.config import registry
from rhc_toolbox.experiments.studyfile import read_study
from rhc_toolbox.sim.plant import Plant
from rhc_toolbox.world import hull, hull_control
from tests.helpers import assert_one_line_error, run_cli

# --- otter.py's data, by hand (T. I. Fossen, PythonVehicleSimulator, vehicles/otter.py)
G = 9.81
MASS = 55.0 + 25.0  # hull + payload (kg)
X_G = 55.0 * 0.2 / MASS  # CG (m)
U_MAX = 6 * 0.5144  # 6 knots (m/s)
X_U = 24.4 * G / U_MAX  # |X_u| (N s/m): 24.4 g N of bollard thrust at U_max
M11 = MASS + 0.1 * 55.0  # m − X_u̇ (kg)
M33 = 41.4  # otter.py's headingAutopilot: "moment of inertia in yaw including added mass"
T_MAX, T_MIN = 24.4 * G / 2, -13.6 * G / 2  # one propeller's thrust range (N)
Y_P = 0.395  # the propellers' lateral arm (m)
DT = 0.2
STILL: Callable[[Any, Any, Any], Any] = lambda xy, t, theta: ca.vertcat(0, 0)  # noqa: E731


def run_hull(
    command: tuple[float, float], seconds: float, k_u: float = 2.0, k_r: float = 4.0
) -> np.ndarray:
    """The hull under its low-level controller in still water from rest at the origin
    heading +x: the state [x, y, ψ, u_r, v_r, r] every δt, shape (steps + 1, 6)."""
    step = hull_control.hull_step_function(DT, 1, STILL, 0, k_u, k_r)
    state = np.zeros((6, 1))
    out = [state.ravel()]
    for k in range(round(seconds / DT)):
        state = np.array(step(state, np.array(command).reshape(2, 1), np.zeros((0, 1)), k * DT))
        out.append(state.ravel())
    return np.array(out)


def test_the_parameters_are_otters() -> None:
    p = hull.OTTER
    m11, m22, m23, m33 = p.mass_matrix_entries
    assert m11 == pytest.approx(M11)
    assert m22 == pytest.approx(MASS + 1.5 * 55.0)
    assert m23 == pytest.approx(MASS * X_G) == pytest.approx(11.0)
    assert m33 == pytest.approx(M33, abs=0.05)
    assert -p.X_u == pytest.approx(X_U)
    assert -p.N_r == pytest.approx(m33)  # T_yaw = 1 s
    assert (p.thrust_min, p.thrust_max) == pytest.approx((T_MIN, T_MAX))


# --- (a) straight run: the damping balance, the time constant, the speed limit -------


def test_a_straight_run_reaches_the_commanded_speed_with_the_expected_time_constant() -> None:
    """M_11 u̇ = −|X_u| u + τ_X, τ_X = |X_u| u_c + M_11 k_u (u_c − u): the feedforward
    balances the damping exactly, so u → u_c with τ = 1/(k_u + |X_u|/M_11) and no offset.
    (u_c = 0.8 m/s keeps τ_X(0) = 199 N under the 239 N of both propellers.)"""
    u_c, k_u = 0.8, 2.0
    tau = 1 / (k_u + X_U / M11)
    assert tau == pytest.approx(0.344, abs=1e-3)
    track = run_hull((u_c, 0.0), 4.0, k_u=k_u)
    t = DT * np.arange(len(track))
    np.testing.assert_allclose(track[:, 3], u_c * (1 - np.exp(-t / tau)), atol=2e-5)
    x = u_c * (t - tau * (1 - np.exp(-t / tau)))
    np.testing.assert_allclose(track[:, 0], x, atol=2e-5)
    np.testing.assert_array_equal(track[:, [1, 2, 4, 5]], 0.0)


def test_the_speed_saturates_where_full_thrust_balances_the_surge_damping() -> None:
    track = run_hull((5.0, 0.0), 20.0)
    assert track[-1, 3] == pytest.approx(2 * T_MAX / X_U, rel=1e-6)
    assert track[-1, 3] == pytest.approx(U_MAX, rel=1e-6)  # otter.py's U_max, by design
    assert hull.max_speed(hull.OTTER) == pytest.approx(U_MAX)


# --- (b) the thrust-limited yaw rate ---------------------------------------------------


def strip_sum(power: int) -> float:
    """Σ |x_i|^power Δx over otter.py's 21 strip points x_i = −1 … 1 m, Δx = 0.1 m."""
    return sum(abs(-1.0 + 0.1 * i) ** power * 0.1 for i in range(21))


def test_a_huge_yaw_rate_command_saturates_where_the_thrust_balances_the_yaw_damping() -> None:
    """u_c = 0, ω_c = 10 rad/s: both propellers give τ_X/2 ± what the reverse limit
    leaves, y_p (2|T_min| + τ_X) of moment, against the yaw damping of a turn on the spot
    |N_r| r + 10|N_r| r² + ½ρ T C_D Σ|x|³Δx r². τ_X is the surge loop's −M_11 k_u u, with
    u from the surge balance 0 = τ_X + m x_g r² − |X_u| u (the CG's centripetal force)."""
    k_u = 2.0
    draft = (MASS / 1025) / (2 * 0.4 * 0.25 * 2.0)
    c_d = 1.0836 + (0.9986 - 1.0836) * (0.25 / (2 * draft) - 0.5585) / (0.6464 - 0.5585)
    n_r = hull.OTTER.mass_matrix_entries[3]  # |N_r| = M_33 / T_yaw
    c_cf = 0.5 * 1026 * draft * c_d * strip_sum(3)

    def imbalance(r: float) -> float:
        u = MASS * X_G * r**2 / (M11 * k_u + X_U)
        tau_x = -M11 * k_u * u
        moment = Y_P * (2 * -T_MIN + tau_x)
        return moment - (n_r * r + 10 * n_r * r**2 + c_cf * r**2)

    expected = brentq(imbalance, 0.01, 2.0)
    assert expected == pytest.approx(0.291, abs=1e-3)  # 16.7 °/s, far below π/2 rad/s
    track = run_hull((0.0, 10.0), 40.0, k_u=k_u)
    assert track[-1, 5] == pytest.approx(expected, rel=1e-3)
    assert hull.spin_rate_limit(hull.OTTER) == pytest.approx(expected, rel=3e-3)  # u = 0


def test_the_allocation_keeps_every_propeller_inside_its_thrust_range() -> None:
    p = hull.OTTER
    tau_x, tau_n = ca.SX.sym("tau_x"), ca.SX.sym("tau_n")
    allocate = ca.Function("allocate", [tau_x, tau_n], [hull_control.allocate(p, tau_x, tau_n)])
    rng = np.random.default_rng(0)
    for x, n in rng.uniform([-400, -200], [400, 200], size=(500, 2)):
        thrusts = np.array(allocate(x, n)).ravel()
        assert thrusts.min() >= T_MIN - 1e-9 and thrusts.max() <= T_MAX + 1e-9
        if 2 * T_MIN <= x <= 2 * T_MAX:
            assert thrusts.sum() == pytest.approx(x)  # surge first
        feasible = abs(n) / (2 * Y_P) <= min(T_MAX - x / 2, x / 2 - T_MIN)
        if feasible:
            assert Y_P * (thrusts[1] - thrusts[0]) == pytest.approx(n)


# --- (c) no thrust in a uniform current ------------------------------------------------


def drift(initial: list[float], current: tuple[float, float], seconds: float) -> Any:
    """The hull with τ = 0 in a uniform current, integrated by scipy (tight tolerances)."""
    state, vc = ca.SX.sym("state", 6), ca.DM(current)
    rate = ca.Function(
        "rate", [state], [hull.state_derivative(hull.OTTER, state, ca.DM.zeros(3), vc)]
    )
    return solve_ivp(
        lambda t, x: np.array(rate(x)).ravel(),
        (0.0, seconds),
        initial,
        rtol=1e-10,
        atol=1e-12,
        dense_output=True,
    )


def test_without_thrust_the_surge_decays_in_closed_form_and_the_hull_drifts_with_the_current() -> (
    None
):
    """Pure surge: M_11 u̇_r = X_u u_r, u_r = u_0 e^{−t/T} with T = M_11/|X_u|, and
    p(t) = p_0 + V_c t + R(ψ_0)[u_0 T (1 − e^{−t/T}), 0]."""
    current, psi0, u0 = (0.3, -0.2), 0.3, 1.0
    sol = drift([1.0, 2.0, psi0, u0, 0.0, 0.0], current, 10.0)
    t = np.linspace(0, 10, 11)
    T = M11 / X_U  # 1.10 s
    x = sol.sol(t)
    np.testing.assert_allclose(x[3], u0 * np.exp(-t / T), atol=1e-8)
    along = u0 * T * (1 - np.exp(-t / T))
    np.testing.assert_allclose(x[0], 1.0 + current[0] * t + math.cos(psi0) * along, atol=1e-8)
    np.testing.assert_allclose(x[1], 2.0 + current[1] * t + math.sin(psi0) * along, atol=1e-8)
    np.testing.assert_allclose(x[[2, 4, 5]], [[psi0] * 11, [0] * 11, [0] * 11], atol=1e-12)


def test_without_thrust_the_relative_velocity_dies_and_the_hull_moves_with_the_current() -> None:
    """Surge, sway and yaw at once: ν_r → 0 (sway only by the quadratic cross-flow drag,
    so slowly, ≈ 1/t), and the hull moves with the current."""
    current = (-0.25, 0.35)
    sol = drift([0.0, 0.0, 1.0, 1.0, 0.4, 0.5], current, 300.0)
    end = sol.y[:, -1]
    assert np.abs(end[3:]).max() < 5e-3
    positions = sol.sol(np.array([280.0, 300.0]))
    np.testing.assert_allclose(np.diff(positions[:2], axis=1).ravel() / 20.0, current, atol=5e-3)


# --- (d) very high bandwidths approach Eq. 1 -------------------------------------------


def test_high_bandwidths_approach_the_kinematic_straight_line() -> None:
    """Eq. 1's straight line is x = u t. The hull lags it by u/(k_u + |X_u|/M_11) in the
    linear regime (k_u = 2: 0.17 m); at k_u = 20 the thrust limit sets the lag (≤ 0.06 m)."""
    u = 0.5
    t = DT * np.arange(21)
    slow, fast = run_hull((u, 0.0), 4.0, k_u=2.0), run_hull((u, 0.0), 4.0, k_u=20.0, k_r=20.0)
    assert u * t[-1] - slow[-1, 0] == pytest.approx(u / (2.0 + X_U / M11), rel=1e-3)
    lag = u * t - fast[:, 0]
    assert 0 < lag[-1] < 0.06 and np.all(np.abs(lag) < 0.06)
    np.testing.assert_allclose(fast[-1, 3], u, atol=1e-4)


def test_high_bandwidths_approach_the_kinematic_circle_but_for_the_sideslip() -> None:
    """Eq. 1's circle: x = (u/ω) sin ωt, y = (u/ω)(1 − cos ωt), ψ = ωt. The yaw rate
    follows within 2 % at k = 20 (the feedforward is a turn on the spot's damping, the
    proportional loop leaves the rest of the cross-flow moment); the hull slips sideways
    (v_r < 0 in a left turn, the centripetal force coming from the drift), which no
    bandwidth removes, so the position drifts off the circle slowly (≤ 0.15 m in 2 s)."""
    u, w = 0.5, 0.2
    fast = run_hull((u, w), 4.0, k_u=20.0, k_r=20.0)
    t = DT * np.arange(len(fast))
    circle = np.column_stack([u / w * np.sin(w * t), u / w * (1 - np.cos(w * t))])
    error = np.linalg.norm(fast[:, :2] - circle, axis=1)
    assert error[:11].max() < 0.15
    np.testing.assert_allclose(fast[5:, 5], w, rtol=0.02)
    assert abs(fast[-1, 2] - w * t[-1]) < 0.06
    assert -0.2 < fast[-1, 4] < -0.05


# --- (e) structure of the model --------------------------------------------------------


def test_mass_symmetric_positive_definite_coriolis_skew_damping_dissipative() -> None:
    p = hull.OTTER
    M = np.array(hull.mass_matrix(p))
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0
    nu = ca.SX.sym("nu", 3)
    C = ca.Function("C", [nu], [hull.coriolis_matrix(p, nu)])
    d = ca.Function("d", [nu], [hull.damping_force(p, nu)])
    rng = np.random.default_rng(5)
    for sample in rng.normal(scale=[1.0, 0.3, 0.4], size=(300, 3)):
        c = np.array(C(sample))
        np.testing.assert_allclose(c + c.T, 0.0, atol=1e-12)
        assert sample @ c @ sample == pytest.approx(0.0, abs=1e-9)
        assert sample @ np.array(d(sample)).ravel() > 0
    # the Munk moment the model leaves out: the yaw entry of C_A(ν)ν, (X_u̇ − Y_v̇) u v
    munk = ca.Function("munk", [nu], [hull.munk_moment(p, nu)])
    assert float(munk([1.0, 0.5, 0.0])) == pytest.approx((-5.5 + 82.5) * 0.5)


# --- (f) the closed loop ---------------------------------------------------------------


@pytest.mark.parametrize("solver", [None, "ipopt"])
def test_a_short_closed_loop_on_the_dynamic_plant_differs_from_the_kinematic_but_stays_sane(
    solver: str | None,
) -> None:
    kinematic = load_scenario("paper-square", duration=6.0)
    dynamic = load_scenario("paper-square", duration=6.0, **{"plant.model": "dynamic"})
    a = simulate(kinematic, solver=solver, seed=3)
    b = simulate(dynamic, solver=solver, seed=3)
    np.testing.assert_array_equal(a.states[0], b.states[0])
    np.testing.assert_array_equal(a.current_true[0], b.current_true[0])
    assert np.isfinite(b.states).all()
    assert np.abs(b.states[-1] - a.states[-1])[:, :2].max() > 0.5  # it is another plant
    speed = np.linalg.norm(np.diff(b.states[:, :, :2], axis=0), axis=2) / DT
    assert speed.max() < hull.max_speed(hull.OTTER) + 0.5  # through the water + current
    turn = np.abs(np.diff(np.unwrap(b.states[:, :, 2], axis=0), axis=0)) / DT
    assert turn.max() < 0.4  # thrust-limited (≈ 0.3 rad/s), where Eq. 1 turns at π/2
    assert np.abs(b.states[:, :, :2]).max() < 20.0
    assert b.summary()["min_distance"] > 1.0


def test_the_plant_keeps_the_hull_velocities_from_rest() -> None:
    scenario = load_scenario("paper-square", duration=1.0, **{"plant.model": "dynamic"})
    plant = Plant(scenario)
    plant.reset(np.random.default_rng(0), np.random.default_rng(1))
    np.testing.assert_array_equal(plant.nu, 0.0)
    inputs = np.tile([0.8, 0.0], (scenario.vehicles.count, 1))
    for k in range(20):
        plant.step(inputs, k)
    np.testing.assert_allclose(plant.nu[:, 0], 0.8, atol=1e-3)  # 4 s ≫ 0.34 s
    assert plant.eta.shape == (scenario.vehicles.count, 3)


# --- (g) bad input ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("assignment", "expected"),
    [
        ('plant.model="hull"', "plant.model: must be one of kinematic, dynamic (got 'hull')"),
        ("plant.surge_bandwidth=0", "plant.surge_bandwidth: must be in (0, 20] 1/s (got 0"),
        ("plant.yaw_bandwidth=25.0", "plant.yaw_bandwidth: must be in (0, 20] 1/s (got 25"),
        ("plant.thrust=3", "plant.thrust: unknown key"),
    ],
)
def test_bad_plant_tables_are_one_line_naming_the_field(
    assignment: str, expected: str, tmp_path: Any
) -> None:
    out = tmp_path / "out"
    line = assert_one_line_error(
        run_cli("run", "paper-square", "--set", assignment, "--out", str(out))
    )
    assert expected in line
    assert not out.exists()


# --- (h) the kinematic default leaves the scenario data as it was -----------------------


def test_the_kinematic_default_leaves_no_plant_key() -> None:
    default = load_scenario("paper-square")
    explicit = load_scenario("paper-square", **{"plant.model": "kinematic"})
    assert "plant" not in default.to_dict() and "communication" not in default.to_dict()
    assert explicit.to_dict() == default.to_dict()
    dynamic = load_scenario("paper-square", **{"plant.model": "dynamic"})
    assert dynamic.to_dict()["plant"] == {
        "model": "dynamic",
        "surge_bandwidth": 2.0,
        "yaw_bandwidth": 4.0,
    }


def test_the_hull_study_compares_both_plants_for_every_backend() -> None:
    study = read_study("hull")
    solvers, models = study.axes
    assert solvers.paths == ("solver.name",) and models.paths == ("plant.model",)
    assert {v for (v,) in solvers.values} == set(registry.names(registry.BACKENDS))
    assert models.values == (("kinematic",), ("dynamic",))
    assert study.runs == 30 and study.paired and study.report == "cells"
