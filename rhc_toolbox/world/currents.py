"""Ocean-current fields V_c(x, y, t) and the per-vehicle Gauss–Markov current.

**The field protocol** (:class:`CurrentField`). The plant samples the true current at
the vehicles' true positions *inside every RK4 stage*
(:func:`rhc_toolbox.world.model.rk4_field_step`), so a field is given to the plant as one
CasADi expression V_c(xy, t, θ), where θ are per-vehicle parameters the field updates
between steps. Per run the loop calls ``reset(n_vehicles, rng)``; each control step it
integrates with ``parameters()`` held, then calls ``advance()`` and records
``velocity(positions, t)`` at the new true positions and time (what the ``truth``
estimator gets). The controllers' prediction model is unchanged: it holds each
vehicle's estimate V̂_c constant over the horizon, whatever the field; the estimators
work per vehicle as before.

``current.kind`` selects the field (:func:`rhc_toolbox.world.fields.make_field`):
``gauss-markov`` (here, the default), ``double-gyre``, ``vortex`` and ``grid``
(:mod:`rhc_toolbox.world.fields`).

**Gauss–Markov** (Eq. 30–31, as pinned in DESIGN.md §3): uniform in space, one process
per vehicle, so θ is that vehicle's current [V_x, V_y] and the expression is θ itself:
the plant's RK4 graph is exactly :func:`rhc_toolbox.world.model.rk4_step`'s.

V(k+1) = λ V(k) + (1 − λ) V̄ + √(1 − λ²) σ w(k), w ~ N(0, 1), clipped to the band, and
likewise for the direction ψ_c. (The paper prints (1 − λ)λV̄, whose stationary mean is
λV̄; we use (1 − λ)V̄.) Each vehicle's mean is drawn uniformly inside the band
V̄·(1 ± spread), and that band is the clip range.
"""

from __future__ import annotations

import functools
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import CurrentBand
from rhc_toolbox.world import model

FloatArray = npt.NDArray[np.float64]
Expr = Any  # casadi.SX | casadi.MX


@runtime_checkable
class CurrentField(Protocol):
    """A true current field V_c(x, y, t) for the plant (see the module docstring).

    Attributes
    ----------
    n_params
        Length of the per-vehicle parameter vector θ of :meth:`expression`.
    """

    n_params: int

    def expression(self, xy: Expr, t: Expr, theta: Expr) -> Expr:
        """V_c (2 × 1) at position ``xy`` (2 × 1) and time ``t`` for parameters θ."""
        ...

    def reset(self, n_vehicles: int, rng: np.random.Generator) -> None:
        """Start a run for ``n_vehicles``; ``rng`` is the run's current stream."""
        ...

    def parameters(self) -> FloatArray:
        """Every vehicle's θ for the coming plant step, shape (N, n_params)."""
        ...

    def velocity(self, positions: FloatArray, t: float) -> FloatArray:
        """V_c at the vehicles' ``positions`` (N, 2) and time ``t``, shape (N, 2).

        Raises
        ------
        FieldExtentError
            When a field with edges (a grid with ``edge = "error"``) is sampled outside.
        """
        ...

    def advance(self) -> None:
        """Move the field's internal state one control step (after the plant step)."""
        ...


def plant_step(field: CurrentField, dt: float, n_vehicles: int) -> ca.Function:
    """The plant step through ``field``: (η 3×N, inputs 2×N, θ n×N, t 1×N) → η⁺ 3×N
    (:func:`rhc_toolbox.world.model.field_step_function`)."""
    return model.field_step_function(dt, n_vehicles, field.expression, field.n_params)


