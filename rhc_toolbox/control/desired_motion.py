"""Bounds of the desired motion (u_jd, ω_jd) along a scenario's reference (Eq. 2, 4).

The stability conditions of Section 3.1 (Eq. 24–25) need sup(u_jd) and sup|ω_jd| over
the run. They are computed here from the formation itself, through its public methods
only (:meth:`Formation.desired_positions_all`, which reads the reference's ``pose``), with
every vehicle on its own desired position, and finite differences at δt exactly as
:meth:`Formation.desired_horizon` does (DESIGN.md §3). Whatever shapes the desired path
(corner arcs, blended pattern transitions) is therefore picked up here as well.

The desired motion is saturated to the paper's premises 0 ≤ u_jd ≤ u_max,
|ω_jd| ≤ ω_max (Section 2.2). Samples whose finite-difference stencil touches a corner
of the reference or a pattern switch and that exceed the steady values are one-step
transients: they are returned with their raw (unsaturated) size, separately from the
steady bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.world.checks import current_peak_speed
from rhc_toolbox.world.formation import Formation

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_FIXED_POINT_TOL = 1e-10  # m: vehicles-on-desired-positions iteration converged
_FIXED_POINT_MAX_ITER = 500
_EXCESS_TOL = 1e-6  # a flagged sample counts as a transient above steady·(1 + tol) + tol


@dataclass(frozen=True)
class Transient:
    """A one-step peak of the desired motion at a corner or a pattern switch.

    Attributes
    ----------
    time
        Time of the event (s).
    cause
        ``"corner"``, ``"pattern switch"`` or ``"corner + pattern switch"``.
    quantity
        ``"u_jd"`` (m/s) or ``"omega_jd"`` (rad/s, absolute value).
    vehicle
        1-based vehicle with the largest raw value at this event.
    raw
        Largest raw value before saturation.
    saturated
        The same sample after saturation to [0, u_max] or [−ω_max, ω_max].
    """

    time: float
    cause: str
    quantity: str
    vehicle: int
    raw: float
    saturated: float


@dataclass(frozen=True)
class MotionBounds:
    """Bounds of the desired motion and the current band over a run.

    Attributes
    ----------
    sup_u_d
        sup u_jd over the steady part (saturated to [0, u_max]), m/s.
    sup_u_d_raw
        The same before saturation.
    sup_omega_d
        sup |ω_jd| over the steady part (saturated to ω_max), rad/s.
    top_current
        Top current speed: the band's V̄·(1 + speed_spread) for gauss-markov, the
        field's peak for the other kinds
        (:func:`~rhc_toolbox.world.checks.current_peak_speed`), m/s.
    transients
        One-step peaks at corners and pattern switches, raw sizes.
    samples
        Number of time samples t_k = kδt examined.
    """

    sup_u_d: float
    sup_u_d_raw: float
    sup_omega_d: float
    top_current: float
    transients: tuple[Transient, ...]
    samples: int


def positions_on_desired(formation: Formation, times: FloatArray) -> FloatArray:
    """Desired positions (N, K, 2) with every vehicle on its own desired position.

    Solves the fixed point p_j = η_jd(p_{N_j}) of Eq. 2 by Jacobi iteration through
    :meth:`Formation.desired_positions_all`; for a tree rooted at the reference it is exact
    after (depth + 1) sweeps, with cycles it converges geometrically.
    """
    positions = np.zeros((formation.n_vehicles, len(times), 2))
    for _ in range(_FIXED_POINT_MAX_ITER):
        new = formation.desired_positions_all(times, positions)
        change = float(np.max(np.abs(new - positions)))
        positions = new
        if change < _FIXED_POINT_TOL:
            break
    return positions


def event_times(formation: Formation) -> tuple[tuple[float, str], ...]:
    """Corner times of the reference polyline and pattern-switch times, with causes."""
    reference = formation.reference
    events: dict[float, set[str]] = {}
    for time in reference.corner_times:
        events.setdefault(round(float(time), 9), set()).add("corner")
    for time in formation.starts[1:]:
        events.setdefault(round(float(time), 9), set()).add("pattern switch")
    order = ("corner", "pattern switch")
    return tuple(
        (time, " + ".join(c for c in order if c in causes))
        for time, causes in sorted(events.items())
    )


def _flags(starts: FloatArray, width: float, events: FloatArray, dt: float) -> BoolArray:
    """Stencils [t, t + width] (widened by δt/2 both sides) that contain an event."""
    lo = starts[:, None] - 0.5 * dt
    hi = starts[:, None] + width + 0.5 * dt
    return np.asarray(np.any((events[None, :] > lo) & (events[None, :] < hi), axis=1))


def motion_bounds(scenario: Scenario, formation: Formation | None = None) -> MotionBounds:
    """sup(u_jd), sup|ω_jd| and the top current speed over the scenario's run.

    Parameters
    ----------
    scenario
        The scenario: reference, formation, δt, horizon M, duration, u_max, ω_max and
        the current band.
    formation
        The formation to sample; built from the scenario when omitted.

    Notes
    -----
    Samples t_k = kδt for k = 0..K + M + 1 (every time a horizon of the run looks at).
    u_jd = |Δp_jd|/δt and ω_jd = Δψ_jd/δt with ψ_jd = atan2 of the finite-difference
    velocity, unwrapped (Eq. 4). A sample is *steady* unless its stencil touches an event
    (:func:`event_times`); a flagged sample larger than the steady supremum is a
    transient.
    """
    if formation is None:
        formation = Formation.from_scenario(scenario)
    c, v = scenario.controller, scenario.vehicles
    dt = c.dt
    times: FloatArray = dt * np.arange(scenario.steps + c.horizon + 3, dtype=float)
    positions = positions_on_desired(formation, times)
    velocity = np.diff(positions, axis=1) / dt  # (N, K−1, 2)
    speed = np.linalg.norm(velocity, axis=2)
    _, psi_r = formation.reference.pose(times[:-1])
    heading = np.where(speed > 1e-9, np.arctan2(velocity[..., 1], velocity[..., 0]), psi_r[None, :])
    omega = np.diff(np.unwrap(heading, axis=1), axis=1) / dt  # (N, K−2)

    events = event_times(formation)
    event_t = np.array([t for t, _ in events], dtype=float)
    u_flag = _flags(times[:-1], dt, event_t, dt)
    w_flag = _flags(times[:-2], 2 * dt, event_t, dt)

    u_sat = np.clip(speed, 0.0, v.u_max)
    w_abs = np.abs(omega)
    w_sat = np.minimum(w_abs, v.omega_max)
    steady_u = speed[:, ~u_flag]
    sup_u_raw = float(steady_u.max()) if steady_u.size else 0.0
    sup_u = float(u_sat[:, ~u_flag].max()) if steady_u.size else 0.0
    steady_w = w_sat[:, ~w_flag]
    sup_w = float(steady_w.max()) if steady_w.size else 0.0

    transients: list[Transient] = []
    for time, cause in events:
        for quantity, raw, sat, stencil_starts, width, steady in (
            ("u_jd", speed, u_sat, times[:-1], dt, sup_u_raw),
            ("omega_jd", w_abs, w_sat, times[:-2], 2 * dt, sup_w),
        ):
            near = _flags(stencil_starts, width, np.array([time]), dt)
            if not near.any():
                continue
            window = np.where(near[None, :], raw, -np.inf)
            j, k = np.unravel_index(int(np.argmax(window)), window.shape)
            peak = float(raw[j, k])
            if peak > steady * (1 + _EXCESS_TOL) + _EXCESS_TOL:
                transients.append(
                    Transient(time, cause, quantity, int(j) + 1, peak, float(sat[j, k]))
                )
    top = current_peak_speed(scenario)
    return MotionBounds(
        sup_u_d=sup_u,
        sup_u_d_raw=sup_u_raw,
        sup_omega_d=sup_w,
        top_current=top,
        transients=tuple(transients),
        samples=len(times),
    )
