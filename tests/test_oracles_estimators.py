"""Estimator paths the first mutation run on ``rhc_toolbox/estimation`` left unjudged
(issue 26): each test checks a closed form or a hand-computed step, not recorded runs.

- The Kalman filter with explicit ``Q`` and ``R`` options (diagonal and full, row-major)
  uses exactly those matrices;
- its current dynamics at a band speed of zero (the forecast's error model: the prior
  mean is zero there) revert both components with λ_V;
- the paper's observer after a missing measurement: that step and the next are
  predict-only (no velocity can be formed across the gap), the step after follows
  Eq. 16 by hand.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rhc_toolbox.config.options import KalmanOptions, ObserverOptions
from rhc_toolbox.config.scenario import CurrentBand, MeasurementConfig
from rhc_toolbox.estimation.estimators import EstimatorSetup, StepInput
from rhc_toolbox.estimation.kalman import KalmanCurrentEstimator, current_dynamics
from rhc_toolbox.estimation.observer import PaperObserver

BAND = CurrentBand(
    speed=0.35,
    speed_spread=0.15,
    direction_deg=30.0,
    direction_spread=0.1,
    lambda_speed=0.95,
    lambda_direction=0.8,
    sigma_speed=0.02,
    sigma_direction_deg=3.0,
)
NOISE = MeasurementConfig(position_std=0.05, heading_std=0.01)


def setup(band: CurrentBand = BAND) -> EstimatorSetup:
    return EstimatorSetup(0, 0.25, band, NOISE)


def test_explicit_diagonal_and_full_kalman_matrices_are_used_as_given() -> None:
    """``R`` with 2 entries is diag(R); ``Q`` with 16 is the row-major 4 × 4 matrix, used
    by every predict (P ← FPFᵀ + Q, checked by hand from the filter's own F)."""
    Q = np.arange(1.0, 17.0).reshape(4, 4) * 1e-4
    Q = Q @ Q.T + np.diag([1e-5, 2e-5, 3e-5, 4e-5])  # positive definite, entries unalike
    options = KalmanOptions(R=(0.003, 0.007), Q=tuple(Q.ravel()))
    kf = KalmanCurrentEstimator(setup(), options)
    np.testing.assert_array_equal(kf.kf.R, np.diag([0.003, 0.007]))
    kf.update(np.array([1.0, 2.0, 0.3]))
    P0, F = kf.P.copy(), kf.kf.F.copy()
    kf.predict(StepInput(0.8, 0.1, 0.3, 0.25))
    np.testing.assert_allclose(kf.P, F @ P0 @ F.T + Q, rtol=0, atol=1e-15)
    full_R = (0.004, 0.001, 0.001, 0.009)
    kf_full = KalmanCurrentEstimator(setup(), KalmanOptions(R=full_R))
    np.testing.assert_array_equal(kf_full.kf.R, np.array([[0.004, 0.001], [0.001, 0.009]]))


def test_current_dynamics_at_zero_band_speed_revert_both_components() -> None:
    """V̄ = 0 has no direction: F_V = λ_V·I (2 × 2); Q_V is then diag(q_V, 0) rotated by
    the band's direction, q_V = (1 − λ_V²)σ_V² (the direction's noise carries no speed)."""
    still = dataclasses.replace(BAND, speed=0.0)
    F_V, Q_V = current_dynamics(setup(still), mean_reversion=True)
    np.testing.assert_array_equal(F_V, 0.95 * np.eye(2))
    q = (1 - 0.95**2) * 0.02**2
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    np.testing.assert_allclose(Q_V, q * np.array([[c * c, c * s], [c * s, s * s]]), atol=1e-18)
    # the non-zero speed takes the other branch: F_V = J diag(λ_V, λ_ψ) J⁻¹ ≠ λ_V I
    F_moving, _ = current_dynamics(setup(), mean_reversion=True)
    assert not np.allclose(F_moving, 0.95 * np.eye(2))
    assert sorted(np.linalg.eigvals(F_moving).real) == pytest.approx([0.8, 0.95], abs=1e-12)


def test_the_observer_is_predict_only_across_a_missing_measurement() -> None:
    """A missing measurement (NaN) keeps V̂_c; the next measurement has no previous
    position to difference against, so it only restarts the chain; the one after is
    Eq. 16 again, ṽ = (z₄ − z₃)/δt − (water + V̂), V̂ ← λV̂ + (1 − λ)Ṽ + λK_c ṽ, with Ṽ the
    last innovation gain K_c ṽ₁ kept across the gap, computed here."""
    lam, K = 0.9, 0.5
    obs = PaperObserver(setup(), ObserverOptions(lambda_c=lam, K_c=K))
    dt = 0.25
    step = StepInput(1.0, 0.0, 0.0, dt)  # water velocity (1, 0)
    z0 = np.array([0.0, 0.0, 0.0])
    obs.update(z0)
    obs.predict(step)
    z1 = np.array([0.3, 0.05, 0.0])  # moved (1.2, 0.2) m/s: current (0.2, 0.2)
    obs.update(z1)
    residual = (z1[:2] - z0[:2]) / dt - np.array([1.0, 0.0])
    x1 = lam * 0.0 + (1 - lam) * 0.0 + lam * K * residual
    np.testing.assert_allclose(obs.current, x1, atol=1e-15)
    gain1 = K * residual
    obs.predict(step)
    obs.update(np.array([np.nan, np.nan, np.nan]))  # missing: predict-only
    np.testing.assert_allclose(obs.current, x1, atol=0)
    obs.predict(step)
    z3 = np.array([0.9, 0.15, 0.0])
    obs.update(z3)  # no previous position: nothing to difference
    np.testing.assert_allclose(obs.current, x1, atol=0)
    obs.predict(step)
    z4 = np.array([1.2, 0.2, 0.0])
    obs.update(z4)
    residual4 = (z4[:2] - z3[:2]) / dt - (np.array([1.0, 0.0]) + x1)
    x4 = lam * x1 + (1 - lam) * gain1 + lam * K * residual4
    np.testing.assert_allclose(obs.current, x4, atol=1e-15)


def test_a_negative_current_direction_keeps_its_band_ordered() -> None:
    """ψ̄ < 0: the band direction·(1 ± spread) runs from ψ̄(1 + spread) up to
    ψ̄(1 − spread) (−44° to −36° for −40° ± 10 %); the drawn means and every clipped state
    stay inside it, and the velocity is V(cos ψ, sin ψ) of the state."""
    from rhc_toolbox.world.currents import GaussMarkovCurrent

    band = dataclasses.replace(BAND, direction_deg=-40.0, sigma_direction_deg=30.0)
    current = GaussMarkovCurrent(band, 200, np.random.default_rng(5))
    low, high = current.direction_band
    assert low == pytest.approx(math.radians(-44.0), abs=1e-15)
    assert high == pytest.approx(math.radians(-36.0), abs=1e-15)
    assert np.all((low <= current.direction_mean) & (current.direction_mean <= high))
    for _ in range(20):
        current.step()
        assert np.all((low <= current.direction) & (current.direction <= high))
    V = current.velocity()
    np.testing.assert_allclose(V[:, 0], current.speed * np.cos(current.direction), atol=0)
    np.testing.assert_allclose(V[:, 1], current.speed * np.sin(current.direction), atol=0)
