"""Reference path η_r(t): a polyline traversed at constant speed (DESIGN.md §4).

Optionally (``reference.corner_radius`` > 0) every corner becomes a circular arc tangent
to both segments (:mod:`rhc_toolbox.world.geometry`), traversed at the same path speed, so the
reference heading ψ_r is continuous and turns at speed/radius rad/s on the arc.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import ReferenceConfig
from rhc_toolbox.world import geometry

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class _Pieces:
    """The path as alternating lines and arcs, by arc length s."""

    starts: FloatArray  # arc length at the start of every piece
    lengths: FloatArray
    origins: FloatArray  # (n, 2): a line's start point or an arc's centre
    headings: FloatArray  # heading at the start of every piece
    turns: FloatArray  # signed curvature sign·(1/r) of arcs; 0 for lines


@dataclass(frozen=True)
class PolylineReference:
    """Constant-speed traversal of a polyline; ψ_r is the heading of the current segment.

    At a sharp corner (``corner_radius = 0``) the new segment starts (e.g. the square's
    second side covers 40 ≤ t < 80 s). After the last waypoint the reference stays there
    with the last heading.
    """

    waypoints: FloatArray
    speed: float
    corner_radius: float = 0.0

    @classmethod
    def from_config(cls, config: ReferenceConfig) -> PolylineReference:
        """Build from the ``[reference]`` table."""
        return cls(np.asarray(config.waypoints, dtype=float), config.speed, config.corner_radius)

    @functools.cached_property
    def _cumulative(self) -> FloatArray:
        lengths = np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(lengths)])

    @functools.cached_property
    def _segments(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per segment of the polyline: its vector, its length along ``_cumulative``
        (cum[k+1] − cum[k]) and its heading."""
        deltas = self.waypoints[1:] - self.waypoints[:-1]
        cum = self._cumulative
        return deltas, cum[1:] - cum[:-1], np.arctan2(deltas[:, 1], deltas[:, 0])

    @property
    def corner_times(self) -> FloatArray:
        """Times at which the traversal reaches each interior waypoint of the polyline."""
        return np.asarray(self._cumulative[1:-1] / self.speed, dtype=float)

    @property
    def length(self) -> float:
        """Total path length (m), arcs included."""
        if self.corner_radius > 0:
            return float(self._pieces.starts[-1] + self._pieces.lengths[-1])
        return float(self._cumulative[-1])

    def pose(self, times: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Positions (K × 2) and headings ψ_r (K,) at ``times``."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if self.corner_radius > 0:
            return self._rounded_pose(t)
        cum = self._cumulative
        deltas, lengths, segment_headings = self._segments
        s = np.minimum(np.maximum(self.speed * t, 0.0), cum[-1])
        seg = np.minimum(np.maximum(np.searchsorted(cum, s, side="right") - 1, 0), len(cum) - 2)
        frac = (s - cum[seg]) / lengths[seg]
        positions = self.waypoints[seg] + frac[:, None] * deltas[seg]
        headings = segment_headings[seg]
        return positions, headings

    @functools.cached_property
    def _pieces(self) -> _Pieces:
        """Lines between tangent points and the arcs joining them."""
        w = self.waypoints
        r = self.corner_radius
        theta = geometry.turn_angles([tuple(p) for p in w])
        directions = np.diff(w, axis=0)
        directions /= np.linalg.norm(directions, axis=1)[:, None]
        tangent = [0.0, *(r * np.tan(abs(a) / 2) for a in theta), 0.0]
        rows: list[tuple[float, float, FloatArray, float, float]] = []
        s = 0.0
        for k, d in enumerate(directions):
            a = w[k] + tangent[k] * d
            b = w[k + 1] - tangent[k + 1] * d
            heading = float(np.arctan2(d[1], d[0]))
            line = float(np.linalg.norm(b - a))
            rows.append((s, line, a, heading, 0.0))
            s += line
            if k < len(theta) and abs(theta[k]) > 1e-12:
                sign = float(np.sign(theta[k]))
                centre = b + sign * r * np.array([-d[1], d[0]])
                arc = r * abs(theta[k])
                rows.append((s, arc, centre, heading, sign / r))
                s += arc
        starts, lengths, origins, headings, turns = zip(*rows, strict=True)
        return _Pieces(
            np.array(starts), np.array(lengths), np.array(origins), np.array(headings),
            np.array(turns),
        )  # fmt: skip

    def _rounded_pose(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        pieces = self._pieces
        total = pieces.starts[-1] + pieces.lengths[-1]
        s = np.clip(self.speed * t, 0.0, total)
        k = np.clip(np.searchsorted(pieces.starts, s, side="right") - 1, 0, len(pieces.starts) - 1)
        along = s - pieces.starts[k]
        psi0, kappa, origin = pieces.headings[k], pieces.turns[k], pieces.origins[k]
        headings = psi0 + kappa * along
        line = origin + along[:, None] * np.column_stack([np.cos(psi0), np.sin(psi0)])
        sign = np.sign(kappa)
        radius = np.divide(1.0, np.abs(kappa), out=np.zeros_like(kappa), where=kappa != 0)
        arc = origin + (sign * radius)[:, None] * np.column_stack(
            [np.sin(headings), -np.cos(headings)]
        )
        positions = np.where((kappa == 0)[:, None], line, arc)
        return positions, np.arctan2(np.sin(headings), np.cos(headings))
