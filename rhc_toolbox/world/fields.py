"""Analytic and gridded current fields V_c(x, y, t) (``current.kind``).

Each class implements :class:`rhc_toolbox.world.currents.CurrentField`: one CasADi expression
V_c(xy, t) that the plant samples in every RK4 stage and that :meth:`velocity` evaluates
at the true positions (no per-vehicle parameters: ``n_params = 0``, no internal state).
The controllers' prediction model still holds each vehicle's estimate V̂_c constant
over the horizon; only the plant (and the ``truth`` estimator's channel) sees the field.

- ``double-gyre`` (:class:`DoubleGyreField`): the time-periodic double gyre of Shadden,
  Lekien & Marsden (2005), ψ̂ = sin(π f(x̂, t)) sin(π ŷ), f = a x̂² + b x̂,
  a = ε sin ωt, b = 1 − 2ε sin ωt, ω = 2π/period, on [0, 2] × [0, 1]. The scenario's
  ``domain = [x0, y0, x1, y1]`` maps x̂ = (x − x0)/s_x, ŷ = (y − y0)/s_y with
  s_x = (x1 − x0)/2, s_y = y1 − y0. With the stream function ψ = (U s_y/π) ψ̂ the
  velocity is u = −U sin(πf) cos(πŷ), v = U (s_y/s_x) cos(πf) sin(πŷ) ∂f/∂x̂: the
  amplitude U is a speed in m/s and the field is divergence-free in metres. Outside the
  domain the same formula continues (periodically in ŷ).
- ``vortex`` (:class:`VortexField`): a Lamb–Oseen vortex advected by a uniform drift,
  V = drift + Γ/(2π r²)(1 − exp(−r²/r_c²))·(−(y − c_y), x − c_x), c(t) = centre +
  drift·t. Its swirl speed peaks at r ≈ 1.1209 r_c with 0.6382·Γ/(2π r_c) and is zero
  at the centre (r² + 1e-300 in the denominator keeps it finite there).
- ``grid`` (:class:`GridField`): u, v on a grid (x, y, t) from a netCDF or ``.npz``
  file (:mod:`rhc_toolbox.world.gridfile`), bilinear in space and linear in time
  (``casadi.interpolant(..., 'linear')``). A query outside the grid is clamped to its
  edge inside the expression (CasADi's interpolant would extrapolate linearly); with
  ``edge = "error"`` (the default) :meth:`GridField.velocity` raises
  :class:`~rhc_toolbox.errors.FieldExtentError` when a vehicle is outside the grid's
  space or time extent at a control step, ``"clamp"`` holds the edge values; a vehicle
  where the grid is NaN is an error under both. A grid with one time slice is steady.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import CurrentConfig, DoubleGyreConfig, GridConfig, VortexConfig
from rhc_toolbox.errors import FieldExtentError
from rhc_toolbox.world import gridfile
from rhc_toolbox.world.currents import CurrentField, GaussMarkovField

FloatArray = npt.NDArray[np.float64]
Expr = Any  # casadi.SX | casadi.MX


class ExpressionField:
    """Base of the stateless fields: V_c(xy, t) with no parameters, evaluated through
    a CasADi Function of the same expression the plant uses."""

    n_params = 0

    def __init__(self) -> None:
        self._samplers: dict[int, ca.Function] = {}
        self._n = 0

    def field(self, xy: Expr, t: Expr) -> Expr:
        """V_c (2 × 1) at ``xy`` (2 × 1) and time ``t``; defined by each subclass."""
        raise NotImplementedError

    def expression(self, xy: Expr, t: Expr, theta: Expr) -> Expr:
        """:meth:`field` (θ is empty)."""
        return self.field(xy, t)

    def reset(self, n_vehicles: int, rng: np.random.Generator) -> None:
        """Start a run for ``n_vehicles`` (``rng`` is not used: no randomness)."""
        self._n = n_vehicles

    def parameters(self) -> FloatArray:
        """No parameters: shape (N, 0)."""
        return np.zeros((self._n, 0))

    def _sampler(self, n: int) -> ca.Function:
        """The field as a Function mapped over ``n`` points, built once per ``n``."""
        if n not in self._samplers:
            xy, t = ca.SX.sym("xy", 2), ca.SX.sym("t")
            one = ca.Function("current_field", [xy, t], [self.field(xy, t)])
            self._samplers[n] = one.map(n)
        return self._samplers[n]

    def velocity(self, positions: FloatArray, t: float) -> FloatArray:
        """V_c at ``positions`` (any number of points, (K, 2)) and time ``t``, (K, 2)."""
        points = np.asarray(positions, dtype=float).reshape(-1, 2)
        if len(points) == 0:
            return np.zeros((0, 2))
        out = self._sampler(len(points))(points.T, np.full((1, len(points)), float(t)))
        return np.asarray(out, dtype=float).T.reshape(-1, 2)

    def advance(self) -> None:
        """Nothing to advance: the field depends on time explicitly."""


class DoubleGyreField(ExpressionField):
    """The time-periodic double gyre (module docstring), ``[current.double_gyre]``."""

    def __init__(self, config: DoubleGyreConfig) -> None:
        super().__init__()
        self.config = config

    def field(self, xy: Expr, t: Expr) -> Expr:
        """u = −U sin(πf) cos(πŷ), v = U (s_y/s_x) cos(πf) sin(πŷ) ∂f/∂x̂."""
        c = self.config
        x0, y0, x1, y1 = c.domain
        sx, sy = (x1 - x0) / 2.0, y1 - y0
        xh, yh = (xy[0] - x0) / sx, (xy[1] - y0) / sy
        s = c.epsilon * ca.sin(2.0 * math.pi / c.period * t)
        a, b = s, 1.0 - 2.0 * s
        f = a * xh**2 + b * xh
        dfdx = 2.0 * a * xh + b
        u = -c.amplitude * ca.sin(math.pi * f) * ca.cos(math.pi * yh)
        v = c.amplitude * (sy / sx) * ca.cos(math.pi * f) * ca.sin(math.pi * yh) * dfdx
        return ca.vertcat(u, v)


class VortexField(ExpressionField):
    """A drifting Lamb–Oseen vortex (module docstring), ``[current.vortex]``."""

    def __init__(self, config: VortexConfig) -> None:
        super().__init__()
        self.config = config

    def field(self, xy: Expr, t: Expr) -> Expr:
        """drift + Γ/(2π r²)(1 − exp(−r²/r_c²))·(−(y − c_y), x − c_x)."""
        c = self.config
        rx = xy[0] - (c.centre[0] + c.drift[0] * t)
        ry = xy[1] - (c.centre[1] + c.drift[1] * t)
        r2 = rx**2 + ry**2
        k = c.circulation / (2.0 * math.pi) * (1.0 - ca.exp(-r2 / c.core_radius**2))
        k = k / (r2 + 1e-300)
        return ca.vertcat(c.drift[0] - k * ry, c.drift[1] + k * rx)


class GridField(ExpressionField):
    """A gridded field from a file (module docstring), ``[current.grid]``.

    Parameters
    ----------
    config
        The ``[current.grid]`` table (``file`` already resolved by the loader).
    data
        The grid, if already read (else it is read from ``config.file``).
    """

    def __init__(self, config: GridConfig, data: gridfile.GridData | None = None) -> None:
        super().__init__()
        self.config = config
        self.data = data if data is not None else gridfile.read_grid(config.file)
        d = self.data
        t, u, v = d.t, d.u, d.v
        if t.size == 1:  # steady: two equal slices one second apart
            t, u, v = np.array([t[0], t[0] + 1.0]), np.repeat(u, 2, axis=0), np.repeat(v, 2, axis=0)
        self._t = t
        grid = [d.x.tolist(), d.y.tolist(), t.tolist()]
        # values shaped (t, y, x) in C order: x varies fastest, as CasADi wants the
        # first grid dimension to.
        self._u = ca.interpolant("grid_u", "linear", grid, u.ravel().tolist())
        self._v = ca.interpolant("grid_v", "linear", grid, v.ravel().tolist())

    def field(self, xy: Expr, t: Expr) -> Expr:
        """Bilinear in (x, y), linear in t; queries clamped to the grid's extent."""
        x0, y0, x1, y1 = self.data.extent
        # a steady grid is queried at its one time: the time weight is then exactly 0,
        # so the value is the slice's bit for bit (between its two equal slices the
        # weighting (1 − w)·a + w·a would be off by an ulp at some times)
        time = t if self.data.t.size > 1 else float(self._t[0])
        query = ca.vertcat(
            ca.fmin(ca.fmax(xy[0], x0), x1),
            ca.fmin(ca.fmax(xy[1], y0), y1),
            ca.fmin(ca.fmax(time, float(self._t[0])), float(self._t[-1])),
        )
        return ca.vertcat(self._u(query), self._v(query))

    def velocity(self, positions: FloatArray, t: float) -> FloatArray:
        """V_c at ``positions`` and ``t``; with ``edge = "error"`` every vehicle must be
        inside the grid's extent (and ``t`` inside its times, unless steady). A vehicle
        where the grid has no value (NaN, e.g. land outside the checked region) is an
        error under either policy."""
        if self.config.edge == "error":
            self.check_inside(positions, t)
        out = super().velocity(positions, t)
        bad = ~np.isfinite(out).all(axis=1)
        if bad.any():
            j = int(np.argmax(bad))
            x, y = np.asarray(positions, dtype=float).reshape(-1, 2)[j]
            raise FieldExtentError(
                "current.grid",
                f"vehicle {j + 1} at (x, y) = ({x:.6g}, {y:.6g}) m, t = {t:.6g} s is where "
                f"the grid has no value (NaN); only the used region is checked for NaN at "
                f"load time (current.grid.margin grows it)",
            )
        return out

    def check_inside(self, positions: FloatArray, t: float) -> None:
        """Raise :class:`FieldExtentError` naming the first vehicle outside the grid."""
        d = self.data
        x0, y0, x1, y1 = d.extent
        steady = d.t.size == 1
        for j, (x, y) in enumerate(np.asarray(positions, dtype=float).reshape(-1, 2)):
            inside = x0 <= x <= x1 and y0 <= y <= y1
            if not (inside and (steady or d.t[0] <= t <= d.t[-1])):
                raise FieldExtentError(
                    "current.grid",
                    f"vehicle {j + 1} at (x, y) = ({x:.6g}, {y:.6g}) m, t = {t:.6g} s is "
                    f"outside the grid's extent {d.describe_extent()} (edge = 'error'; "
                    f"edge = 'clamp' holds the edge values)",
                )


def field_of(
    double_gyre: DoubleGyreConfig | None, vortex: VortexConfig | None, grid: GridConfig | None
) -> ExpressionField | None:
    """The analytic or gridded field of whichever sub-table is given (``None``: none is),
    for ``[current]`` and ``[forecast]`` alike."""
    if double_gyre is not None:
        return DoubleGyreField(double_gyre)
    if vortex is not None:
        return VortexField(vortex)
    if grid is not None:
        return GridField(grid)
    return None


def make_field(config: CurrentConfig) -> CurrentField:
    """The field ``config.kind`` selects (not yet reset)."""
    field = field_of(config.double_gyre, config.vortex, config.grid)
    return GaussMarkovField(config) if field is None else field
