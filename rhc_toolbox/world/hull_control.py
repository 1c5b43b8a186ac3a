"""The hull's low-level controller and the dynamic plant step it makes with the hull.

The RHC commands (u, ω), a surge speed through the water and a yaw rate (Eq. 1); on the
dynamic plant (``[plant] model = "dynamic"``) a low-level controller turns them into the
two propellers' thrusts for the 3-DOF hull of :mod:`rhc_toolbox.world.hull`:

    τ_X = d_u(u_c) + M_11 k_u (u_c − u_r),    τ_N = d_r(ω_c) + M_33 k_r (ω_c − r),

feedforward of the steady damping at the commanded values (d_u(u) = −X_u u, the surge
damping of a straight run; d_r(r) = the yaw damping of a turn on the spot, linear,
nonlinear and cross-flow, :func:`yaw_damping`) plus proportional feedback with the
bandwidths k_u = ``plant.surge_bandwidth`` and k_r = ``plant.yaw_bandwidth`` (1/s). In a
straight run in still water the feedforward is exact, so u_r → u_c with no offset and the
time constant 1/(k_u + |X_u|/M_11) (0.34 s at k_u = 2; the open hull's is M_11/|X_u|
= 1.10 s); the yaw rate settles within ≈ 1/(k_r + 1/T_yaw) (0.2 s at k_r = 4) while the
thrust allows. There is no sway control (the hull is underactuated): v_r is what the hull
does. The controller is continuous: it is evaluated in every RK4 stage with (u_c, ω_c)
held over the control step, an idealised low-level loop much faster than δt.

**Allocation** (surge first): τ_X is clipped to the propellers' range [2T_min, 2T_max],
both propellers give τ_X/2, and the differential thrust ±τ_N/(2y_p) is clipped to what
leaves each propeller inside [T_min, T_max]. Every propeller's thrust is thus saturated
to its range; a yaw demand beyond the thrust costs yaw rate, not surge speed.

**What the hull can do** (Otter, computed from this model): at full forward thrust it
runs straight at 2T_max/|X_u| = 3.09 m/s (= otter.py's U_max; the paper's u_max is
2 m/s). A turn on the spot is limited to ≈ 0.29 rad/s (16.7 °/s,
:func:`rhc_toolbox.world.hull.spin_rate_limit`): with zero net surge force each
propeller can give only the reverse limit |T_min| = 66.7 N, 52.7 N m of moment against
the yaw damping 41.4 r + 475 r² N m. Commanding ω = π/2 rad/s (the paper's ω_max) at the
speeds u_c = 0.5, 1 and 2 m/s settles at r = 0.33, 0.28 and 0.17 rad/s, u_r = 0.47,
0.95 and 1.96 m/s, the hull slipping outward at v_r = −0.17, −0.28 and −0.35 m/s (a left
turn); at u_c ≥ 3.09 m/s both propellers are at full thrust and no yaw moment is left.
The kinematic model the controllers predict with turns at π/2 rad/s at once: they meet
model mismatch (lag, sway, a thrust-limited yaw rate) on this plant.

**Integration** (:func:`hull_step_function`): classical RK4 over δt in n = ⌈δt / 0.05 s⌉
equal sub-steps (4 at δt = 0.2 s), the current sampled at every stage's position and time.
The fastest closed-loop rate is k_r + 1/T_yaw plus the nonlinear yaw damping's
2|N_|r|r| |r| / M_33 = 20|r| (1/s) and the cross-flow drag's: the Jacobian's eigenvalues
reach −28.5 1/s at the largest gains (20) and the thrust-limited yaw rate 0.3 rad/s, so
|λ|h ≤ 1.43 with h ≤ 0.05 s, inside RK4's real-axis stability limit 2.78; the hull's own
time constants (1.1 s surge, 1 s yaw) are 20 sub-steps long, and at the default gains the
fastest closed-loop time constant (≈ 0.2 s) is 4 sub-steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from rhc_toolbox.world import hull, model
from rhc_toolbox.world.hull import HullParameters

Expr = Any  # casadi.SX | casadi.MX

MAX_SUBSTEP = 0.05
"""The longest RK4 sub-step of the dynamic plant (s; module docstring)."""


def surge_damping(p: HullParameters, u: Expr) -> Expr:
    """d_u(u) = −X_u u: the surge force that holds speed u in a straight run (N)."""
    return -p.X_u * u


def yaw_damping(p: HullParameters, r: Expr) -> Expr:
    """d_r(r): the yaw moment that holds yaw rate r on the spot (u_r = v_r = 0; N m),
    the yaw entry of D(ν_r)ν_r at ν_r = [0, 0, r]."""
    return hull.damping_force(p, ca.vertcat(0, 0, r))[2]


def allocate(p: HullParameters, tau_x: Expr, tau_n: Expr) -> Expr:
    """Thrusts [T_p, T_s] (N) for the demands τ_X, τ_N, surge first (module docstring)."""
    lo, hi = p.thrust_min, p.thrust_max
    common = ca.fmin(ca.fmax(tau_x / 2, lo), hi)
    room = ca.fmin(hi - common, common - lo)
    differential = ca.fmin(ca.fmax(tau_n / (2 * p.propeller_y), -room), room)
    return ca.vertcat(common - differential, common + differential)


def thrust(
    p: HullParameters, nu_r: Expr, command: Expr, surge_bandwidth: float, yaw_bandwidth: float
) -> Expr:
    """The low-level controller: thrusts [T_p, T_s] (N) that make u_r and r follow
    ``command`` = [u_c, ω_c] (module docstring)."""
    m11, _, _, m33 = p.mass_matrix_entries
    u_c, omega_c = command[0], command[1]
    tau_x = surge_damping(p, u_c) + m11 * surge_bandwidth * (u_c - nu_r[0])
    tau_n = yaw_damping(p, omega_c) + m33 * yaw_bandwidth * (omega_c - nu_r[2])
    return allocate(p, tau_x, tau_n)


def closed_loop_rate(
    p: HullParameters,
    state: Expr,
    command: Expr,
    current: Expr,
    surge_bandwidth: float,
    yaw_bandwidth: float,
) -> Expr:
    """[η̇; ν̇_r] (6 × 1) of the hull under the low-level controller."""
    forces = hull.propeller_forces(
        p, thrust(p, state[3:6], command, surge_bandwidth, yaw_bandwidth)
    )
    return hull.state_derivative(p, state, forces, current)


def substeps(dt: float) -> int:
    """Number of equal RK4 sub-steps over ``dt``: ⌈dt / MAX_SUBSTEP⌉ (at least 1)."""
    return max(1, math.ceil(dt / MAX_SUBSTEP - 1e-9))


def hull_step_function(
    dt: float,
    n_vehicles: int,
    field: Callable[[Expr, Expr, Expr], Expr],
    n_params: int,
    surge_bandwidth: float,
    yaw_bandwidth: float,
    p: HullParameters = hull.OTTER,
) -> ca.Function:
    """The dynamic plant step for ``n_vehicles`` at once.

    Parameters
    ----------
    dt
        Control step δt (s), integrated in :func:`substeps` RK4 sub-steps.
    n_vehicles
        Number of vehicles N the Function is mapped over.
    field
        V_c(xy, t, θ) as a CasADi expression (a :class:`~rhc_toolbox.world.currents.CurrentField`'s
        ``expression``), sampled at every RK4 stage's position and time.
    n_params
        Length of θ (may be 0).
    surge_bandwidth, yaw_bandwidth
        The low-level controller's k_u and k_r (1/s).
    p
        The hull.

    Returns
    -------
    casadi.Function
        (state [η; ν_r] 6×N, commands [u, ω] 2×N, θ n_params×N, t 1×N) → state⁺ 6×N,
        the commands held over the step.
    """
    state = ca.SX.sym("state", 6)
    command = ca.SX.sym("command", 2)
    theta = ca.SX.sym("theta", n_params)
    t = ca.SX.sym("t")
    n = substeps(dt)
    h = dt / n

    def rate(x: Expr, time: Expr) -> Expr:
        current = field(x[:2], time, theta)
        return closed_loop_rate(p, x, command, current, surge_bandwidth, yaw_bandwidth)

    x = state
    for i in range(n):
        x = model.rk4(rate, x, t + i * h, h)
    step = ca.Function("hull_plant_step", [state, command, theta, t], [x])
    return step.map(n_vehicles)


@dataclass(frozen=True)
class SteadyTurn:
    """Where the hull settles under a held command (still water).

    Attributes
    ----------
    u_command, omega_command
        The held command [u_c, ω_c] (m/s, rad/s).
    u, v, r
        The settled surge and sway speeds through the water (m/s) and yaw rate (rad/s).
    settled
        The largest change of u, v, r over the last second (their units): how far from
        steady the hull still was.
    """

    u_command: float
    omega_command: float
    u: float
    v: float
    r: float
    settled: float


def _still_water(xy: Expr, time: Expr, theta: Expr) -> Expr:
    return ca.vertcat(0 * xy[0], 0 * xy[1])


def steady_turn(
    u_command: float,
    omega_command: float,
    p: HullParameters = hull.OTTER,
    surge_bandwidth: float = 2.0,
    yaw_bandwidth: float = 4.0,
    seconds: float = 60.0,
    dt: float = 0.2,
) -> SteadyTurn:
    """The hull under the low-level controller with [u_c, ω_c] held for ``seconds`` from
    rest in still water (the dynamic plant's own step, :func:`hull_step_function`):
    the yaw rate it can turn at that commanded speed, which the surge-first allocation
    limits (module docstring). The defaults are ``[plant]``'s bandwidths."""
    step = hull_step_function(dt, 1, _still_water, 0, surge_bandwidth, yaw_bandwidth, p)
    steps = max(1, round(seconds / dt))
    last = max(1, round(1.0 / dt))
    x = np.zeros(6)
    command = np.array([u_command, omega_command])
    theta = np.zeros((0, 1))
    tail = []
    for k in range(steps):
        x = np.asarray(step(x, command, theta, k * dt)).ravel()
        if k >= steps - last - 1:
            tail.append(x[3:6].copy())
    spread = np.ptp(np.array(tail), axis=0)
    return SteadyTurn(
        float(u_command), float(omega_command), float(x[3]), float(x[4]), float(x[5]),
        float(spread.max()),
    )  # fmt: skip


def turn_rate_envelope(
    speeds: Sequence[float] | npt.NDArray[np.float64],
    omega_command: float = math.pi / 2,
    p: HullParameters = hull.OTTER,
    surge_bandwidth: float = 2.0,
    yaw_bandwidth: float = 4.0,
) -> list[SteadyTurn]:
    """:func:`steady_turn` at each commanded speed with ``omega_command`` (default the
    paper's ω_max): the speed–turn-rate envelope of the hull under the surge-first
    allocation. Near u_c = 0 the yaw rate approaches
    :func:`~rhc_toolbox.world.hull.spin_rate_limit`; at u_c ≥
    :func:`~rhc_toolbox.world.hull.max_speed` both propellers run at full thrust and no
    yaw moment is left."""
    return [steady_turn(float(u), omega_command, p, surge_bandwidth, yaw_bandwidth) for u in speeds]
