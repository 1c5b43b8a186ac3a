"""Collision handling shared by the collision-aware backends, built on the problem's symbols.

The swarm objective of RHPSO and SMC-PSO is the problem's own
``RHCProblem.cost_and_count``: the shared cost of Eq. 10 (δt·P per predicted step
m = 1..M closer than d_safe to another vehicle's broadcast position) and that count of
colliding steps, the collision check, from one rollout. This module holds the repair:

- :func:`collision_repair_function`: Alg. 3 / Eq. 28, as one CasADi Function of
  ``(z, p)`` (mapped over particles and evaluated like the cost).

Repair in the toolbox's discretisation. The prediction is forward Euler with the
heading at the *start* of a step (DESIGN.md §3): p^{k+1} = p^k + δt(u_k[cos ψ_k,
sin ψ_k] + V̂_c), ψ_{k+1} = ψ_k + δt ω_k. When waypoint p^m is closer than d_safe to
another vehicle's broadcast position o^m, it is moved away from o^m out to d_safe (plus
``margin``), Eq. 28 applied to the vehicle's own waypoint. The two adjacent segments are
then re-fitted exactly: the water-relative displacement a = p^m' − p^{m−1} − δtV̂_c
gives ψ'_{m−1} = ∠a and u'_{m−1} = |a|/δt, and likewise for p^m' → p^{m+1}; yaw rates
ω'_{m−2}, ω'_{m−1}, ω'_m are recomputed so that the headings before and after are kept,
hence every other waypoint stays where it was. (The paper's Alg. 3 writes the same with
the heading of the step's *end*, which shifts its ω indices by one.) If any recomputed
input violates Eq. 12b–c the particle keeps its inputs and is flagged; a waypoint at
m = 1 cannot move sideways (ψ_0 is measured) and is flagged when close. A final check
flags the particle when a repaired waypoint ends up close to a third vehicle.

With ``first_input`` (``repair_first_input``, an intervention, not the paper's Alg. 3) a
close first waypoint is repaired too: p¹ can only move along the measured heading ψ⁰,
p¹(s) = p⁰ + δtV̂_c + s[cos ψ⁰, sin ψ⁰] with s = δt·u⁰, so u⁰ is re-fitted to the root of
|p¹(s) − o¹| = d_safe + margin nearest the old s whose speed lies in Eq. 12b, and the
segment p¹' → p² is re-fitted as above (ψ¹, u¹, ω⁰, ω¹).

With a forecast (``[forecast]``) the drift of each segment is the predicted current at the
segment's original start waypoint, not re-sampled at the moved one: the re-fit is then
exact up to the forecast's change over the moved distance (at most d_safe).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca

from rhc_toolbox.control.problem import ProblemSettings, ProblemSymbols, RHCProblem
from rhc_toolbox.world import model


def collision_repair_function(
    problem: RHCProblem, margin: float, first_input: bool = False
) -> ca.Function:
    """(z, p) → (z', flag, depth, step): Alg. 3 / Eq. 28 repair (see the module docstring).

    ``first_input`` also repairs a close first waypoint by re-fitting u⁰ (the module
    docstring); False is the paper's Alg. 3, which leaves u⁰ as it is.

    ``flag`` is 1 when the particle could not be repaired within Eq. 12b–c (it then
    keeps colliding steps, which the shared cost charges), else 0. ``depth`` and
    ``step`` describe the particle *before* the repair, for the diagnostics
    (:class:`~rhc_toolbox.solvers.base.RepairStats`): its intrusion depth, the largest
    d_safe − |p^m − o_i^m| over steps m = 1..M and other vehicles i (0 when no step is
    close), and its first close step m (0 when none).
    """
    sym, s = problem.symbols, problem.settings
    M, dt, n_o = s.horizon, s.dt, s.n_others
    drift = [dt * c for c in sym.currents]  # V̂_c of each step's start pose
    d_safe = s.d_safe
    P = [eta[:2] for eta in sym.etas]
    psi = [eta[2] for eta in sym.etas]
    u = [sym.z[k] for k in range(M)]
    w = [sym.z[M + k] for k in range(M)]
    flag = ca.SX(0)
    depth, step = ca.SX(0), ca.SX(0)
    for m in range(M, 0, -1):  # from the last step, so the first close step is kept
        for i in range(n_o):
            intrusion = d_safe - ca.norm_2(sym.other(i, m) - P[m])
            step = ca.if_else(intrusion > 0, m, step)
            depth = ca.fmax(depth, intrusion)

    def fit(a: ca.SX, psi_old: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Heading (nearest to psi_old) and speed that cover displacement a in δt."""
        return psi_old + model.wrap_angle(ca.atan2(a[1], a[0]) - psi_old), ca.norm_2(a) / dt

    def speed_ok(v: ca.SX) -> ca.SX:
        return ca.logic_and(v >= s.u_min, v <= s.u_max)

    def rate_ok(r: ca.SX) -> ca.SX:
        return ca.fabs(r) <= s.omega_max

    for m in range(1, M + 1):
        for i in range(n_o):
            d = sym.other(i, m) - P[m]
            dist = ca.norm_2(d)
            close = dist < d_safe
            if m == 1:
                if first_input:
                    ok = _repair_first(sym, s, P, psi, u, w, drift, i, margin, fit)
                    flag = ca.logic_or(flag, ca.logic_and(close, ca.logic_not(ok)))
                continue  # also judged by the final check below
            side = ca.vertcat(-ca.sin(psi[m]), ca.cos(psi[m]))
            direction = ca.if_else(dist > 1e-12, d / ca.fmax(dist, 1e-12), side)
            moved = P[m] - (d_safe + margin - dist) * direction
            psi_prev, u_prev = fit(moved - P[m - 1] - drift[m - 1], psi[m - 1])
            w_before = (psi_prev - psi[m - 2]) / dt
            ok = ca.logic_and(speed_ok(u_prev), rate_ok(w_before))
            if m < M:
                psi_m, u_m = fit(P[m + 1] - moved - drift[m], psi[m])
                w_at = (psi_m - psi_prev) / dt
                w_after = (psi[m + 1] - psi_m) / dt
                ok = ca.logic_and(ok, ca.logic_and(speed_ok(u_m), rate_ok(w_at)))
                ok = ca.logic_and(ok, rate_ok(w_after))
            apply = ca.logic_and(close, ok)
            flag = ca.logic_or(flag, ca.logic_and(close, ca.logic_not(ok)))
            P[m] = ca.if_else(apply, moved, P[m])
            psi[m - 1] = ca.if_else(apply, psi_prev, psi[m - 1])
            u[m - 1] = ca.if_else(apply, u_prev, u[m - 1])
            w[m - 2] = ca.if_else(apply, w_before, w[m - 2])
            if m < M:
                psi[m] = ca.if_else(apply, psi_m, psi[m])
                u[m] = ca.if_else(apply, u_m, u[m])
                w[m - 1] = ca.if_else(apply, w_at, w[m - 1])
                w[m] = ca.if_else(apply, w_after, w[m])
            else:
                psi[M] = psi[M - 1] + dt * w[M - 1]
        for i in range(n_o):
            flag = ca.logic_or(flag, ca.norm_2(sym.other(i, m) - P[m]) < d_safe)
    z_new = ca.vertcat(*u, *w)
    return ca.Function(
        "collision_repair",
        [sym.z, sym.p],
        [z_new, ca.if_else(flag, 1, 0), depth, step],
        ["z", "p"],
        ["z_repaired", "flag", "depth", "step"],
    )


def _repair_first(
    sym: ProblemSymbols,
    s: ProblemSettings,
    P: list[ca.SX],
    psi: list[ca.SX],
    u: list[ca.SX],
    w: list[ca.SX],
    drift: list[ca.SX],
    i: int,
    margin: float,
    fit: Callable[[ca.SX, ca.SX], tuple[ca.SX, ca.SX]],
) -> ca.SX:
    """Move a close p¹ along the measured heading ψ⁰ out to d_safe + margin from vehicle
    ``i`` by re-fitting u⁰, then re-fit the segment to p² (``first_input``; the module
    docstring). Updates ``P``, ``psi``, ``u``, ``w`` in place (symbolically, under the
    condition) and returns ok: 0 when no root keeps Eq. 12b–c."""
    M, dt = s.horizon, s.dt
    o = sym.other(i, 1)
    dist = ca.norm_2(o - P[1])
    close = dist < s.d_safe
    h = ca.vertcat(ca.cos(psi[0]), ca.sin(psi[0]))
    b = P[0] + drift[0] - o  # p¹(s) − o¹ = b + s·h
    hb = ca.dot(h, b)
    R = s.d_safe + margin
    root = ca.sqrt(ca.fmax(hb * hb - ca.dot(b, b) + R * R, 0))
    s_old = dt * u[0]
    low, high = -hb - root, -hb + root  # the two crossings, s_old between them

    def feasible(step: ca.SX) -> ca.SX:
        v = step / dt
        return ca.logic_and(v >= s.u_min, v <= s.u_max)

    near_high = high - s_old <= s_old - low
    first = ca.if_else(near_high, high, low)
    second = ca.if_else(near_high, low, high)
    step = ca.if_else(feasible(first), first, second)
    ok = ca.logic_or(feasible(first), feasible(second))
    moved = b + step * h + o
    u0 = step / dt
    if M > 1:
        psi_1, u_1 = fit(P[2] - moved - drift[1], psi[1])
        w_0 = (psi_1 - psi[0]) / dt
        w_1 = (psi[2] - psi_1) / dt
        rate = ca.logic_and(ca.fabs(w_0) <= s.omega_max, ca.fabs(w_1) <= s.omega_max)
        speed = ca.logic_and(u_1 >= s.u_min, u_1 <= s.u_max)
        ok = ca.logic_and(ok, ca.logic_and(rate, speed))
    apply = ca.logic_and(close, ok)
    P[1] = ca.if_else(apply, moved, P[1])
    u[0] = ca.if_else(apply, u0, u[0])
    if M > 1:
        psi[1] = ca.if_else(apply, psi_1, psi[1])
        u[1] = ca.if_else(apply, u_1, u[1])
        w[0] = ca.if_else(apply, w_0, w[0])
        w[1] = ca.if_else(apply, w_1, w[1])
    else:
        psi[1] = psi[0] + dt * w[0]
    return ok
