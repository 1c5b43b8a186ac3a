"""Reference path η_r(t): a polyline traversed at constant speed (DESIGN.md §4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rhc_toolbox.scenario import ReferenceConfig

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PolylineReference:
    """Constant-speed traversal of a polyline; ψ_r is the heading of the current segment.

    At a corner the new segment starts (e.g. the square's second side covers
    40 ≤ t < 80 s). After the last waypoint the reference stays there with the last
    heading.
    """

    waypoints: FloatArray
    speed: float

    @classmethod
    def from_config(cls, config: ReferenceConfig) -> PolylineReference:
        """Build from the ``[reference]`` table."""
        return cls(np.asarray(config.waypoints, dtype=float), config.speed)

    @property
    def _cumulative(self) -> FloatArray:
        lengths = np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(lengths)])

    @property
    def length(self) -> float:
        """Total path length (m)."""
        return float(self._cumulative[-1])

    def pose(self, times: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Positions (K × 2) and headings ψ_r (K,) at ``times``."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        cum = self._cumulative
        s = np.clip(self.speed * t, 0.0, cum[-1])
        seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(cum) - 2)
        start = self.waypoints[seg]
        delta = self.waypoints[seg + 1] - start
        frac = (s - cum[seg]) / (cum[seg + 1] - cum[seg])
        positions = start + frac[:, None] * delta
        headings = np.arctan2(delta[:, 1], delta[:, 0])
        return positions, headings
