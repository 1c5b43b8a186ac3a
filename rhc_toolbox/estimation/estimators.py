"""Ocean-current estimators behind one protocol, in filterpy's style.

One estimator runs per vehicle. After every plant step the closed loop calls
``predict(step)`` with what the vehicle knows it did (:class:`StepInput`: the applied
surge speed and yaw rate, its measured heading at the start of the step, δt) and then
``update(z)`` with its new measured pose z = [x, y, ψ] (the scenario's measurement
noise included). A non-finite z is a missing measurement: the step is predict-only and
the loop flags it. The estimate V̂_c = [V_x, V_y] the controllers use is ``current``;
``x`` is the estimator's state and ``P`` its covariance (``None`` without one).

Honesty: what an estimator is given (:class:`EstimatorSetup`, :class:`StepInput`, the
measured pose) holds measurements, inputs and the scenario's published current band,
never the true current. The only estimator that gets the true current is :class:`TruthEstimator`
(the oracle baseline), through its own channel :meth:`TruthEstimator.reveal`, which the
loop calls for instances of exactly that class and nothing else.

This module holds the protocol, the per-vehicle set-up record, ``truth`` and ``none``;
the paper's observer (Eq. 16) is :mod:`rhc_toolbox.estimation.observer`, the Kalman filter
:mod:`rhc_toolbox.estimation.kalman`. Every estimator is registered in
:data:`rhc_toolbox.config.registry.ESTIMATORS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config import registry
from rhc_toolbox.config.options import NoCurrentOptions, TruthOptions
from rhc_toolbox.config.scenario import CurrentBand, MeasurementConfig

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class EstimatorSetup:
    """What one vehicle's estimator may know before a run: no true current.

    Attributes
    ----------
    vehicle
        0-based vehicle index j.
    dt
        Control step δt (s).
    current
        The scenario's ``[current]`` band (its centre V̄, spreads) and the Gauss–Markov
        parameters λ, σ of Eq. 30–31, as every vehicle may know them; the vehicle's own
        drawn mean, the realised current and the true field (``current.kind`` and its
        sub-table) are *not* here: a full ``[current]`` table given here is cut down to
        its band (:attr:`~rhc_toolbox.config.scenario.CurrentBand.band`).
    measurement
        The scenario's measurement noise standard deviations.
    """

    vehicle: int
    dt: float
    current: CurrentBand
    measurement: MeasurementConfig

    def __post_init__(self) -> None:
        object.__setattr__(self, "current", self.current.band)

    @property
    def band_mean(self) -> FloatArray:
        """The band's centre V̄ = speed·(cos, sin)(direction_deg), shape (2,)."""
        a = math.radians(self.current.direction_deg)
        return np.array([self.current.speed * math.cos(a), self.current.speed * math.sin(a)])


@dataclass(frozen=True)
class StepInput:
    """The known control input of one step: what the vehicle applied, and its heading.

    Attributes
    ----------
    u, omega
        Applied surge speed relative to water (m/s) and yaw rate (rad/s), held over
        the step (zero-order hold, DESIGN.md §3).
    heading
        Measured heading ψ at the start of the step (rad).
    dt
        Step length δt (s).
    drift
        A known current over the step (m/s): the forecast's, with a ``[forecast]``
        (the estimators then estimate what the forecast gets wrong), else zero.
    """

    u: float
    omega: float
    heading: float
    dt: float
    drift: tuple[float, float] = (0.0, 0.0)

    def water_velocity(self) -> FloatArray:
        """Mean through-water velocity over the step, (1/δt)∫R(ψ(t))[u, 0]ᵀdt, shape (2,).

        With ψ(t) = ψ + ωt this is u·sinc(ωδt/2)·(cos, sin)(ψ + ωδt/2), exactly the
        displacement the kinematics of Eq. 1 give without current, divided by δt; for
        ω = 0 it is R(ψ)[u, 0]ᵀ.
        """
        half = 0.5 * self.omega * self.dt
        mid = self.heading + half
        scale = self.u * float(np.sinc(half / math.pi))
        return np.array([scale * math.cos(mid), scale * math.sin(mid)])

    def known_velocity(self) -> FloatArray:
        """The velocity the vehicle knows it had over the step: :meth:`water_velocity`
        plus the known ``drift`` (exactly the former when there is none)."""
        water = self.water_velocity()
        if self.drift == (0.0, 0.0):
            return water
        known: FloatArray = water + np.asarray(self.drift, dtype=float)
        return known


@runtime_checkable
class Estimator(Protocol):
    """One vehicle's current estimator (filterpy style).

    Attributes
    ----------
    name
        Registered name (or the custom estimator's own).
    x
        The estimator's state (e.g. V̂_c, or [x, y, V_x, V_y] for the Kalman filter).
    P
        Its covariance, or ``None`` when it keeps none.
    """

    name: str
    x: FloatArray
    P: FloatArray | None

    @property
    def current(self) -> FloatArray:
        """The estimate V̂_c = [V_x, V_y] the controller uses, shape (2,)."""
        ...

    def predict(self, step: StepInput) -> None:
        """Propagate over one step with the known input."""
        ...

    def update(self, z: FloatArray) -> None:
        """Incorporate the measured pose z = [x, y, ψ]; non-finite z: skip (predict only)."""
        ...


def is_missing(z: FloatArray) -> bool:
    """True when the measured pose ``z`` is unusable (any non-finite position entry)."""
    return not bool(np.isfinite(np.asarray(z, dtype=float)[:2]).all())


class TruthEstimator:
    """The oracle: returns the true current. The ideal-estimation baseline.

    It ignores measurements; the loop hands it the true current through
    :meth:`reveal`, its own channel, which no other estimator has.
    """

    name = "truth"

    def __init__(self, setup: EstimatorSetup, options: TruthOptions | None = None) -> None:
        self.options = options or TruthOptions()
        self.setup = setup
        self.x = np.full(2, np.nan)
        self.P: FloatArray | None = None

    @property
    def current(self) -> FloatArray:
        """The last revealed true current."""
        return self.x

    def reveal(self, current_true: FloatArray) -> None:
        """The oracle channel: the vehicle's true current now, shape (2,)."""
        self.x = np.array(current_true, dtype=float)

    def predict(self, step: StepInput) -> None:
        """Nothing to predict: the truth arrives through :meth:`reveal`."""

    def update(self, z: FloatArray) -> None:
        """Measurements are not needed."""


class NoCurrentEstimator:
    """Assumes there is no current: V̂_c = 0 always (the uncompensated baseline)."""

    name = "none"

    def __init__(self, setup: EstimatorSetup, options: NoCurrentOptions | None = None) -> None:
        self.options = options or NoCurrentOptions()
        self.setup = setup
        self.x = np.zeros(2)
        self.P: FloatArray | None = None

    @property
    def current(self) -> FloatArray:
        """Zero."""
        return self.x

    def predict(self, step: StepInput) -> None:
        """Nothing to do."""

    def update(self, z: FloatArray) -> None:
        """Nothing to do."""


def make_estimator(name: str, setup: EstimatorSetup, options: Any = None) -> Estimator:
    """Build registered estimator ``name`` for one vehicle (default options if ``None``)."""
    spec = registry.estimator(name)
    estimator: Estimator = spec.load()(setup, options if options is not None else spec.options())
    return estimator


def available_estimators() -> tuple[str, ...]:
    """Names of the registered estimators."""
    return registry.names(registry.ESTIMATORS)
