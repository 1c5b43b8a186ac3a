"""Formation patterns, their schedule, the neighbor graph and desired states (Eq. 2, 4).

Offsets p_j are in the path frame and rotate with the reference heading ψ_r
(DESIGN.md §3). Desired positions follow Eq. 2 (positions only); the desired heading,
speed and yaw rate follow from the desired path itself by finite differences over the
horizon (Eq. 4): ψ_jd = atan2(ẏ_jd, ẋ_jd), u_jd = |ṗ_jd|, ω_jd = ψ̇_jd (unwrapped).

The paper's stability argument assumes 0 ≤ u_jd ≤ u_max and |ω_jd| ≤ ω_max. The raw
finite differences jump where the desired positions jump — at a sharp corner of the
reference (the offsets rotate with ψ_r at once) and at a pattern switch — to one-step
values far beyond those bounds (tens of m/s, up to 5π rad/s on the paper square), so
u_jd and ω_jd are **saturated** to the premises in the desired horizon; the raw peaks
of every horizon are kept (:attr:`DesiredHorizon.u_d_peak`, ``omega_d_peak``) and the
simulator records them. The desired heading ψ_jd itself is not changed. Optional
scenario keys smooth the causes instead: ``reference.corner_radius`` (tangent arcs)
and ``formation.transition_time`` (offsets blended linearly from one pattern to the
next, starting at the switch).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import FormationConfig, Scenario
from rhc_toolbox.world.reference import PolylineReference

FloatArray = npt.NDArray[np.float64]

_STILL = 1e-9  # at or below this desired speed (m/s) the heading falls back to ψ_r


def _rotate_cs(vectors: FloatArray, c: FloatArray, s: FloatArray) -> FloatArray:
    """Rotate 2-D vectors (N × K × 2) by angles ψ (K,) given as c = cos ψ, s = sin ψ: the
    planar part of R(ψ), [c·x − s·y, s·x + c·y]."""
    x, y = vectors[..., 0], vectors[..., 1]
    out = np.empty(vectors.shape)
    np.subtract(c * x, s * y, out=out[..., 0])
    np.add(s * x, c * y, out=out[..., 1])
    return out


@dataclass(frozen=True)
class DesiredHorizon:
    """Desired states of one vehicle over a horizon of M steps.

    Attributes
    ----------
    eta_d
        Desired poses [x_d, y_d, ψ_d] at steps 0..M, shape (M+1, 3).
    u_d
        Desired speeds u_jd at steps 0..M, shape (M+1,).
    omega_d
        Desired yaw rates ω_jd at steps 0..M−1, shape (M,).
    u_d_peak, omega_d_peak
        The largest raw (unsaturated) |ṗ_jd| and |ψ̇_jd| of this horizon.
    """

    eta_d: FloatArray
    u_d: FloatArray
    omega_d: FloatArray
    u_d_peak: float = 0.0
    omega_d_peak: float = 0.0


@dataclass(frozen=True)
class DesiredHorizons:
    """Desired states of every vehicle over a horizon of M steps (fleet-batched).

    Attributes
    ----------
    eta_d
        Desired poses at steps 0..M, shape (N, M+1, 3).
    u_d
        Desired speeds at steps 0..M (saturated), shape (N, M+1).
    omega_d
        Desired yaw rates at steps 0..M−1 (saturated), shape (N, M).
    u_d_peak, omega_d_peak
        The largest raw |ṗ_jd| and |ψ̇_jd| of each vehicle's horizon, shape (N,).
    """

    eta_d: FloatArray
    u_d: FloatArray
    omega_d: FloatArray
    u_d_peak: FloatArray
    omega_d_peak: FloatArray

    def vehicle(self, j: int) -> DesiredHorizon:
        """Vehicle ``j``'s :class:`DesiredHorizon`."""
        return DesiredHorizon(
            eta_d=self.eta_d[j],
            u_d=self.u_d[j],
            omega_d=self.omega_d[j],
            u_d_peak=float(self.u_d_peak[j]),
            omega_d_peak=float(self.omega_d_peak[j]),
        )


