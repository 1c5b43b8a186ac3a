"""Performance metrics: Eq. 29, collisions per corner window, events, solve times.

Conventions (DESIGN.md §3): a collision is a pairwise distance below 2ρ; N_co counts,
per run, one observation per corner window; p_ca = (1 − N_co/N_total)·100 %.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rhc_toolbox.world import model
from rhc_toolbox.world.formation import Formation

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CollisionEvent:
    """One contiguous interval in which a pair is closer than the threshold."""

    pair: tuple[int, int]
    start: float
    end: float
    min_distance: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (1-based vehicle ids)."""
        return {
            "pair": [self.pair[0] + 1, self.pair[1] + 1],
            "start": self.start,
            "end": self.end,
            "min_distance": self.min_distance,
        }


def tracking_errors(
    formation: Formation,
    time: FloatArray,
    states: FloatArray,
    weights: Sequence[float] = (0.2, 0.2, 0.0),
) -> FloatArray:
    """e(t) of Eq. 29: √((1/N) Σ_j η_jeᵀ W η_je), η_je from Eq. 2–3 with actual states.

    The desired heading does not enter with the paper's weights (0.2, 0.2, 0); it is
    taken equal to the actual heading, so the ψ weight must be 0 for the paper's value.

    Parameters
    ----------
    formation
        Patterns, graph and reference.
    time
        Times (K,).
    states
        Actual poses (K, N, 3).
    weights
        Diagonal of W.
    """
    K, N, _ = states.shape
    # every time at once: desired_now(t, ·) of each step, element for element
    desired = formation.desired_positions_all(time, states[:, :, :2].transpose(1, 0, 2))
    desired = desired.transpose(1, 0, 2)
    eta_d = np.concatenate([desired, states[:, :, 2:3]], axis=2).reshape(K * N, 3)
    eta_e = np.asarray(model.error_function(K * N)(states.reshape(K * N, 3).T, eta_d.T)).T
    weighted = (eta_e**2 @ np.asarray(weights, dtype=float)).reshape(K, N)
    return np.asarray(np.sqrt(weighted.mean(axis=1)), dtype=float)


def vehicle_pairs(n: int) -> tuple[tuple[int, int], ...]:
    """All unordered pairs (i, j), i < j, 0-based."""
    return tuple(itertools.combinations(range(n), 2))


def pairwise_distances(states: FloatArray) -> FloatArray:
    """Distances of every pair of :func:`vehicle_pairs` over time, shape (K, n_pairs)."""
    pairs = vehicle_pairs(states.shape[1])
    if not pairs:
        return np.zeros((states.shape[0], 0))
    i, j = (np.array(idx) for idx in zip(*pairs, strict=True))
    return np.asarray(np.linalg.norm(states[:, i, :2] - states[:, j, :2], axis=2), dtype=float)


def collision_events(
    time: FloatArray,
    distances: FloatArray,
    threshold: float,
    pairs: Sequence[tuple[int, int]],
) -> list[CollisionEvent]:
    """Every contiguous interval with a pair distance below ``threshold`` (= 2ρ).

    ``pairs`` names the columns of ``distances`` (see :func:`vehicle_pairs`).
    """
    events = []
    for col, pair in enumerate(pairs):
        below = distances[:, col] < threshold
        if not below.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], below.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            events.append(
                CollisionEvent(
                    pair, float(time[a]), float(time[b - 1]), float(distances[a:b, col].min())
                )
            )
    return sorted(events, key=lambda e: (e.start, e.pair))


