"""The paper's ocean-current observer (Eq. 14–16, as pinned in DESIGN.md §3).

Per vehicle and per step t (δt apart):

    ṽ(t)   = v(t) − (R(ψ)[u, 0]ᵀ + V̂_c(t−1))          (x, y components)
    Ṽ_c(t) = K_c ṽ(t)
    V̂_c(t) = λV̂_c(t−1) + (1−λ)Ṽ_c(t−1) + λK_c ṽ(t)      (Eq. 16, as printed)

The vehicles measure pose only: the measured velocity v(t) is the finite difference of
two consecutive measured positions over δt, (z(t) − z(t−1))/δt, and R(ψ)[u, 0]ᵀ is the
mean through-water velocity over the same step (:meth:`StepInput.water_velocity`:
the measured heading at the step's start advanced by the applied yaw rate), so both
sides of ṽ describe the same interval. The controller's prediction model then holds
V̂_c constant over the horizon.

For a constant current the fixed point is V̂_c = K_c/(1 − λ + K_c)·V_c: a relative bias
of (1 − λ)/(1 − λ + K_c) (:func:`rhc_toolbox.config.options.observer_bias`); the defaults
λ = 0.999, K_c = 0.1 keep it at 0.99 % (under 2 %).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.options import ObserverOptions
from rhc_toolbox.estimation.estimators import EstimatorSetup, StepInput, is_missing

FloatArray = npt.NDArray[np.float64]


class PaperObserver:
    """Eq. 16 for one vehicle; ``x`` is V̂_c, shape (2,); no covariance.

    Starts from V̂_c = 0 and Ṽ_c = 0. A step whose measurement (or the previous one)
    is missing has no measured velocity: it is predict-only (V̂_c held, Ṽ_c kept).

    Parameters
    ----------
    setup
        The vehicle's set-up (δt).
    options
        λ and K_c.
    """

    name = "observer"

    def __init__(self, setup: EstimatorSetup, options: ObserverOptions | None = None) -> None:
        self.options = options or ObserverOptions()
        self.setup = setup
        self.x = np.zeros(2)
        self.P: FloatArray | None = None
        self.innovation_gain = np.zeros(2)  # Ṽ_c(t−1) = K_c ṽ(t−1)
        self._last_position: FloatArray | None = None
        self._water: FloatArray | None = None
        self._dt = setup.dt

    @property
    def current(self) -> FloatArray:
        """V̂_c(t)."""
        return self.x

    @property
    def steady_state_gain(self) -> float:
        """K_c/(1 − λ + K_c): V̂_c/V_c at the fixed point for a constant current."""
        lam, k = self.options.lambda_c, self.options.K_c
        return k / (1.0 - lam + k)

    def predict(self, step: StepInput) -> None:
        """Remember the step's through-water velocity R(ψ)[u, 0]ᵀ (V̂_c is held)."""
        self._water = step.known_velocity()
        self._dt = step.dt

    def update(self, z: FloatArray) -> None:
        """One step of Eq. 16 with the finite-difference velocity ending at ``z``."""
        if is_missing(z):
            self._last_position = None  # the next step has no velocity either
            self._water = None
            return
        position = np.array(z[:2], dtype=float)
        previous, water = self._last_position, self._water
        self._last_position, self._water = position, None
        if previous is None or water is None:
            return
        lam, k = self.options.lambda_c, self.options.K_c
        velocity = (position - previous) / self._dt
        residual = velocity - (water + self.x)  # ṽ(t)
        self.x = lam * self.x + (1.0 - lam) * self.innovation_gain + lam * k * residual
        self.innovation_gain = k * residual
