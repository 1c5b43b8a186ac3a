"""A filterpy Kalman filter for one vehicle's ocean current.

State x = [x, y, V_x, V_y] (position and current), measurement z = [x, y] (the
measured position), known control input: the applied surge speed and yaw rate with the
measured heading, through the mean through-water velocity w of the step
(:meth:`~rhc_toolbox.estimation.estimators.StepInput.water_velocity`):

    p_{k+1} = p_k + δt (w_k + V_k)                        (Eq. 1, current held over δt)
    V_{k+1} = F_V V_k + (I − F_V) V̄ + n_k,   n_k ~ N(0, Q_V)

i.e. x_{k+1} = F x_k + B u_k with u_k = [w_k, V̄] and

    F = [[I, δt I], [0, F_V]],   B = [[δt I, 0], [0, I − F_V]],   H = [I, 0].

Linearisation. The current of Eq. 30–31 is a Gauss–Markov process in *speed* and
*direction* (λ_V, σ_V; λ_ψ, σ_ψ). In Cartesian components it is approximated around the
band's centre V̄ (speed ``current.speed`` at ``current.direction_deg``, which every
vehicle may know) with the Jacobian J = ∂(V_x, V_y)/∂(V, ψ_c) = [[cos ψ̄, −V̄ sin ψ̄],
[sin ψ̄, V̄ cos ψ̄]]:

    F_V = J diag(λ_V, λ_ψ) J⁻¹,   Q_V = J diag((1−λ_V²)σ_V², (1−λ_ψ²)σ_ψ²) Jᵀ

(the per-step driving noise of Eq. 31 projected to V_x, V_y; the clipping to the band is
ignored). With ``mean_reversion = false`` F_V = I: a random walk with the same Q_V,
which does not pull a vehicle whose own mean lies elsewhere in the band back to V̄.

Noise. R = max(position_std, floor)² I (floor: ``position_std_floor``, 1 mm by default,
so the noise-free case keeps R positive definite); an explicit ``R`` option replaces it.
Q has Q_V in the current block and, in the position block, the displacement error a
heading-measurement error causes, (δt·u·heading_std)², plus a floor of
(``position_std_floor``·10⁻³)² so P stays positive definite even when every σ is 0; an
explicit ``Q`` option replaces all of it. filterpy's update uses the Joseph form, so P
stays symmetric.

The first finite measurement initialises the position (P_pos = R); the current starts
at V̄ with standard deviation ``initial_current_std``. A non-finite measurement makes
the step predict-only.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from filterpy.kalman import KalmanFilter

from rhc_toolbox.config.options import KalmanOptions
from rhc_toolbox.estimation.estimators import EstimatorSetup, StepInput, is_missing

FloatArray = npt.NDArray[np.float64]


def _matrix(values: tuple[float, ...], size: int) -> FloatArray:
    """A diagonal (``size`` entries) or full (size², row-major) matrix."""
    if len(values) == size:
        return np.diag(np.asarray(values, dtype=float))
    return np.reshape(np.asarray(values, dtype=float), (size, size))


def current_dynamics(setup: EstimatorSetup, mean_reversion: bool) -> tuple[FloatArray, FloatArray]:
    """F_V and Q_V of the linearised Gauss–Markov current (module docstring), each 2 × 2."""
    c = setup.current
    speed, direction = c.speed, math.radians(c.direction_deg)
    cos, sin = math.cos(direction), math.sin(direction)
    q_speed = (1.0 - c.lambda_speed**2) * c.sigma_speed**2
    q_direction = (1.0 - c.lambda_direction**2) * math.radians(c.sigma_direction_deg) ** 2
    J = np.array([[cos, -speed * sin], [sin, speed * cos]])
    Q_V = J @ np.diag([q_speed, q_direction]) @ J.T
    if not mean_reversion:
        return np.eye(2), Q_V
    if speed == 0.0:  # no direction at V̄ = 0: speed reversion in both components
        return c.lambda_speed * np.eye(2), Q_V
    F_V = J @ np.diag([c.lambda_speed, c.lambda_direction]) @ np.linalg.inv(J)
    return F_V, Q_V


class KalmanCurrentEstimator:
    """filterpy ``KalmanFilter`` over [x, y, V_x, V_y] for one vehicle.

    ``x`` (4,) and ``P`` (4 × 4) are the filter's; ``current`` is x[2:].

    Parameters
    ----------
    setup
        The vehicle's set-up: δt, the current band and Gauss–Markov parameters,
        the measurement noise.
    options
        :class:`~rhc_toolbox.config.options.KalmanOptions`.
    """

    name = "kalman"

    def __init__(self, setup: EstimatorSetup, options: KalmanOptions | None = None) -> None:
        self.options = opts = options or KalmanOptions()
        self.setup = setup
        dt = setup.dt
        F_V, self._Q_V = current_dynamics(setup, opts.mean_reversion)
        kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=4)
        kf.F = np.block([[np.eye(2), dt * np.eye(2)], [np.zeros((2, 2)), F_V]])
        kf.B = np.block([[dt * np.eye(2), np.zeros((2, 2))], [np.zeros((2, 2)), np.eye(2) - F_V]])
        kf.H = np.hstack([np.eye(2), np.zeros((2, 2))])
        std = max(setup.measurement.position_std, opts.position_std_floor)
        kf.R = _matrix(opts.R, 2) if opts.R else std**2 * np.eye(2)
        self._explicit_Q = _matrix(opts.Q, 4) if opts.Q else None
        self._q_floor = (1e-3 * opts.position_std_floor) ** 2
        kf.Q = self._process_noise(0.0, dt)
        self.band_mean = setup.band_mean
        kf.x = np.concatenate([np.zeros(2), self.band_mean])
        kf.P = np.diag([1.0, 1.0, opts.initial_current_std**2, opts.initial_current_std**2])
        self.kf = kf
        self._initialised = False

    def _process_noise(self, u: float, dt: float) -> FloatArray:
        """Q for one step with surge speed ``u`` (module docstring)."""
        if self._explicit_Q is not None:
            return self._explicit_Q
        q_pos = (dt * u * self.setup.measurement.heading_std) ** 2 + self._q_floor
        Q = np.zeros((4, 4))
        Q[:2, :2] = q_pos * np.eye(2)
        Q[2:, 2:] = self._Q_V + self._q_floor * np.eye(2)
        return Q

    @property
    def x(self) -> FloatArray:
        """The state [x, y, V_x, V_y]."""
        state: FloatArray = self.kf.x
        return state

    @property
    def P(self) -> FloatArray:
        """The state covariance (4 × 4)."""
        covariance: FloatArray = self.kf.P
        return covariance

    @property
    def current(self) -> FloatArray:
        """V̂_c = x[2:]."""
        return np.array(self.kf.x[2:], dtype=float)

    def predict(self, step: StepInput) -> None:
        """x ← F x + B [w, V̄], P ← F P Fᵀ + Q."""
        u = np.concatenate([step.known_velocity(), self.band_mean])
        self.kf.predict(u=u, Q=self._process_noise(abs(step.u), step.dt))

    def update(self, z: FloatArray) -> None:
        """Measurement update with the measured position z[:2]; non-finite: skipped."""
        if is_missing(z):
            return
        position = np.array(z[:2], dtype=float)
        if not self._initialised:
            self.kf.x[:2] = position
            self.kf.P[:2, :2] = self.kf.R
            self.kf.P[:2, 2:] = 0.0
            self.kf.P[2:, :2] = 0.0
            self._initialised = True
            return
        self.kf.update(position)