def collisions_per_window(
    time: FloatArray,
    distances: FloatArray,
    threshold: float,
    windows: Sequence[tuple[float, float]],
) -> tuple[int, ...]:
    """One 0/1 observation per window [a, b) (the last window is closed, [a, b]).

    Each collision event (a maximal interval of one pair below ``threshold``) counts
    once, in the first window that holds any of its samples (DESIGN.md §3): the window
    in which it starts, or the first window it reaches when it starts before every
    window. An event from 79.8 s to 80.4 s is one observation in [40, 80), not one in
    [40, 80) and one in [80, 120). An event that meets no window is not counted.
    """
    inside = np.zeros((len(windows), len(time)), dtype=bool)
    for n, (lo, hi) in enumerate(windows):
        upper = time <= hi if n == len(windows) - 1 else time < hi
        inside[n] = (time >= lo) & upper
    flags = [0] * len(windows)
    if distances.size == 0:
        return tuple(flags)
    for column in np.asarray(distances < threshold, dtype=bool).T:
        edges = np.flatnonzero(np.diff(np.concatenate([[0], column.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            met = np.flatnonzero(inside[:, a:b].any(axis=1))
            if met.size:
                flags[int(met[0])] = 1
    return tuple(flags)


def success_rate(n_collisions: int, n_observations: int) -> float:
    """p_ca = (1 − N_co / N_total)·100 %."""
    return (1.0 - n_collisions / n_observations) * 100.0


def steady_error(time: FloatArray, errors: FloatArray, window: float) -> float:
    """Mean e(t) over the last ``window`` seconds, t ∈ (T − window, T]."""
    return float(errors[time >= time[-1] - window + 1e-9].mean())


def solve_time_stats(solve_times_s: FloatArray) -> dict[str, float]:
    """Median, 95th percentile and maximum of per-vehicle solve times, in ms."""
    ms = np.asarray(solve_times_s, dtype=float).ravel() * 1e3
    return {
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(ms.max()),
    }


def current_rmse(estimate: FloatArray, true: FloatArray) -> FloatArray:
    """Per-vehicle current-estimation RMSE √(mean_k |V̂_c(k) − V_c(k)|²), shape (N,).

    ``estimate`` (K, N, 2) holds the estimates the controllers used at steps k, ``true``
    (K, N, 2) the true currents over those steps; the mean runs over the whole run,
    the initial transient included. Steps with a non-finite estimate count as missing.
    """
    squared = np.sum((np.asarray(estimate) - np.asarray(true)) ** 2, axis=-1)
    finite = np.isfinite(squared)
    counts = finite.sum(axis=0)
    total = np.where(finite, squared, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(np.sqrt(total / counts), dtype=float)


def held_current_error(current: FloatArray, horizon: int, dt: float) -> dict[str, float]:
    """What holding the current over a horizon costs the prediction, along the realised
    paths: with V_k the true current at the vehicle at sample k ((K+1, N, 2)),

    - ``change``: the mean over k, m = 1..M and vehicles of |V_{k+m} − V_k| (m/s), how
      much the current a vehicle meets changes within one horizon;
    - ``displacement``: the mean of δt·|Σ_{m<M}(V_{k+m} − V_k)| (m), the error a held
      V_k makes in the predicted position at the horizon's end — what a perfect
      forecast could remove at most (from the current alone).

    NaN when the run is shorter than a horizon.
    """
    V = np.asarray(current, dtype=float)
    steps = V.shape[0] - horizon
    if steps <= 0:
        return {"change": math.nan, "displacement": math.nan}
    deltas = np.stack([V[m : steps + m] - V[:steps] for m in range(horizon + 1)])
    change = np.linalg.norm(deltas[1:], axis=-1).mean()
    displacement = dt * np.linalg.norm(deltas[:horizon].sum(axis=0), axis=-1).mean()
    return {"change": float(change), "displacement": float(displacement)}


def input_variation(inputs: FloatArray) -> dict[str, float]:
    """The wobble of the applied inputs: Σ_k |u_{k+1} − u_k| and Σ_k |ω_{k+1} − ω_k| over a
    run's control steps, per vehicle, averaged over the vehicles (m/s and rad/s).

    ``inputs`` is (steps, N, 2) with columns [u, ω]; fewer than two steps vary by 0.
    """
    inputs = np.asarray(inputs, dtype=float)
    if inputs.ndim != 3 or inputs.shape[2] != 2:
        raise ValueError(f"inputs: expected shape (steps, N, 2), got {inputs.shape}")
    if inputs.shape[0] < 2 or inputs.shape[1] == 0:
        return {"u": 0.0, "omega": 0.0}
    total = np.abs(np.diff(inputs, axis=0)).sum(axis=0)  # (N, 2)
    return {"u": float(total[:, 0].mean()), "omega": float(total[:, 1].mean())}