class GaussMarkovField:
    """``kind = "gauss-markov"``: a :class:`GaussMarkovCurrent` per run, θ = V_c.

    Parameters
    ----------
    config
        The ``[current]`` band (any :class:`~rhc_toolbox.config.scenario.CurrentConfig` too).
    """

    n_params = 2

    def __init__(self, config: CurrentBand) -> None:
        self.config = config
        self._process: GaussMarkovCurrent | None = None

    @property
    def process(self) -> GaussMarkovCurrent:
        """This run's process (after :meth:`reset`)."""
        if self._process is None:
            raise RuntimeError("call reset(n_vehicles, rng) first")
        return self._process

    def expression(self, xy: Expr, t: Expr, theta: Expr) -> Expr:
        """θ itself: the current is uniform in space and held over the step."""
        return theta

    def reset(self, n_vehicles: int, rng: np.random.Generator) -> None:
        """Draw each vehicle's means from ``rng`` (as :class:`GaussMarkovCurrent` does)."""
        self._process = GaussMarkovCurrent(self.config, n_vehicles, rng)

    def parameters(self) -> FloatArray:
        """Every vehicle's current [V_x, V_y], shape (N, 2)."""
        return self.process.velocity()

    def velocity(self, positions: FloatArray, t: float) -> FloatArray:
        """Every vehicle's own current, wherever it is, shape (N, 2)."""
        return self.process.velocity()

    def advance(self) -> None:
        """One step of Eq. 31."""
        self.process.step()


class GaussMarkovCurrent:
    """Independent first-order Gauss–Markov speed and direction for each vehicle.

    Parameters
    ----------
    config
        The ``[current]`` band (any :class:`~rhc_toolbox.config.scenario.CurrentConfig` too).
    n_vehicles
        Number of vehicles.
    rng
        Source of the means and of the driving noise.

    Attributes
    ----------
    speed, direction
        Current state per vehicle (m/s, rad), starting at the drawn means.
    """

    def __init__(self, config: CurrentBand, n_vehicles: int, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        v, dv = config.speed, config.speed_spread
        a, da = np.deg2rad(config.direction_deg), config.direction_spread
        self.speed_band = (v * (1 - dv), v * (1 + dv))
        self.direction_band = (min(a * (1 - da), a * (1 + da)), max(a * (1 - da), a * (1 + da)))
        self.speed_mean = rng.uniform(*self.speed_band, size=n_vehicles)
        self.direction_mean = rng.uniform(*self.direction_band, size=n_vehicles)
        self.speed = self.speed_mean.copy()
        self.direction = self.direction_mean.copy()
        self._velocity: tuple[FloatArray, FloatArray, FloatArray] | None = None

    @functools.cached_property
    def _noise_scales(self) -> tuple[float, float]:
        """√(1 − λ²)σ of speed and direction (Eq. 31), as the step multiplies them."""
        c = self.config
        return (
            float(np.sqrt(1 - c.lambda_speed**2) * c.sigma_speed),
            float(np.sqrt(1 - c.lambda_direction**2) * np.deg2rad(c.sigma_direction_deg)),
        )

    def velocity(self) -> FloatArray:
        """Current velocities V_c = [V cos ψ_c, V sin ψ_c] per vehicle, shape (N, 2).

        Computed once per state — per pair of ``speed`` and ``direction`` arrays, which
        :meth:`step` replaces (the loop asks twice per step) — and returned as a copy.
        """
        cached = self._velocity
        if cached is None or cached[0] is not self.speed or cached[1] is not self.direction:
            out = np.empty((self.speed.size, 2))
            np.multiply(self.speed, np.cos(self.direction), out=out[:, 0])
            np.multiply(self.speed, np.sin(self.direction), out=out[:, 1])
            cached = self._velocity = (self.speed, self.direction, out)
        return cached[2].copy()

    def step(self) -> None:
        """Advance one step of Eq. 31 (DESIGN.md form) and clip to the bands."""
        c = self.config
        w = self._rng.standard_normal((2, self.speed.size))
        lam_v, lam_a = c.lambda_speed, c.lambda_direction
        scale_v, scale_a = self._noise_scales
        speed = lam_v * self.speed + (1 - lam_v) * self.speed_mean + scale_v * w[0]
        direction = lam_a * self.direction + (1 - lam_a) * self.direction_mean + scale_a * w[1]
        # clipped to the bands (np.minimum/np.maximum: np.clip's wrapper costs 3 µs a call)
        self.speed = np.minimum(np.maximum(speed, self.speed_band[0]), self.speed_band[1])
        self.direction = np.minimum(
            np.maximum(direction, self.direction_band[0]), self.direction_band[1]
        )
