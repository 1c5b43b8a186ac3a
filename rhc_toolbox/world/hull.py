"""A 3-DOF surface-vessel model: the 2 m Otter USV in surge, sway and yaw (CasADi).

The dynamic plant (``[plant] model = "dynamic"``) moves every vehicle by this model
instead of the kinematics of Eq. 1; the controllers still predict with Eq. 1. The model
is Fossen's manoeuvring model in its relative-velocity form (Fossen 2021, §10.3):

    M ν̇_r + C_RB(ν_r) ν_r + C_A(ν_r) ν_r + D(ν_r) ν_r = τ,
    η̇ = R(ψ) ν_r + [V_c; 0],

with η = [x, y, ψ] the pose, ν_r = [u_r, v_r, r] the body velocity *relative to the
water* (surge, sway, yaw rate), V_c = [V_x, V_y] the current in the global frame and τ
= [τ_X, τ_Y, τ_N] the propellers' force and moment. The form is exact for an
irrotational current that is constant in the global frame (Fossen 2021, §10.3:
M_RB ν̇ + C_RB(ν)ν = M_RB ν̇_r + C_RB(ν_r)ν_r when C_RB is written independent of the
linear velocities, as below); in a spatially varying field (double gyre, vortex, grid)
the field's gradient is neglected: the current enters only through ν_r and the pose
kinematics, sampled at the vehicle's position in every RK4 stage. Sway is kept: v_r is a
state (the hull slips sideways in a turn and under a cross current), not forced to zero
as in Eq. 6.

**Frame.** The toolbox's frames are z-up (x forward, y to port, ψ and r counter-
clockwise, R(ψ) of :func:`rhc_toolbox.world.model.rotation`); Fossen's are z-down
(y to starboard). The 3-DOF equations of a hull symmetric about its centre plane
(y_g = 0) are the same in both; only the propellers' moment changes sign with the
y axis: τ_N = y_p (T_s − T_p) here (the starboard propeller pushing harder turns the
hull to port, r > 0).

**Source.** T. I. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*,
2nd ed., Wiley 2021, and its companion code, the Python Vehicle Simulator
(github.com/cybergalactic/PythonVehicleSimulator, ``vehicles/otter.py`` and
``lib/gnc.py``), the Maritime Robotics Otter USV. The 3-DOF model is otter.py's 6-DOF
model restricted to the surge, sway and yaw rows and columns (heave, roll and pitch,
their restoring forces and the payload moments are left out); every value below is
otter.py's or follows from its data the way otter.py computes it:

- m = 80 kg: hull 55 kg + payload 25 kg.
- x_g = 0.1375 m: the hull's CG at x = 0.2 m, the payload at x = 0 (otter.py's payload
  position [0, 0, −0.35] m; later versions put it at x = 0.05 m, x_g = 0.153 m).
- I_z = 16.30 kg m²: the yaw entry of H(r_g)ᵀ M_RB,CG H(r_g), I_g,zz + m x_g², with
  I_g,zz = 55 (0.25 L)² + 55 x_g² = 14.79 kg m² (radius of gyration R_66 = 0.25 L,
  shifted to the origin as otter.py does).
- L = 2.0 m: the length (the beam B = 1.08 m enters only the roll inertia, not used).
- X_u̇ = −0.1 × 55 kg, Y_v̇ = −1.5 × 55 kg, N_ṙ = −1.7 I_g,zz = −25.14 kg m²: added mass
  ("best practice", of the hull mass 55 kg); M_11 = 85.5 kg, M_22 = 162.5 kg,
  M_23 = m x_g = 11 kg m, M_33 = 41.45 kg m².
- X_u = −24.4 g / U_max = −77.55 N s/m: linear surge damping, the bollard thrust 24.4 g N
  balancing it at U_max = 6 knots = 3.086 m/s.
- Y_v = 0: no linear sway damping (otter.py; later versions use −M_22 / T_sway, T_sway
  = 1 s); sway is damped by the cross-flow drag.
- N_r = −M_33 / T_yaw = −41.45 N m s with T_yaw = 1 s: linear yaw damping.
- N_|r|r = 10 N_r: nonlinear yaw damping, the moment N_|r|r |r| r (otter.py's
  ``- 10 * D[5,5] * abs(r) * r`` with D[5,5] = −N_r: it opposes the rotation).
- Cross-flow drag by strip theory (gnc.py's ``crossFlowDrag``, as otter.py calls it):
  one pontoon's beam B_p = 0.25 m and draft T = ∇/(2 C_b B_p L) = 0.195 m (∇ = 80/1025 m³,
  C_b = 0.4), Hoerner's 2-D coefficient C_D = 1.004 at B_p/(2T) = 0.641 (gnc.py's
  ``Hoerner`` curve, linear between its points 0.5585 → 1.0836 and 0.6464 → 0.9986),
  ρ = 1026 kg/m³ as gnc.py has it, 21 points x = −L/2 … L/2, 0.1 m apart, each weighted
  L/20 (gnc.py's sum).
- The Munk moment, the yaw entry (X_u̇ − Y_v̇) u_r v_r of C_A(ν_r) ν_r, is left out, as
  otter.py does ("if nonzero, must be balanced by adding nonlinear damping"; later
  versions keep it).
- Two propellers at y = ±y_p, y_p = 0.395 m (the pontoons' centrelines), each with the
  thrust saturated to [T_min, T_max] = [−13.6 g/2, 24.4 g/2] = [−66.7, 119.7] N (the
  bollard thrusts in reverse and forward).

The first-order propeller lag of otter.py (T_n = 0.1 s in its later versions) is not
modelled: the thrust follows the low-level controller's demand at once
(:mod:`rhc_toolbox.world.hull_control`).

The mass matrix is M = M_RB + M_A (3 × 3, symmetric positive definite); C(ν_r) = C_RB(ν_r)
+ C_A(ν_r) is skew-symmetric (ν_rᵀ C ν_r = 0) before the Munk moment is removed; D(ν_r)ν_r
is dissipative (ν_rᵀ D(ν_r) ν_r > 0 for ν_r ≠ 0: the linear terms, |r|r³ and the strip sum
of |v_r + x r|³). Functions build CasADi expressions (SX or MX); numbers go through
:class:`casadi.Function` objects made from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca

from rhc_toolbox.world import model

Expr = Any  # casadi.SX | casadi.MX | casadi.DM

GRAVITY = 9.81
"""g (m/s²), as in otter.py."""


@dataclass(frozen=True)
class HullParameters:
    """The parameters of the 3-DOF hull (see the module docstring for their sources).

    Attributes
    ----------
    mass
        m (kg), hull and payload.
    x_g
        Longitudinal position of the centre of gravity from the body origin (m).
    inertia_z
        Rigid-body yaw inertia about the body origin (kg m²).
    X_udot, Y_vdot, N_rdot
        Added mass and inertia (kg, kg, kg m²; negative by convention).
    X_u, Y_v, N_r
        Linear damping derivatives (N s/m, N s/m, N m s; ≤ 0).
    N_rr
        Nonlinear yaw damping N_|r|r (N m s²; ≤ 0): the moment N_|r|r |r| r.
    length
        Hull length L (m), the span of the cross-flow strips.
    draft
        Draft T (m) of the cross-flow strips.
    drag_coefficient
        Hoerner's 2-D cross-flow drag coefficient C_D.
    water_density
        ρ (kg/m³) of the cross-flow drag.
    strips
        Number of strip intervals n (the sum has n + 1 points, each weighted L/n).
    propeller_y
        y_p (m): the propellers sit at y = ±y_p.
    thrust_max, thrust_min
        One propeller's thrust range (N).
    """

    mass: float
    x_g: float
    inertia_z: float
    X_udot: float
    Y_vdot: float
    N_rdot: float
    X_u: float
    Y_v: float
    N_r: float
    N_rr: float
    length: float
    draft: float
    drag_coefficient: float
    water_density: float
    strips: int
    propeller_y: float
    thrust_max: float
    thrust_min: float

    @property
    def mass_matrix_entries(self) -> tuple[float, float, float, float]:
        """(M_11, M_22, M_23 = M_32, M_33) of :func:`mass_matrix`."""
        m = self.mass
        return (m - self.X_udot, m - self.Y_vdot, m * self.x_g, self.inertia_z - self.N_rdot)


def otter_parameters() -> HullParameters:
    """The Otter USV's 3-DOF parameters, computed from otter.py's data as otter.py does
    (module docstring)."""
    g = GRAVITY
    hull, payload = 55.0, 25.0
    mass = hull + payload
    x_g = (hull * 0.2 + payload * 0.0) / mass  # CG of the hull at x = 0.2 m, payload at 0
    length = 2.0
    # I_g,zz: the hull's R_66 = 0.25 L about the CG, shifted to the origin with the
    # combined x_g (the payload lies on the z axis), then M_RB's yaw entry adds m x_g².
    inertia_g = hull * (0.25 * length) ** 2 + hull * x_g**2
    inertia_z = inertia_g + mass * x_g**2
    u_max = 6 * 0.5144  # 6 knots (m/s)
    m_33 = inertia_z + 1.7 * inertia_g  # I_z − N_ṙ with N_ṙ = −1.7 I_g,zz
    t_yaw = 1.0
    pontoon_beam, block_coefficient, density = 0.25, 0.4, 1025.0
    draft = (mass / density) / (2 * block_coefficient * pontoon_beam * length)
    n_r = -m_33 / t_yaw
    return HullParameters(
        mass=mass,
        x_g=x_g,
        inertia_z=inertia_z,
        X_udot=-0.1 * hull,
        Y_vdot=-1.5 * hull,
        N_rdot=-1.7 * inertia_g,
        X_u=-24.4 * g / u_max,
        Y_v=0.0,
        N_r=n_r,
        N_rr=10.0 * n_r,
        length=length,
        draft=draft,
        drag_coefficient=_hoerner(pontoon_beam / (2 * draft)),
        water_density=1026.0,
        strips=20,
        propeller_y=0.395,
        thrust_max=0.5 * 24.4 * g,
        thrust_min=-0.5 * 13.6 * g,
    )


def _hoerner(ratio: float) -> float:
    """Hoerner's 2-D cross-flow drag coefficient at B/(2T) = ``ratio``, linear between the
    two points of gnc.py's digitised curve around the Otter's 0.641."""
    (x0, c0), (x1, c1) = (0.5585, 1.0836), (0.6464, 0.9986)
    if not x0 <= ratio <= x1:
        raise ValueError(f"B/(2T) = {ratio:g} outside [{x0}, {x1}]: extend the table")
    return c0 + (c1 - c0) * (ratio - x0) / (x1 - x0)


OTTER = otter_parameters()
"""The Otter USV (immutable)."""


def mass_matrix(p: HullParameters) -> ca.DM:
    """M = M_RB + M_A (3 × 3) in surge, sway and yaw (Fossen 2021, Ch. 6)."""
    m11, m22, m23, m33 = p.mass_matrix_entries
    return ca.DM([[m11, 0.0, 0.0], [0.0, m22, m23], [0.0, m23, m33]])


def coriolis_matrix(p: HullParameters, nu_r: Expr) -> Expr:
    """C(ν_r) = C_RB(ν_r) + C_A(ν_r) (3 × 3, skew-symmetric), Fossen 2021 Ch. 6:
    C_RB written independent of the linear velocities (so that the relative form is
    exact, §10.3) and C_A of a diagonal M_A."""
    u, v, r = nu_r[0], nu_r[1], nu_r[2]
    m, x_g = p.mass, p.x_g
    c_rb = ca.vertcat(
        ca.horzcat(0, -m * r, -m * x_g * r),
        ca.horzcat(m * r, 0, 0),
        ca.horzcat(m * x_g * r, 0, 0),
    )
    c_a = ca.vertcat(
        ca.horzcat(0, 0, p.Y_vdot * v),
        ca.horzcat(0, 0, -p.X_udot * u),
        ca.horzcat(-p.Y_vdot * v, p.X_udot * u, 0),
    )
    return c_rb + c_a


def munk_moment(p: HullParameters, nu_r: Expr) -> Expr:
    """The Munk moment: the yaw entry of C_A(ν_r)ν_r, (X_u̇ − Y_v̇) u_r v_r (N m); the
    model leaves it out, as otter.py does (module docstring)."""
    return (p.X_udot - p.Y_vdot) * nu_r[0] * nu_r[1]


def cross_flow_drag(p: HullParameters, nu_r: Expr) -> Expr:
    """τ_cf = [0, Y_h, N_h] by strip theory (Fossen 2021, Ch. 6):
    Y_h = −½ρ T C_D Σ_i |v_r + x_i r|(v_r + x_i r) Δx, N_h = the same with x_i inside,
    over x_i = −L/2 + iΔx, i = 0 … n, Δx = L/n (gnc.py's ``crossFlowDrag`` sum)."""
    v, r = nu_r[1], nu_r[2]
    k = 0.5 * p.water_density * p.draft * p.drag_coefficient * p.length / p.strips
    sway, yaw = 0, 0
    for i in range(p.strips + 1):
        x = -p.length / 2 + i * p.length / p.strips
        flow = v + x * r
        drag = -k * ca.fabs(flow) * flow
        sway, yaw = sway + drag, yaw + x * drag
    return ca.vertcat(0, sway, yaw)


def damping_force(p: HullParameters, nu_r: Expr) -> Expr:
    """D(ν_r)ν_r (3 × 1): linear damping, the nonlinear yaw damping −N_|r|r |r| r and the
    cross-flow drag, all opposing the motion (τ_damping = −D(ν_r)ν_r)."""
    u, v, r = nu_r[0], nu_r[1], nu_r[2]
    linear = ca.vertcat(-p.X_u * u, -p.Y_v * v, -p.N_r * r - p.N_rr * ca.fabs(r) * r)
    return linear - cross_flow_drag(p, nu_r)


def propeller_forces(p: HullParameters, thrust: Expr) -> Expr:
    """τ = [T_p + T_s, 0, y_p (T_s − T_p)] from the thrusts ``thrust`` = [T_p, T_s] of the
    port (y = +y_p) and starboard (y = −y_p) propellers, z-up frame (module docstring)."""
    return ca.vertcat(thrust[0] + thrust[1], 0, p.propeller_y * (thrust[1] - thrust[0]))


def acceleration(p: HullParameters, nu_r: Expr, tau: Expr) -> Expr:
    """ν̇_r = M⁻¹(τ − C(ν_r)ν_r − D(ν_r)ν_r), the Munk moment left out (module docstring)."""
    coriolis = ca.mtimes(coriolis_matrix(p, nu_r), nu_r) - ca.vertcat(0, 0, munk_moment(p, nu_r))
    inverse = ca.DM(ca.inv(mass_matrix(p)))
    return ca.mtimes(inverse, tau - coriolis - damping_force(p, nu_r))


def pose_rate(state: Expr, current: Expr) -> Expr:
    """η̇ = R(ψ)ν_r + [V_x, V_y, 0]ᵀ for ``state`` = [x, y, ψ, u_r, v_r, r] (6 × 1)."""
    drift = ca.vertcat(current[0], current[1], 0)
    return ca.mtimes(model.rotation(state[2]), state[3:6]) + drift


def state_derivative(p: HullParameters, state: Expr, tau: Expr, current: Expr) -> Expr:
    """[η̇; ν̇_r] (6 × 1) for ``state`` = [η; ν_r], propeller forces ``tau`` and current."""
    return ca.vertcat(pose_rate(state, current), acceleration(p, state[3:6], tau))


def ground_velocity(nu_r: Expr, psi: Expr, current: Expr) -> Expr:
    """ν = ν_r + ν_c: the body velocity over ground, ν_c = [R(ψ)ᵀ V_c; 0]."""
    c, s = ca.cos(psi), ca.sin(psi)
    return nu_r + ca.vertcat(c * current[0] + s * current[1], -s * current[0] + c * current[1], 0)


def max_speed(p: HullParameters) -> float:
    """The straight-line speed through the water at both propellers' full forward thrust:
    2 T_max / |X_u| (m/s; the surge damping is linear)."""
    return 2 * p.thrust_max / -p.X_u


def spin_rate_limit(p: HullParameters) -> float:
    """The steady yaw rate of a pure turn on the spot (u_r = v_r = 0) at the largest
    differential thrust: the moment balance y_p (2|T_min| − m x_g r²)
    = −N_r r − (N_|r|r − c_cf) r² with c_cf the strip sum of |x|³ (rad/s).

    The surge force of a turn on the spot, −m x_g r² (the CG's centripetal force), is
    what the propellers' sum must give; the allocation keeps that sum and spends what
    the reverse limit leaves on the moment (:mod:`rhc_toolbox.world.hull_control`).
    """
    k = 0.5 * p.water_density * p.draft * p.drag_coefficient * p.length / p.strips
    strip = sum(abs(-p.length / 2 + i * p.length / p.strips) ** 3 for i in range(p.strips + 1))
    a = -p.N_rr + k * strip + p.propeller_y * p.mass * p.x_g
    b = -p.N_r
    c = -2 * p.propeller_y * -p.thrust_min
    return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
