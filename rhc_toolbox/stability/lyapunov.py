"""Checks of the Lyapunov decrease of Section 3.1: symbolic (Eq. 6, 8, 20) and empirical (Eq. 18).

Symbolic
    CasADi differentiates g = (γ/2)|η_e|² along the true kinematics (Eq. 1, through
    :func:`rhc_toolbox.world.model.kinematics` and :func:`rhc_toolbox.world.model.body_error`) with
    the desired point moving at (u_jd, ω_jd) along ψ_jd (Eq. 4) and the inputs of the
    terminal controller Eq. 19 (:func:`rhc_toolbox.world.model.terminal_control`), adds
    L = η_eᵀQη_e + u_eᵀRu_e with u_e from :func:`rhc_toolbox.world.model.control_split`, and
    compares the result with the closed forms printed in the paper at random points.

    Findings (all with the current estimate equal to the true current, as the paper
    assumes):

    - Eq. 6 as printed is right: η̇_e = [ω y_e − u_e, −ω x_e + u_jd sin ψ_e −
      V_c sin(ψ_c − ψ), −ω_e] with ω the vehicle's yaw rate.
    - Eq. 8, **last line, as printed is wrong**: it keeps −ω_j x_je inside the y_je
      bracket after dropping the +ω_j x_je y_je it cancels with (second line). The
      correct last line is −u_je x_je − ω_je ψ_je + y_je(u_jd sin ψ_je −
      V_jc sin(ψ_jc − ψ_j)); the printed one is off by −ω_j x_je y_je. Eq. 20 does not
      carry the error.
    - Eq. 20 as printed (both lines) agrees with the derivation, so Eq. 21 follows:
      on Ω (y_e = 0) ġ + L = −(γK_x − q_x − r_uK_x²)x_e² − (γK_ψ − q_ψ − r_ωK_ψ²)ψ_e².

Empirical
    Terminal states are sampled in Ω (Eq. 22: y_e = 0, x_e ≥ 0) with desired motion and
    currents drawn in the scenario's bands; the plant (RK4, zero-order hold, inputs of
    Eq. 19 clipped to Eq. 12b–c) is simulated over the horizon and the discrete
    decrease g(η_e^{m+1}) − g(η_e^m) + δt·L(η_e^m, u_e^m) ≤ 0 of Eq. 18 is checked at
    every step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import ControllerConfig, VehiclesConfig
from rhc_toolbox.world import model

FloatArray = npt.NDArray[np.float64]
Expr = Any

_VIOLATION_TOL = 1e-12


@dataclass(frozen=True)
class SymbolicCheck:
    """Derived (CasADi) versus printed closed forms at random points.

    Attributes
    ----------
    points
        Number of random points.
    eq6_max_error
        max |derived η̇_e − Eq. 6| (closed loop of Eq. 6 under Eq. 19).
    eq8_max_error
        max |derived V̇ − Eq. 8 last line as printed|; non-zero: the printed line is
        off by −ω x_e y_e (see the module docstring).
    eq8_corrected_max_error
        max |derived V̇ − Eq. 8 with that term removed|.
    eq20_max_error
        max |derived ġ + L − Eq. 20 as printed| (second line).
    eq20_max_relative_error
        The same divided by max(1, |ġ + L|).
    tolerance
        Agreement threshold on the relative error.
    """

    points: int
    eq6_max_error: float
    eq8_max_error: float
    eq8_corrected_max_error: float
    eq20_max_error: float
    eq20_max_relative_error: float
    tolerance: float

    @property
    def eq20_agrees(self) -> bool:
        """Eq. 20 as printed matches the derivation within ``tolerance``."""
        return self.eq20_max_relative_error <= self.tolerance


@dataclass(frozen=True)
class EmpiricalCheck:
    """How often the discrete Lyapunov decrease of Eq. 18 fails from Ω.

    Attributes
    ----------
    samples
        Terminal states sampled in Ω.
    steps
        Closed-loop steps simulated from each (the horizon M).
    x_max
        x_e was drawn uniformly in [0, x_max] (m); ψ_e in (−π, π].
    seed
        Seed of the sampling.
    first_step_rate
        Fraction of samples whose first step violates the decrease.
    any_step_rate
        Fraction of samples with a violation at any of the ``steps`` steps.
    step_rate
        Fraction of all sample-steps that violate.
    instant_rate
        Fraction of samples with ġ + L > 0 at the sampled state itself (continuous time,
        unclipped): zero exactly when Eq. 21 holds.
    clipped_rate
        Fraction of sample-steps whose Eq. 19 inputs were clipped to Eq. 12b–c.
    """

    samples: int
    steps: int
    x_max: float
    seed: int
    first_step_rate: float
    any_step_rate: float
    step_rate: float
    instant_rate: float
    clipped_rate: float


@dataclass(frozen=True)
class _Symbols:
    eta: Expr
    eta_d: Expr
    u_d: Expr
    omega_d: Expr
    speed: Expr
    direction: Expr
    gamma: Expr
    Q: Expr
    R: Expr
    K: Expr


def _current(speed: Expr, direction: Expr) -> Expr:
    """V_c = [V cos ψ_c, V sin ψ_c] (Eq. 1)."""
    return ca.vertcat(speed * ca.cos(direction), speed * ca.sin(direction))


def _desired_rate(eta_d: Expr, u_d: Expr, omega_d: Expr) -> Expr:
    """η̇_d: the desired point moves at u_jd along ψ_jd and turns at ω_jd (Eq. 4)."""
    return ca.vertcat(u_d * ca.cos(eta_d[2]), u_d * ca.sin(eta_d[2]), omega_d)


def closed_loop_derivatives() -> ca.Function:
    """ġ + L and its pieces along the closed loop of Eq. 1 under Eq. 19, derived by CasADi.

    Inputs: η (3), η_d (3), u_jd, ω_jd, V_c, ψ_c, γ, Q (3, the diagonal), R (2),
    K = [K_x, K_ψ]. Outputs: η_e (3), η̇_e (3), the vehicle's yaw rate ω, u_e (2),
    V̇ of Eq. 7 and ġ + L. Time derivatives are ∂/∂η·η̇ + ∂/∂η_d·η̇_d with η̇ from
    :func:`rhc_toolbox.world.model.kinematics` (the current estimate equal to the truth) and the
    desired point moving at u_jd along ψ_jd while turning at ω_jd.
    """
    s = _Symbols(
        eta=ca.SX.sym("eta", 3),
        eta_d=ca.SX.sym("eta_d", 3),
        u_d=ca.SX.sym("u_d"),
        omega_d=ca.SX.sym("omega_d"),
        speed=ca.SX.sym("V"),
        direction=ca.SX.sym("psi_c"),
        gamma=ca.SX.sym("gamma"),
        Q=ca.SX.sym("Q", 3),
        R=ca.SX.sym("R", 2),
        K=ca.SX.sym("K", 2),
    )
    current = _current(s.speed, s.direction)
    eta_e = model.body_error(s.eta, s.eta_d)
    inputs = model.terminal_control(eta_e, s.eta[2], s.u_d, s.omega_d, current, s.K[0], s.K[1])
    eta_dot = model.kinematics(s.eta, inputs, current)
    eta_d_dot = _desired_rate(s.eta_d, s.u_d, s.omega_d)

    def rate(expr: Expr) -> Expr:
        """Total time derivative along the closed loop: ∂/∂η·η̇ + ∂/∂η_d·η̇_d."""
        return ca.jtimes(expr, s.eta, eta_dot) + ca.jtimes(expr, s.eta_d, eta_d_dot)

    eta_e_dot = rate(eta_e)
    u_e = model.control_split(inputs, s.eta[2], eta_e[2], s.u_d, s.omega_d, current)
    v_dot = rate(0.5 * ca.dot(eta_e, eta_e))  # V of Eq. 7
    g_dot = rate(0.5 * s.gamma * ca.dot(eta_e, eta_e))  # g of Eq. 10
    running = ca.dot(s.Q * eta_e, eta_e) + ca.dot(s.R * u_e, u_e)
    args = [s.eta, s.eta_d, s.u_d, s.omega_d, s.speed, s.direction, s.gamma, s.Q, s.R, s.K]
    return ca.Function("derived", args, [eta_e, eta_e_dot, inputs[1], u_e, v_dot, g_dot + running])


def eq6_printed(
    eta_e: FloatArray,
    psi: FloatArray,
    omega: FloatArray,
    u_e: FloatArray,
    u_d: FloatArray,
    speed: FloatArray,
    direction: FloatArray,
) -> FloatArray:
    """Right-hand side of Eq. 6 as printed, (3, K)."""
    x, y = eta_e[0], eta_e[1]
    cross = u_d * np.sin(eta_e[2]) - speed * np.sin(direction - psi)
    return np.vstack([omega * y - u_e[0], -omega * x + cross, -u_e[1]])


def eq8_printed(
    eta_e: FloatArray,
    psi: FloatArray,
    omega: FloatArray,
    u_e: FloatArray,
    u_d: FloatArray,
    speed: FloatArray,
    direction: FloatArray,
) -> FloatArray:
    """Last line of Eq. 8 as printed: −u_e x − ω_e ψ_e + y(−ω x + u_d sin ψ_e − V sin(ψ_c − ψ))."""
    x, y, psi_e = eta_e
    bracket = -omega * x + u_d * np.sin(psi_e) - speed * np.sin(direction - psi)
    return np.asarray(-u_e[0] * x - u_e[1] * psi_e + y * bracket)


def eq20_printed(
    eta_e: FloatArray,
    psi: FloatArray,
    u_d: FloatArray,
    speed: FloatArray,
    direction: FloatArray,
    gamma: FloatArray,
    Q: FloatArray,
    R: FloatArray,
    K: FloatArray,
) -> FloatArray:
    """Second line of Eq. 20 as printed: the closed form of ġ + L under Eq. 19."""
    x, y, psi_e = eta_e
    a = gamma * K[0] - Q[0] - R[0] * K[0] ** 2
    b = gamma * K[1] - Q[2] - R[1] * K[1] ** 2
    cross = u_d * np.sin(psi_e) - speed * np.sin(direction - psi)
    return np.asarray(-a * x**2 - b * psi_e**2 + Q[1] * y**2 + gamma * y * cross)


def symbolic_check(points: int = 1000, seed: int = 0, tolerance: float = 1e-9) -> SymbolicCheck:
    """Compare the CasADi derivation with Eq. 6, 8 and 20 at ``points`` random points.

    The points cover poses, desired poses and motion, currents, γ, Q, R and gains far
    beyond the paper's values (poses in ±20 m, headings in ±π, u_jd in [0, 3] m/s,
    ω_jd in ±2 rad/s, V_c in [0, 1.5] m/s, γ in (0, 10], Q, R in [0, 2], gains in (0, 10]).
    """
    rng = np.random.default_rng(seed)
    n = points
    eta = np.vstack([rng.uniform(-20, 20, (2, n)), rng.uniform(-np.pi, np.pi, n)])
    # keep the heading error away from the ±π wrap, where ψ_e is not differentiable
    eta_d = np.vstack(
        [rng.uniform(-20, 20, (2, n)), eta[2] + rng.uniform(-0.99 * np.pi, 0.99 * np.pi, n)]
    )
    u_d = rng.uniform(0, 3, n)
    omega_d = rng.uniform(-2, 2, n)
    speed = rng.uniform(0, 1.5, n)
    direction = rng.uniform(-np.pi, np.pi, n)
    gamma = rng.uniform(1e-3, 10, n)
    Q = rng.uniform(0, 2, (3, n))
    R = rng.uniform(0, 2, (2, n))
    K = rng.uniform(1e-3, 10, (2, n))
    out = closed_loop_derivatives().map(n)(
        eta, eta_d, u_d, omega_d, speed, direction, gamma, Q, R, K
    )
    eta_e, eta_e_dot, omega, u_e, v_dot, total = (np.asarray(o, dtype=float) for o in out)
    v_dot, total, omega = v_dot.ravel(), total.ravel(), omega.ravel()
    psi = eta[2]
    e6 = eq6_printed(eta_e, psi, omega, u_e, u_d, speed, direction)
    e8 = eq8_printed(eta_e, psi, omega, u_e, u_d, speed, direction)
    e8_fixed = e8 + omega * eta_e[0] * eta_e[1]
    e20 = eq20_printed(eta_e, psi, u_d, speed, direction, gamma, Q, R, K)
    err20 = np.abs(total - e20)
    return SymbolicCheck(
        points=n,
        eq6_max_error=float(np.max(np.abs(eta_e_dot - e6))),
        eq8_max_error=float(np.max(np.abs(v_dot - e8))),
        eq8_corrected_max_error=float(np.max(np.abs(v_dot - e8_fixed))),
        eq20_max_error=float(np.max(err20)),
        eq20_max_relative_error=float(np.max(err20 / np.maximum(1.0, np.abs(total)))),
        tolerance=tolerance,
    )


@dataclass(frozen=True)
class SamplingBands:
    """Where the empirical check draws desired motion and currents.

    Attributes
    ----------
    u_d
        (low, high) of u_jd (m/s): the steady range of the run.
    omega_d
        sup |ω_jd| (rad/s): ω_jd is drawn in ±omega_d.
    current_speed
        (low, high) of V_c (m/s): the scenario's band.
    current_direction
        (low, high) of ψ_c (rad): the scenario's band.
    """

    u_d: tuple[float, float]
    omega_d: float
    current_speed: tuple[float, float]
    current_direction: tuple[float, float]


def _closed_loop_step(controller: ControllerConfig, vehicles: VehiclesConfig) -> ca.Function:
    """One δt of the plant under the clipped Eq. 19 controller, with the Eq. 18 decrease.

    (η, η_d, u_d, ω_d, V_c) → (η⁺, η_d⁺, g(η_e⁺) − g(η_e) + δt·L(η_e, u_e), clipped).
    """
    eta = ca.SX.sym("eta", 3)
    eta_d = ca.SX.sym("eta_d", 3)
    u_d = ca.SX.sym("u_d")
    omega_d = ca.SX.sym("omega_d")
    current = ca.SX.sym("current", 2)
    dt, gamma = controller.dt, controller.gamma
    eta_e = model.body_error(eta, eta_d)
    raw = model.terminal_control(
        eta_e, eta[2], u_d, omega_d, current, controller.K_x, controller.K_psi
    )
    inputs = ca.vertcat(
        ca.fmin(ca.fmax(raw[0], vehicles.u_min), vehicles.u_max),
        ca.fmin(ca.fmax(raw[1], -vehicles.omega_max), vehicles.omega_max),
    )
    clipped = ca.fabs(raw[0] - inputs[0]) + ca.fabs(raw[1] - inputs[1]) > 0
    u_e = model.control_split(inputs, eta[2], eta_e[2], u_d, omega_d, current)
    Q = ca.DM(controller.Q)
    R = ca.DM(controller.R)
    running = ca.dot(Q * eta_e, eta_e) + ca.dot(R * u_e, u_e)
    eta_next = model.rk4_step(eta, inputs, current, dt)
    eta_d_next = model.rk4_step(eta_d, ca.vertcat(u_d, omega_d), ca.DM.zeros(2), dt)
    eta_e_next = model.body_error(eta_next, eta_d_next)
    decrease = 0.5 * gamma * (ca.dot(eta_e_next, eta_e_next) - ca.dot(eta_e, eta_e))
    decrease = decrease + dt * running
    return ca.Function(
        "closed_loop_step",
        [eta, eta_d, u_d, omega_d, current],
        [eta_next, eta_d_next, decrease, clipped],
    )


def empirical_check(
    controller: ControllerConfig,
    vehicles: VehiclesConfig,
    bands: SamplingBands,
    samples: int = 2000,
    seed: int = 0,
    x_max: float = 5.0,
) -> EmpiricalCheck:
    """Sample terminal states in Ω, run the Eq. 19 controller, count Eq. 18 violations.

    Parameters
    ----------
    controller
        δt, horizon M (steps simulated), γ, Q, R, K_x, K_ψ.
    vehicles
        The input bounds of Eq. 12b–c (u_min, u_max, ω_max).
    bands
        Ranges of the desired motion and the current.
    samples
        Number of terminal states drawn in Ω (Eq. 22): x_e ~ U[0, x_max], y_e = 0,
        ψ_e ~ U(−π, π], vehicle heading ~ U(−π, π].
    seed
        Seed of the sampling.
    x_max
        Largest x_e drawn (m).
    """
    rng = np.random.default_rng(seed)
    n = samples
    psi = rng.uniform(-np.pi, np.pi, n)
    x_e = rng.uniform(0.0, x_max, n)
    psi_e = rng.uniform(-np.pi, np.pi, n)
    eta = np.vstack([np.zeros((2, n)), psi])
    eta_d = np.vstack([x_e * np.cos(psi), x_e * np.sin(psi), psi + psi_e])  # y_e = 0
    u_d = rng.uniform(*bands.u_d, n)
    omega_d = rng.uniform(-bands.omega_d, bands.omega_d, n)
    speed = rng.uniform(*bands.current_speed, n)
    direction = rng.uniform(*bands.current_direction, n)
    current = np.vstack([speed * np.cos(direction), speed * np.sin(direction)])

    derived = closed_loop_derivatives().map(n)
    instant = np.asarray(
        derived(
            eta,
            eta_d,
            u_d,
            omega_d,
            speed,
            direction,
            controller.gamma,
            ca.DM(controller.Q),
            ca.DM(controller.R),
            ca.DM([controller.K_x, controller.K_psi]),
        )[5],
        dtype=float,
    ).ravel()
    step = _closed_loop_step(controller, vehicles).map(n)
    steps = controller.horizon
    violated = np.zeros((steps, n), dtype=bool)
    clipped = np.zeros((steps, n), dtype=bool)
    for m in range(steps):
        eta_next, eta_d_next, decrease, clip = step(eta, eta_d, u_d, omega_d, current)
        violated[m] = np.asarray(decrease, dtype=float).ravel() > _VIOLATION_TOL
        clipped[m] = np.asarray(clip, dtype=float).ravel() > 0.5
        eta, eta_d = np.asarray(eta_next, dtype=float), np.asarray(eta_d_next, dtype=float)
    return EmpiricalCheck(
        samples=n,
        steps=steps,
        x_max=x_max,
        seed=seed,
        first_step_rate=float(violated[0].mean()),
        any_step_rate=float(violated.any(axis=0).mean()),
        step_rate=float(violated.mean()),
        instant_rate=float((instant > _VIOLATION_TOL).mean()),
        clipped_rate=float(clipped.mean()),
    )
