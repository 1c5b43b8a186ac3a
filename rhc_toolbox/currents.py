"""Per-vehicle Gauss–Markov ocean current (Eq. 30–31, as pinned in DESIGN.md §3).

V(k+1) = λ V(k) + (1 − λ) V̄ + √(1 − λ²) σ w(k), w ~ N(0, 1), clipped to the band, and
likewise for the direction ψ_c. (The paper prints (1 − λ)λV̄, whose stationary mean is
λV̄; we use (1 − λ)V̄.) Each vehicle's mean is drawn uniformly inside the band
V̄·(1 ± spread), and that band is the clip range.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rhc_toolbox.scenario import CurrentConfig

FloatArray = npt.NDArray[np.float64]


class GaussMarkovCurrent:
    """Independent first-order Gauss–Markov speed and direction for each vehicle.

    Parameters
    ----------
    config
        The ``[current]`` table.
    n_vehicles
        Number of vehicles.
    rng
        Source of the means and of the driving noise.

    Attributes
    ----------
    speed, direction
        Current state per vehicle (m/s, rad), starting at the drawn means.
    """

    def __init__(self, config: CurrentConfig, n_vehicles: int, rng: np.random.Generator) -> None:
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

    def velocity(self) -> FloatArray:
        """Current velocities V_c = [V cos ψ_c, V sin ψ_c] per vehicle, shape (N, 2)."""
        return np.column_stack(
            [self.speed * np.cos(self.direction), self.speed * np.sin(self.direction)]
        )

    def step(self) -> None:
        """Advance one step of Eq. 31 (DESIGN.md form) and clip to the bands."""
        c = self.config
        n = self.speed.size
        w = self._rng.standard_normal((2, n))
        lam_v, lam_a = c.lambda_speed, c.lambda_direction
        self.speed = np.clip(
            lam_v * self.speed
            + (1 - lam_v) * self.speed_mean
            + np.sqrt(1 - lam_v**2) * c.sigma_speed * w[0],
            *self.speed_band,
        )
        self.direction = np.clip(
            lam_a * self.direction
            + (1 - lam_a) * self.direction_mean
            + np.sqrt(1 - lam_a**2) * np.deg2rad(c.sigma_direction_deg) * w[1],
            *self.direction_band,
        )