@dataclass(frozen=True)
class ReferenceFrames:
    """The position-independent part of Eq. 2 over the times of S horizons
    (:meth:`Formation.reference_frames`); :meth:`at` gives one horizon's.

    Attributes
    ----------
    times
        Times t_k + mδt, m = 0..M+1, shape (S, K) (or (K,) for one horizon).
    psi_r
        Reference headings ψ_r at ``times``, (S, K).
    base
        μ_j(p_r + R(ψ_r)p_j) per vehicle, (S, N, K, 2).
    relative
        R(ψ_r)(p_j − p_i) for the i in neighbour slot r of vehicle j, (S, R, N, K, 2).
    """

    times: FloatArray
    psi_r: FloatArray
    base: FloatArray
    relative: FloatArray

    def at(self, s: int) -> ReferenceFrames:
        """Horizon ``s``'s frames (views)."""
        return ReferenceFrames(self.times[s], self.psi_r[s], self.base[s], self.relative[s])


@dataclass(frozen=True)
class Formation:
    """Patterns with a time schedule, the neighbor graph and the reference path.

    Attributes
    ----------
    reference
        The reference path η_r(t).
    pattern_offsets
        Offsets of every scheduled entry, shape (n_entries, N, 2), path frame.
    starts
        Start time of every scheduled entry (s), increasing, first 0.
    pattern_names
        Name of the pattern of every scheduled entry.
    mu
        μ_j ∈ {0, 1}: the reference is available to vehicle j.
    neighbors
        N_j as 0-based vehicle indices.
    u_max, omega_max
        Bounds of the desired speed and yaw rate (the paper's premises; ∞: none).
    transition_time
        Time (s) over which offsets blend from one pattern to the next (0: at once).
    """

    reference: PolylineReference
    pattern_offsets: FloatArray
    starts: FloatArray
    pattern_names: tuple[str, ...]
    mu: tuple[int, ...]
    neighbors: tuple[tuple[int, ...], ...]
    u_max: float = np.inf
    omega_max: float = np.inf
    transition_time: float = 0.0

    @classmethod
    def from_config(
        cls,
        config: FormationConfig,
        reference: PolylineReference,
        u_max: float = np.inf,
        omega_max: float = np.inf,
    ) -> Formation:
        """Build from the ``[formation]`` table (neighbor ids there are 1-based), with the
        vehicles' bounds u_max, ω_max that saturate the desired motion."""
        offsets = np.array([config.patterns[e.pattern] for e in config.schedule], dtype=float)
        return cls(
            reference=reference,
            pattern_offsets=offsets,
            starts=np.array([e.start for e in config.schedule], dtype=float),
            pattern_names=tuple(e.pattern for e in config.schedule),
            mu=tuple(config.graph.mu),
            neighbors=tuple(tuple(i - 1 for i in n) for n in config.graph.neighbors),
            u_max=u_max,
            omega_max=omega_max,
            transition_time=config.transition_time,
        )

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Formation:
        """The formation of a scenario: its reference, patterns, graph and bounds."""
        v = scenario.vehicles
        return cls.from_config(
            scenario.formation,
            PolylineReference.from_config(scenario.reference),
            v.u_max,
            v.omega_max,
        )

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles N."""
        return int(self.pattern_offsets.shape[1])

    def entry_at(self, times: npt.ArrayLike) -> npt.NDArray[np.intp]:
        """Index of the active schedule entry at ``times``."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        entry = np.searchsorted(self.starts, t, side="right") - 1
        return np.minimum(np.maximum(entry, 0), len(self.starts) - 1)

    def offsets_at(self, times: npt.ArrayLike) -> FloatArray:
        """Offsets of every vehicle at ``times``, shape (K, N, 2), path frame.

        With a ``transition_time`` T > 0 the offsets blend linearly from the previous
        pattern to the active one over [start, start + T).
        """
        t = np.atleast_1d(np.asarray(times, dtype=float))
        entry = self.entry_at(t)
        offsets = self.pattern_offsets[entry]
        if self.transition_time <= 0:
            return offsets
        alpha = np.clip((t - self.starts[entry]) / self.transition_time, 0.0, 1.0)
        alpha = np.where(entry > 0, alpha, 1.0)[:, None, None]
        previous = self.pattern_offsets[np.maximum(entry - 1, 0)]
        return np.asarray((1.0 - alpha) * previous + alpha * offsets, dtype=float)

    @functools.cached_property
    def _neighbor_slots(self) -> npt.NDArray[np.intp]:
        """N_j as a padded table (N × max |N_j|), −1 past each vehicle's last neighbour."""
        width = max((len(n) for n in self.neighbors), default=0)
        table = np.full((self.n_vehicles, width), -1, dtype=np.intp)
        for j, nbrs in enumerate(self.neighbors):
            table[j, : len(nbrs)] = nbrs
        return table

    def desired_positions_all(self, times: npt.ArrayLike, positions: FloatArray) -> FloatArray:
        """Desired positions of every vehicle (Eq. 2, positions only), shape (N, K, 2).

        Vehicle j's row is (Σ_{i∈N_j}(p_i + R(ψ_r)(p_j − p_i)) + μ_j(p_r + R(ψ_r)p_j)) /
        (|N_j| + μ_j): the reference pose and the offsets are evaluated once for all
        vehicles, and the sum over N_j runs over neighbour slots for all vehicles at
        once, with the floating-point operations of the per-vehicle sum in its order
        (equal to it bit for bit, as a test checks).

        Parameters
        ----------
        times
            Times t (K,).
        positions
            Believed positions of every vehicle at ``times``, shape (N, K, 2).
        """
        t = np.atleast_1d(np.asarray(times, dtype=float))
        return self._positions_from(self.reference_frames(t[None]).at(0), positions)

    def reference_frames(self, times: FloatArray) -> ReferenceFrames:
        """The part of Eq. 2 that does not depend on the vehicles' positions, at the times
        (S × K) of S horizons at once (a loop computes many steps ahead; each row gives
        the same numbers as computing it alone)."""
        S, K = times.shape
        p_r, psi_r = self.reference.pose(times.ravel())
        c, s = np.cos(psi_r), np.sin(psi_r)
        own = self.offsets_at(times.ravel()).transpose(1, 0, 2)  # (N, S·K, 2)
        mu, _ = self._weights
        base = mu * (p_r[None] + _rotate_cs(own, c, s))
        relative = [_rotate_cs(own - own[i], c, s) for _, i in self._slot_masks]
        N = self.n_vehicles
        return ReferenceFrames(
            times=times,
            psi_r=psi_r.reshape(S, K),
            base=base.reshape(N, S, K, 2).transpose(1, 0, 2, 3),
            relative=np.stack(relative).reshape(len(relative), N, S, K, 2).transpose(2, 0, 1, 3, 4)
            if relative
            else np.zeros((S, 0, N, K, 2)),
        )

    def _positions_from(self, frames: ReferenceFrames, positions: FloatArray) -> FloatArray:
        """:meth:`desired_positions_all` from one horizon's frames (``frames.at(s)``):
        (Σ_{i∈N_j}(p_i + R(ψ_r)(p_j − p_i)) + μ_j(p_r + R(ψ_r)p_j)) / (|N_j| + μ_j)."""
        _, count = self._weights
        total = frames.base
        for (present, i), relative in zip(self._slot_masks, frames.relative, strict=True):
            added = total + positions[i]
            added = added + relative
            total = np.where(present, added, total)
        return np.asarray(total / count, dtype=float)

    @functools.cached_property
    def _weights(self) -> tuple[FloatArray, FloatArray]:
        """μ_j and |N_j| + μ_j, shaped (N, 1, 1) for :meth:`_positions_from`."""
        mu = np.asarray(self.mu, dtype=float)[:, None, None]
        count = np.array([len(n) for n in self.neighbors], dtype=float) + mu[:, 0, 0]
        return mu, count[:, None, None]

    @functools.cached_property
    def _slot_masks(self) -> tuple[tuple[npt.NDArray[np.bool_], npt.NDArray[np.intp]], ...]:
        """Per neighbour slot r: which vehicles have an r-th neighbour, and its index."""
        slots = self._neighbor_slots
        return tuple(
            ((slots[:, r] >= 0)[:, None, None], np.maximum(slots[:, r], 0))
            for r in range(slots.shape[1])
        )

    def desired_horizons(
        self, t: float, dt: float, horizon: int, positions: FloatArray
    ) -> DesiredHorizons:
        """Desired poses, speeds and yaw rates of every vehicle over the horizon (Eq. 2,
        4), the speeds saturated to [0, u_max] and the yaw rates to [−ω_max, ω_max].

        Parameters
        ----------
        t
            Current time t_k.
        dt
            Step δt.
        horizon
            M.
        positions
            Believed positions of every vehicle at t_k + mδt for m = 0..M+1,
            shape (N, M+2, 2) (neighbors' shifted broadcasts, Alg. 1 line 1).
        """
        times: FloatArray = t + dt * np.arange(horizon + 2, dtype=np.float64)
        return self.desired_horizons_at(self.reference_frames(times[None]).at(0), dt, positions)

    def desired_horizons_at(
        self, frames: ReferenceFrames, dt: float, positions: FloatArray
    ) -> DesiredHorizons:
        """:meth:`desired_horizons` from the horizon's :meth:`reference_frames` (one row,
        ``.at(s)``), computed ahead for many steps: the same numbers."""
        # Written with few numpy calls (this runs every control step): np.diff as
        # a[1:] − a[:-1], linalg.norm as √(x·x + y·y), the same operations either way.
        horizon = len(frames.times) - 2
        p_d = self._positions_from(frames, positions)  # (N, M+2, 2)
        velocity = (p_d[:, 1:] - p_d[:, :-1]) / dt  # steps 0..M
        vx, vy = velocity[..., 0], velocity[..., 1]
        speed = np.sqrt(vx * vx + vy * vy)
        psi = unwrap_rows(np.where(speed > _STILL, np.arctan2(vy, vx), frames.psi_r[:-1]))
        rate = (psi[:, 1:] - psi[:, :-1]) / dt
        eta_d = np.empty((len(p_d), horizon + 1, 3))
        eta_d[..., :2] = p_d[:, :-1]
        eta_d[..., 2] = psi
        return DesiredHorizons(
            eta_d=eta_d,
            u_d=np.minimum(speed, self.u_max),
            omega_d=np.minimum(np.maximum(rate, -self.omega_max), self.omega_max),
            u_d_peak=speed.max(axis=1),
            omega_d_peak=np.abs(rate).max(axis=1) if horizon else np.zeros(len(p_d)),
        )

    def desired_horizon(
        self, j: int, t: float, dt: float, horizon: int, positions: FloatArray
    ) -> DesiredHorizon:
        """Vehicle ``j``'s part of :meth:`desired_horizons` (same arguments, 0-based ``j``)."""
        return self.desired_horizons(t, dt, horizon, positions).vehicle(j)

    def desired_now(self, t: float, positions: FloatArray) -> FloatArray:
        """Desired positions (N × 2) of all vehicles at time ``t`` from actual positions.

        Used by the metric of Eq. 29: η_jd from Eq. 2 with the actual states.
        """
        return self.desired_positions_all([t], positions[:, None, :])[:, 0]


