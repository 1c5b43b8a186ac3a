"""USV kinematics, body-frame error and control split as CasADi expressions.

There is one model: the functions below build CasADi expressions (they accept ``SX``
or ``MX``), and numerical evaluation goes through :class:`casadi.Function` objects made
from the same expressions (:func:`plant_step_function`, :func:`field_step_function`,
:func:`error_function`, :func:`terminal_control_function`). Conventions are pinned in DESIGN.md §3.

Pose η = [x, y, ψ]; inputs [u, ω] (surge speed relative to water, yaw rate); the
current V_c = [V_x, V_y] in the global frame; sway relative velocity is zero (Eq. 6).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import casadi as ca

Expr = Any  # casadi.SX | casadi.MX | casadi.DM


def rotation(psi: Expr) -> Expr:
    """Body-to-global rotation R(ψ) (3 × 3) of Eq. 1."""
    c, s = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(c, -s, 0),
        ca.horzcat(s, c, 0),
        ca.horzcat(0, 0, 1),
    )


def wrap_angle(angle: Expr) -> Expr:
    """Wrap an angle to (−π, π]: a − 2π⌈(a − π)/2π⌉ (no trigonometry, cheap in C)."""
    return angle - 2 * ca.pi * ca.ceil((angle - ca.pi) / (2 * ca.pi))


def kinematics(eta: Expr, inputs: Expr, current: Expr) -> Expr:
    """η̇ = R(ψ)[u, 0, ω]ᵀ + [V_x, V_y, 0]ᵀ (Eq. 1 with zero relative sway).

    Parameters
    ----------
    eta
        Pose [x, y, ψ] (3 × 1).
    inputs
        [u, ω] (2 × 1): surge speed relative to the water and yaw rate.
    current
        Current velocity [V_x, V_y] (2 × 1) in the global frame.
    """
    psi = eta[2]
    return ca.vertcat(
        inputs[0] * ca.cos(psi) + current[0],
        inputs[0] * ca.sin(psi) + current[1],
        inputs[1],
    )


def euler_step(eta: Expr, inputs: Expr, current: Expr, dt: float) -> Expr:
    """Forward-Euler step of Eq. 1: the prediction model (DESIGN.md §3)."""
    return eta + dt * kinematics(eta, inputs, current)


def rk4_step(eta: Expr, inputs: Expr, current: Expr, dt: float) -> Expr:
    """Classical RK4 step of Eq. 1 with zero-order hold on the inputs and a current
    held over the step: :func:`rk4_field_step` with the constant field ``current``."""
    return rk4_field_step(eta, inputs, lambda xy, t: current, 0.0, dt)


FieldExpr = Callable[[Expr, Expr], Expr]
"""A current field as CasADi: (position [x, y] 2 × 1, time t) → V_c [V_x, V_y] 2 × 1."""


def rk4(rate: Callable[[Expr, Expr], Expr], x: Expr, t: Expr, dt: float) -> Expr:
    """One classical RK4 step of ẋ = rate(x, t) from time ``t`` over ``dt``: stages at
    t, t + δt/2, t + δt/2, t + δt."""
    k1 = rate(x, t)
    k2 = rate(x + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = rate(x + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = rate(x + dt * k3, t + dt)
    return x + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_field_step(eta: Expr, inputs: Expr, field: FieldExpr, t: Expr, dt: float) -> Expr:
    """Classical RK4 step of Eq. 1 from time ``t``, the current sampled in every stage.

    The stages see V_c(x, y, t) at their own positions and times t, t + δt/2, t + δt/2,
    t + δt; the inputs are held (zero-order hold). This is the plant (DESIGN.md §3).
    """
    return rk4(lambda x, time: kinematics(x, inputs, field(x[:2], time)), eta, t, dt)


def body_error(eta: Expr, eta_d: Expr) -> Expr:
    """η_e = R(ψ)ᵀ(η_d − η) of Eq. 3, heading error wrapped to (−π, π]."""
    psi = eta[2]
    dx = eta_d[0] - eta[0]
    dy = eta_d[1] - eta[1]
    c, s = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(c * dx + s * dy, -s * dx + c * dy, wrap_angle(eta_d[2] - psi))


def current_along_heading(psi: Expr, current: Expr) -> Expr:
    """V̂_c cos(ψ̂_c − ψ) = V_x cos ψ + V_y sin ψ: current component along the surge axis."""
    return current[0] * ca.cos(psi) + current[1] * ca.sin(psi)


def control_split(
    inputs: Expr, psi: Expr, psi_e: Expr, u_d: Expr, omega_d: Expr, current: Expr
) -> Expr:
    """Error inputs of Eq. 5 from absolute inputs (DESIGN.md §3).

    u_e = u − u_d cos ψ_e + V̂_c cos(ψ̂_c − ψ),  ω_e = ω − ω_d.
    """
    return ca.vertcat(
        inputs[0] - u_d * ca.cos(psi_e) + current_along_heading(psi, current),
        inputs[1] - omega_d,
    )


def terminal_control(
    eta_e: Expr, psi: Expr, u_d: Expr, omega_d: Expr, current: Expr, K_x: float, K_psi: float
) -> Expr:
    """Absolute inputs of the terminal controller Eq. 19 through Eq. 5.

    u_e = K_x x_e and ω_e = K_ψ ψ_e, hence
    u = K_x x_e + u_d cos ψ_e − V̂_c cos(ψ̂_c − ψ) and ω = K_ψ ψ_e + ω_d (unclipped).
    """
    return ca.vertcat(
        K_x * eta_e[0] + u_d * ca.cos(eta_e[2]) - current_along_heading(psi, current),
        K_psi * eta_e[2] + omega_d,
    )


@functools.cache
def plant_step_function(dt: float, n_vehicles: int) -> ca.Function:
    """RK4 plant step for ``n_vehicles`` at once: (η 3×N, inputs 2×N, current 2×N) → η⁺."""
    eta = ca.SX.sym("eta", 3)
    inputs = ca.SX.sym("inputs", 2)
    current = ca.SX.sym("current", 2)
    step = ca.Function("plant_step", [eta, inputs, current], [rk4_step(eta, inputs, current, dt)])
    return step.map(n_vehicles)


def field_step_function(
    dt: float, n_vehicles: int, field: Callable[[Expr, Expr, Expr], Expr], n_params: int
) -> ca.Function:
    """RK4 plant step through a current field for ``n_vehicles`` at once.

    Parameters
    ----------
    dt
        Step δt (s).
    n_vehicles
        Number of vehicles N the Function is mapped over.
    field
        V_c(xy, t, θ) as a CasADi expression; θ (``n_params`` × 1) are one vehicle's
        field parameters (its own current for the uniform Gauss–Markov field).
    n_params
        Length of θ (may be 0).

    Returns
    -------
    casadi.Function
        (η 3×N, inputs 2×N, θ n_params×N, t 1×N) → η⁺ 3×N, :func:`rk4_field_step`.
    """
    eta = ca.SX.sym("eta", 3)
    inputs = ca.SX.sym("inputs", 2)
    theta = ca.SX.sym("theta", n_params)
    t = ca.SX.sym("t")
    step = rk4_field_step(eta, inputs, lambda xy, time: field(xy, time, theta), t, dt)
    return ca.Function("field_plant_step", [eta, inputs, theta, t], [step]).map(n_vehicles)


@functools.cache
def error_function(n_points: int) -> ca.Function:
    """Eq. 3 mapped over ``n_points`` poses: (η 3×K, η_d 3×K) → η_e 3×K."""
    eta = ca.SX.sym("eta", 3)
    eta_d = ca.SX.sym("eta_d", 3)
    err = ca.Function("body_error", [eta, eta_d], [body_error(eta, eta_d)])
    return err.map(n_points)


@functools.cache
def terminal_control_function(K_x: float, K_psi: float) -> ca.Function:
    """Eq. 19 as a Function: (η, η_d, u_d, ω_d, current) → [u, ω] (unclipped)."""
    eta = ca.SX.sym("eta", 3)
    eta_d = ca.SX.sym("eta_d", 3)
    u_d = ca.SX.sym("u_d")
    omega_d = ca.SX.sym("omega_d")
    current = ca.SX.sym("current", 2)
    eta_e = body_error(eta, eta_d)
    out = terminal_control(eta_e, eta[2], u_d, omega_d, current, K_x, K_psi)
    return ca.Function("terminal_control", [eta, eta_d, u_d, omega_d, current], [out])
