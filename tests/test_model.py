"""Rotation and error identities, rollouts against closed forms (Eq. 1, 3, 5, 19)."""

from __future__ import annotations

import casadi as ca
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rhc_toolbox.world import model

angles = st.floats(-10.0, 10.0, allow_nan=False)


def _f(expr_builder, *args):  # evaluate an expression builder numerically
    syms = [ca.SX.sym(f"a{i}", np.size(a)) for i, a in enumerate(args)]
    fun = ca.Function("f", syms, [expr_builder(*syms)])
    return np.asarray(fun(*[np.atleast_1d(np.asarray(a, float)) for a in args]))


@given(angles, angles)
def test_rotation_is_orthogonal_and_composes(a: float, b: float) -> None:
    Ra = _f(model.rotation, a)
    Rb = _f(model.rotation, b)
    Rab = _f(model.rotation, a + b)
    np.testing.assert_allclose(Ra.T @ Ra, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(Ra @ Rb, Rab, atol=1e-10)
    assert np.isclose(np.linalg.det(Ra), 1.0)


@given(angles, st.floats(-5, 5), st.floats(-5, 5), angles)
def test_body_error_is_rotated_global_error(psi: float, dx: float, dy: float, psi_d: float) -> None:
    eta = np.array([1.0, -2.0, psi])
    eta_d = np.array([1.0 + dx, -2.0 + dy, psi_d])
    e = _f(model.body_error, eta, eta_d).ravel()
    R = _f(model.rotation, psi)
    np.testing.assert_allclose(e[:2], (R.T @ (eta_d - eta))[:2], atol=1e-10)
    assert np.isclose(np.hypot(e[0], e[1]), np.hypot(dx, dy))
    assert -np.pi < e[2] <= np.pi + 1e-12
    assert np.isclose(np.cos(e[2]), np.cos(psi_d - psi)) and np.isclose(
        np.sin(e[2]), np.sin(psi_d - psi)
    )


def test_heading_error_wraps() -> None:
    e = _f(model.body_error, np.zeros(3), np.array([0.0, 0.0, 1.5 * np.pi])).ravel()
    assert np.isclose(e[2], -0.5 * np.pi)
    assert np.isclose(_f(model.wrap_angle, np.pi).item(), np.pi)


def test_euler_straight_line_closed_form() -> None:
    dt, u, psi = 0.2, 1.3, 0.7
    current = np.array([0.1, -0.3])
    eta = np.array([2.0, 1.0, psi])
    for m in range(1, 11):
        eta = _f(
            lambda a, b, c: model.euler_step(a, b, c, dt), eta, np.array([u, 0.0]), current
        ).ravel()
        expected = np.array([2.0, 1.0]) + m * dt * (
            u * np.array([np.cos(psi), np.sin(psi)]) + current
        )
        np.testing.assert_allclose(eta[:2], expected, atol=1e-12)
        assert eta[2] == psi


def test_rk4_constant_turn_matches_arc() -> None:
    dt, u, w = 0.2, 1.0, 0.5
    step = model.plant_step_function(dt, 1)
    eta = np.zeros((3, 1))
    for _ in range(50):
        eta = np.asarray(step(eta, np.array([[u], [w]]), np.zeros((2, 1))))
    t = 50 * dt
    expected = [u / w * np.sin(w * t), u / w * (1 - np.cos(w * t)), w * t]
    np.testing.assert_allclose(eta.ravel(), expected, atol=1e-5)


def test_control_split_and_terminal_controller() -> None:
    psi, psi_e, u_d, w_d = 0.3, 0.2, 0.5, 0.05
    current = np.array([0.3, 0.2])
    along = current[0] * np.cos(psi) + current[1] * np.sin(psi)
    ue = _f(model.control_split, np.array([1.0, 0.1]), psi, psi_e, u_d, w_d, current).ravel()
    np.testing.assert_allclose(ue, [1.0 - u_d * np.cos(psi_e) + along, 0.1 - w_d])
    # Eq. 19 through Eq. 5: the error inputs of the terminal control are K_x x_e, K_ψ ψ_e
    K_x, K_psi = 0.2, 0.3
    eta, eta_d = np.array([0.0, 0.0, psi]), np.array([1.0, 0.5, psi + psi_e])
    uv = np.asarray(
        model.terminal_control_function(K_x, K_psi)(eta, eta_d, u_d, w_d, current)
    ).ravel()
    e = _f(model.body_error, eta, eta_d).ravel()
    back = _f(model.control_split, uv, psi, e[2], u_d, w_d, current).ravel()
    np.testing.assert_allclose(back, [K_x * e[0], K_psi * e[2]], atol=1e-12)


@settings(max_examples=25)
@given(st.floats(0, 2), st.floats(-1.5, 1.5))
def test_plant_step_maps_over_vehicles(u: float, w: float) -> None:
    step1 = model.plant_step_function(0.2, 1)
    step3 = model.plant_step_function(0.2, 3)
    eta = np.array([[0.0, 1.0, 2.0], [0.0, -1.0, 3.0], [0.1, 0.2, 0.3]])
    inputs = np.array([[u, u, 0.5], [w, 0.0, -w]])
    cur = np.array([[0.1, 0.0, 0.2], [0.0, 0.3, 0.1]])
    both = np.asarray(step3(eta, inputs, cur))
    for j in range(3):
        np.testing.assert_allclose(
            both[:, j], np.asarray(step1(eta[:, j], inputs[:, j], cur[:, j])).ravel()
        )
