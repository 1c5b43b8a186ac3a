"""Exact pruning of the collision terms by a bound on travel (``controller.collision_slots``).

In the prediction model (forward Euler with the current estimate V̂_c held over the
horizon, DESIGN.md §3) vehicle j's predicted position after m steps is

    p^m = p^0 + δt Σ_{l<m} (u_l [cos ψ_l, sin ψ_l] + V̂_c),   0 ≤ u_min ≤ u_l ≤ u_max,

so |p^m − (p^0 + m δt V̂_c)| ≤ m δt u_max for every admissible input sequence. Another
vehicle whose broadcast position o_i^m is farther than d_safe + m δt u_max from that
centre at every step m = 1..M can never make h^m = 1 (Eq. 10's indicator): its distance
terms are dropped, and the collision count and cost are those of the brute force on
every admissible particle (tested against the brute force with hypothesis). Collision
repair (Alg. 3) only moves waypoints to admissible ones and reacts only to vehicles
within d_safe, so it never sees the dropped vehicles either.

With a forecast (``[forecast]``) the predicted current is F(p^m, t) + ĉ, not ĉ alone:
the centres stay p^0 + m δt ĉ and every radius grows by m δt·|F|max, the bound of the
issued forecast (:meth:`rhc_toolbox.world.forecast.Forecast.bound`), passed as
``drift_bound``; exact again where that bound holds (for a double-gyre forecast only
on the gyre's domain, see :meth:`~rhc_toolbox.world.forecast.Forecast.bound`).

A problem built for S < N − 1 other vehicles ("slots") holds the reachable ones in
their original order; unused slots hold a far-away sentinel that no admissible
trajectory can approach. When more than S vehicles are reachable, the step falls back
to the full problem (N − 1 others), so pruning never changes a result.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import numpy.typing as npt

from rhc_toolbox.control.problem import ProblemParameters, ProblemSettings

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

SLACK = 1e-6
"""m added to the reach radius against rounding in the rollout (the bound is exact)."""


def drift_centres(eta0: FloatArray, current: FloatArray, dt: float, horizon: int) -> FloatArray:
    """p^0 + m δt V̂_c for m = 0..M, shape (M+1, 2): the centre of the reachable discs."""
    steps = np.arange(horizon + 1, dtype=float)[:, None]
    return np.asarray(eta0[:2] + steps * dt * np.asarray(current, dtype=float), dtype=float)


def reach_radii(settings: ProblemSettings, drift_bound: float = 0.0) -> FloatArray:
    """d_safe + m δt (u_max + ``drift_bound``) (+ :data:`SLACK`) for m = 0..M: the
    collision reach per step (``drift_bound``: a forecast's speed bound, 0 without)."""
    steps = np.arange(settings.horizon + 1, dtype=float)
    u_bound = max(abs(settings.u_min), abs(settings.u_max)) + drift_bound
    return settings.d_safe + steps * settings.dt * u_bound + SLACK


def reachable(
    params: ProblemParameters, settings: ProblemSettings, drift_bound: float = 0.0
) -> BoolArray:
    """Which other vehicles (n_others,) could come within d_safe at some m = 1..M."""
    centres = drift_centres(params.eta0, params.current, settings.dt, settings.horizon)
    if not np.isfinite(centres).all():
        return np.ones(len(params.others), dtype=bool)  # no bound without a finite estimate
    distance = np.linalg.norm(params.others[:, 1:] - centres[None, 1:], axis=2)
    close = distance < reach_radii(settings, drift_bound)[None, 1:]
    return np.asarray(close.any(axis=1) | ~np.isfinite(distance).all(axis=1), dtype=bool)


def reachable_fleet(
    eta0: FloatArray,
    current: FloatArray,
    positions: FloatArray,
    settings: ProblemSettings,
    drift_bound: float = 0.0,
) -> BoolArray:
    """:func:`reachable` for every vehicle of one step at once, shape (N, N−1).

    Parameters
    ----------
    eta0
        Every vehicle's pose (N, 3) as its controller uses it.
    current
        Every vehicle's current estimate (N, 2).
    positions
        Every vehicle's believed positions at steps 0..M (N, M+1, 2); row j of the
        result is about the others of vehicle j, in the order of
        :attr:`ProblemParameters.others` (vehicle j left out).
    """
    n, M = len(eta0), settings.horizon
    steps = np.arange(M + 1, dtype=float)[None, :, None]
    centres = eta0[:, None, :2] + steps * settings.dt * current[:, None, :]  # (N, M+1, 2)
    distance = np.linalg.norm(positions[None, :, 1:] - centres[:, None, 1:], axis=3)
    close: BoolArray = np.asarray(
        (distance < reach_radii(settings, drift_bound)[None, None, 1:]).any(axis=2), dtype=bool
    )
    close |= ~np.isfinite(distance).all(axis=2)
    blind = np.asarray(~np.isfinite(centres).all(axis=(1, 2)), dtype=bool)  # no estimate
    close |= blind[:, None]
    keep = ~np.eye(n, dtype=bool)
    return np.asarray(close[keep].reshape(n, n - 1), dtype=bool)


def sentinel(
    params: ProblemParameters, settings: ProblemSettings, drift_bound: float = 0.0
) -> FloatArray:
    """A stand-in broadcast (M+1, 2) out of every admissible trajectory's reach."""
    radii = reach_radii(settings, drift_bound)
    far = 2.0 * float(radii[-1]) + 1e3
    centres = drift_centres(params.eta0, params.current, settings.dt, settings.horizon)
    return np.asarray(centres + np.array([far, 0.0]), dtype=float)


def prune(
    params: ProblemParameters,
    settings: ProblemSettings,
    slots: int,
    keep: BoolArray | None = None,
    drift_bound: float = 0.0,
) -> ProblemParameters | None:
    """``params`` with only the reachable other vehicles, padded to ``slots`` with the
    :func:`sentinel`; None when more than ``slots`` are reachable (use the full problem).
    ``keep`` is :func:`reachable` of ``params`` when already known (a row of
    :func:`reachable_fleet`); ``drift_bound`` as in :func:`reach_radii`.
    """
    keep = reachable(params, settings, drift_bound) if keep is None else keep
    count = int(keep.sum())
    if count > slots:
        return None
    pad = np.repeat(sentinel(params, settings, drift_bound)[None], slots - count, axis=0)
    others = np.concatenate([params.others[keep], pad], axis=0)
    return dataclasses.replace(params, others=others)