def unwrap_rows(angles: FloatArray) -> FloatArray:
    """``numpy.unwrap(angles, axis=1)`` (period 2π) with numpy's operations, without
    its generic set-up: the rows of a small array unwrap several times faster."""
    dd = angles[:, 1:] - angles[:, :-1]
    ddmod = np.mod(dd - -np.pi, 2 * np.pi) + -np.pi
    ddmod[(ddmod == -np.pi) & (dd > 0)] = np.pi
    correct = np.where(np.abs(dd) < np.pi, 0.0, ddmod - dd)
    out = np.array(angles, dtype=float)
    out[:, 1:] = angles[:, 1:] + correct.cumsum(axis=1)
    return out


def shift_trajectory(trajectory: FloatArray, n_points: int) -> FloatArray:
    """Shift a broadcast trajectory one step and extend it at constant velocity.

    Parameters
    ----------
    trajectory
        Broadcast prediction (M+1, d) made at the previous step (steps 0..M).
    n_points
        Number of points wanted, starting at the current step.

    Returns
    -------
    numpy.ndarray
        (n_points, d): rows 1.. of ``trajectory``, extrapolated linearly with the last
        step's increment when more points are asked for (Alg. 1 lines 1, 17).
    """
    shifted: FloatArray = shift_trajectories(trajectory[None], n_points)[0]
    return shifted


def shift_trajectories(trajectories: FloatArray, n_points: int) -> FloatArray:
    """:func:`shift_trajectory` of every vehicle's broadcast at once: (N, M+1, d) →
    (N, n_points, d), with the same operations per element."""
    shifted = trajectories[:, 1:]
    if trajectories.shape[1] >= 2:
        step = trajectories[:, -1] - trajectories[:, -2]
    else:
        step = np.zeros_like(trajectories[:, -1])
    if shifted.shape[1] >= n_points:
        return np.array(shifted[:, :n_points], dtype=float)
    ahead = np.arange(1, n_points - shifted.shape[1] + 1)[None, :, None]
    # from the last point of the broadcast (= shifted's last when it has one; a
    # one-point broadcast has no shifted point and is held with its zero step)
    extra = trajectories[:, -1][:, None] + step[:, None] * ahead
    out: FloatArray = np.concatenate([shifted, extra], axis=1, dtype=float)
    return out
