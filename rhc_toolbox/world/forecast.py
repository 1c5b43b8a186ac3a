"""A forecast of the current field for the controllers' prediction model (``[forecast]``).

The paper's controllers hold their estimate V̂_c constant over the horizon. With a
forecast F the prediction samples it along the predicted trajectory instead (issue 25,
part 1; :class:`rhc_toolbox.control.problem.RHCProblem` builds it into the one symbolic
problem, so every backend uses it):

    V̂_c(p^m, t_k + mδt) = F(p^m, t_k + mδt) + ĉ,

ĉ the vehicle's estimate of the forecast's error (the nowcast correction; zero with
``estimator.name = "none"``). The forecast is

    F(p, t) = a · R(φ) · F₀(p, t + τ) + e(p),

with F₀ the base field (the scenario's own field for ``kind = "truth"``, or the
forecast's own analytic field or grid file; box-smoothed over ``smoothing`` metres when
> 0, :func:`box_smoothed`), a the amplitude, φ the direction and τ the phase (time)
error, and e a spatially correlated error drawn for every issued forecast:
K random Fourier modes (Rahimi & Recht 2007) of a Gaussian process with squared-
exponential covariance σ² exp(−|Δp|²/(2ℓ²)) per component,

    e(p) = σ √(2/K) Σ_k a_k cos(κ_kᵀ p + β_k),  κ_k ~ N(0, I/ℓ²), β_k ~ U[0, 2π),
    a_k ~ N(0, I₂),

so E[e_x²] = E[e_y²] = σ² at every point (exactly, for any K) and the correlation
between points falls off over ℓ. Its coefficients are the forecast's parameters θ
(5K numbers: κ_x, κ_y, β, a_x, a_y), passed to the problem at every step; a new
forecast (``refresh`` > 0 s) is a new draw from the run's own stream.

:class:`Forecast` is the model (expressions, numerical samples, a speed bound);
:class:`ForecastRun` is one run's sequence of issued forecasts.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import ForecastConfig, Scenario
from rhc_toolbox.world.fields import ExpressionField, GridField, field_of

FloatArray = npt.NDArray[np.float64]
Expr = Any  # casadi.SX | casadi.MX


def resolve_forecast(scenario: Scenario) -> ForecastConfig | None:
    """The scenario's forecast with ``kind = "truth"`` replaced by its current field's
    kind and sub-table; ``None`` without a forecast (the paper's prediction)."""
    f = scenario.forecast
    if not f.enabled:
        return None
    if f.kind != "truth":
        return f
    c = scenario.current
    return dataclasses.replace(
        f, kind=c.kind, double_gyre=c.double_gyre, vortex=c.vortex, grid=c.grid
    )


def base_field(config: ForecastConfig) -> ExpressionField:
    """F₀ of a resolved forecast: its analytic field or grid."""
    field = field_of(config.double_gyre, config.vortex, config.grid)
    if field is None:
        raise ValueError(f"forecast.kind {config.kind!r} has no field (resolve 'truth' first)")
    return field


def box_smoothed(field: Callable[[Expr, Expr], Expr], xy: Expr, t: Expr, width: float) -> Expr:
    """The mean of ``field`` over the 3 × 3 points p + (L/2)(i, j), i, j ∈ {−1, 0, 1}: a
    box filter of width ≈ L. A field linear in space is unchanged; a wave cos(kx) is
    scaled by (1 + 2 cos(kL/2))/3, so features narrower than about L are lost."""
    h = 0.5 * width
    total = 0
    for i in (-1, 0, 1):
        for j in (-1, 0, 1):
            total = total + field(xy + ca.DM([i * h, j * h]), t)
    return total / 9.0


class Forecast:
    """The forecast model F(p, t; θ) of a resolved ``[forecast]`` (module docstring).

    Parameters
    ----------
    config
        A forecast with its own field (:func:`resolve_forecast`).

    Attributes
    ----------
    n_params
        Length of θ: 5K with a generated error (``error_speed`` > 0), else 0.
    """

    def __init__(self, config: ForecastConfig) -> None:
        self.config = config
        self.base = base_field(config)
        self.modes = config.error_modes if config.error_speed > 0 else 0
        self.n_params = 5 * self.modes
        self._samplers: dict[int, ca.Function] = {}

    def expression(self, xy: Expr, t: Expr, theta: Expr) -> Expr:
        """F (2 × 1) at ``xy`` (2 × 1) and time ``t`` for the error coefficients θ.

        Terms at their neutral values (a = 1, φ = 0, τ = 0, σ = 0) are left out of the
        graph, so a perfect forecast costs what its base field costs."""
        c = self.config
        at = t + c.time_offset if c.time_offset else t
        v = (
            box_smoothed(self.base.field, xy, at, c.smoothing)
            if c.smoothing
            else self.base.field(xy, at)
        )
        if c.rotation_deg:
            phi = math.radians(c.rotation_deg)
            cos, sin = math.cos(phi), math.sin(phi)
            v = ca.vertcat(cos * v[0] - sin * v[1], sin * v[0] + cos * v[1])
        if c.amplitude != 1.0:
            v = c.amplitude * v
        if self.modes:
            K = self.modes
            kx, ky, beta, ax, ay = (theta[i * K : (i + 1) * K] for i in range(5))
            phase = ca.cos(kx * xy[0] + ky * xy[1] + beta)
            scale = c.error_speed * math.sqrt(2.0 / K)
            v = v + scale * ca.vertcat(ca.dot(ax, phase), ca.dot(ay, phase))
        return v

    def draw(self, rng: np.random.Generator) -> FloatArray:
        """θ of one issued forecast: κ ~ N(0, I/ℓ²), β ~ U[0, 2π), a ~ N(0, I₂),
        stacked [κ_x, κ_y, β, a_x, a_y] (empty without a generated error)."""
        K = self.modes
        if not K:
            return np.zeros(0)
        kappa = rng.standard_normal((2, K)) / self.config.error_length
        beta = rng.uniform(0.0, 2.0 * math.pi, K)
        a = rng.standard_normal((2, K))
        return np.concatenate([kappa[0], kappa[1], beta, a[0], a[1]])

    @functools.cached_property
    def base_peak(self) -> float:
        """A bound of |F₀| (m/s): the analytic field's bound, or the grid's largest speed."""
        c = self.config
        if c.double_gyre is not None:
            return c.double_gyre.peak_speed
        if c.vortex is not None:
            return c.vortex.peak_speed
        assert isinstance(self.base, GridField)
        data = self.base.data
        return float(np.nanmax(np.hypot(data.u, data.v)))

    def bound(self, theta: FloatArray) -> float:
        """A bound of |F(p, t; θ)| (m/s): a·|F₀|max + σ√(2/K)Σ_k|a_k| (for the exact
        pruning of :mod:`rhc_toolbox.control.reach`). It holds everywhere for a vortex
        and a grid (queries are clamped to the grid), but for a double gyre only on its
        ``domain``: its formula continues outside, where with ε > 0 the y velocity grows
        with |x̂| (the peak speed is a bound on the domain), so the pruning is exact only
        while the predicted positions stay inside it."""
        top = self.config.amplitude * self.base_peak
        K = self.modes
        if K:
            a = np.asarray(theta, dtype=float)[3 * K :].reshape(2, K)
            top += self.config.error_speed * math.sqrt(2.0 / K) * float(np.hypot(*a).sum())
        return top

    def _sampler(self, n: int) -> ca.Function:
        """F as a Function mapped over ``n`` points, built once per ``n``."""
        if n not in self._samplers:
            xy, t = ca.SX.sym("xy", 2), ca.SX.sym("t")
            theta = ca.SX.sym("theta", self.n_params)
            one = ca.Function("forecast", [xy, t, theta], [self.expression(xy, t, theta)])
            self._samplers[n] = one.map(n)
        return self._samplers[n]

    def velocity(self, positions: FloatArray, t: float, theta: FloatArray) -> FloatArray:
        """F at ``positions`` (K, 2) and time ``t``, shape (K, 2)."""
        points = np.asarray(positions, dtype=float).reshape(-1, 2)
        if len(points) == 0:
            return np.zeros((0, 2))
        n = len(points)
        thetas = np.repeat(np.asarray(theta, dtype=float).reshape(-1, 1), n, axis=1)
        out = self._sampler(n)(points.T, np.full((1, n), float(t)), thetas)
        return np.asarray(out, dtype=float).T.reshape(-1, 2)


class ForecastRun:
    """The forecasts issued over one run: a new θ every ``refresh`` seconds (one per run
    when ``refresh = 0``), drawn in order from the run's forecast stream.

    Parameters
    ----------
    forecast
        The model.
    dt
        Control step δt (s).
    """

    def __init__(self, forecast: Forecast, dt: float) -> None:
        self.forecast = forecast
        self.dt = dt
        self._rng = np.random.default_rng(0)
        self._issued: list[FloatArray] = []

    def reset(self, rng: np.random.Generator) -> None:
        """Start a run: forecasts are drawn from ``rng`` as they are issued."""
        self._rng = rng
        self._issued = []

    def issue(self, k: int) -> int:
        """Index of the forecast in force at control step ``k`` (floor(kδt/refresh))."""
        refresh = self.forecast.config.refresh
        return math.floor(k * self.dt / refresh + 1e-9) if refresh > 0 else 0

    def theta(self, k: int) -> FloatArray:
        """θ of the forecast in force at step ``k`` (drawn when first needed)."""
        i = self.issue(k)
        while len(self._issued) <= i:
            self._issued.append(self.forecast.draw(self._rng))
        return self._issued[i]

    def velocity(self, positions: FloatArray, t: float, k: int) -> FloatArray:
        """The forecast in force at step ``k`` at ``positions`` (K, 2) and time ``t``."""
        return self.forecast.velocity(positions, t, self.theta(k))
