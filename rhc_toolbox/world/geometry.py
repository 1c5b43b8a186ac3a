"""Plane geometry of polyline corners rounded by tangent arcs (``reference.corner_radius``).

A corner at waypoint W_i, between unit directions d_in and d_out that turn by the signed
angle θ_i, becomes a circular arc of radius r tangent to both segments: the tangent
points lie r·tan(|θ_i|/2) before and after W_i, and the arc is r·|θ_i| long. Pure
functions on the lowest floor, shared by the scenario validator and the reference path.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

Point = tuple[float, float]


def turn_angles(waypoints: Sequence[Point]) -> list[float]:
    """Signed turn angle θ_i ∈ (−π, π] at every interior waypoint (left turns positive)."""
    angles = []
    for a, b, c in zip(waypoints[:-2], waypoints[1:-1], waypoints[2:], strict=True):
        d_in = (b[0] - a[0], b[1] - a[1])
        d_out = (c[0] - b[0], c[1] - b[1])
        cross = d_in[0] * d_out[1] - d_in[1] * d_out[0]
        dot = d_in[0] * d_out[0] + d_in[1] * d_out[1]
        angles.append(math.atan2(cross, dot))
    return angles


def tangent_factors(waypoints: Sequence[Point]) -> list[float]:
    """tan(|θ_i|/2) per interior waypoint: a corner's tangent length per metre of radius
    (∞ for a full reversal, where no arc fits)."""
    factors = []
    for theta in turn_angles(waypoints):
        half = abs(theta) / 2
        factors.append(math.inf if half >= math.pi / 2 - 1e-12 else math.tan(half))
    return factors


def max_corner_radius(waypoints: Sequence[Point]) -> float:
    """The largest radius whose tangent arcs fit every segment.

    Segment k joins waypoints k and k+1; its corners take r·(τ_k + τ_{k+1}) of its
    length (τ = 0 at the two ends of the path), which must not exceed it. Infinite when
    the path has no corner.
    """
    tau = [0.0, *tangent_factors(waypoints), 0.0]
    best = math.inf
    for k, (a, b) in enumerate(itertools.pairwise(waypoints)):
        used = tau[k] + tau[k + 1]
        if used > 0:
            best = min(best, math.hypot(b[0] - a[0], b[1] - a[1]) / used)
    return best
