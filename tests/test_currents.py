"""The Gauss–Markov current of Eq. 30–31 as pinned in DESIGN.md §3."""

from __future__ import annotations

import dataclasses

import numpy as np

from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.world.currents import GaussMarkovCurrent


def test_current_stays_in_band_and_is_seeded(paper: Scenario) -> None:
    a = GaussMarkovCurrent(paper.current, 4, np.random.default_rng(5))
    b = GaussMarkovCurrent(paper.current, 4, np.random.default_rng(5))
    lo, hi = 0.4 * 0.85, 0.4 * 1.15
    dlo, dhi = np.deg2rad(45 * 0.9), np.deg2rad(45 * 1.1)
    assert np.all((a.speed_mean >= lo) & (a.speed_mean <= hi))
    for _ in range(500):
        a.step()
        b.step()
        assert np.all((a.speed >= lo - 1e-12) & (a.speed <= hi + 1e-12))
        assert np.all((a.direction >= dlo - 1e-12) & (a.direction <= dhi + 1e-12))
    np.testing.assert_array_equal(a.velocity(), b.velocity())
    np.testing.assert_allclose(np.linalg.norm(a.velocity(), axis=1), a.speed)


def test_stationary_mean_is_the_drawn_mean(paper: Scenario) -> None:
    # (1 − λ)V̄ (DESIGN.md) keeps the mean at V̄; the paper's (1 − λ)λV̄ would give λV̄.
    config = dataclasses.replace(
        paper.current, speed_spread=0.5, lambda_speed=0.9, sigma_speed=0.01
    )
    cur = GaussMarkovCurrent(config, 1, np.random.default_rng(0))
    cur.speed = np.array([config.speed * 0.6])
    samples = []
    for k in range(20000):
        cur.step()
        if k > 200:
            samples.append(cur.speed[0])
    assert abs(np.mean(samples) - cur.speed_mean[0]) < 0.002


def test_constant_current_without_noise(paper: Scenario) -> None:
    config = dataclasses.replace(paper.current, speed_spread=0.0, direction_spread=0.0)
    cur = GaussMarkovCurrent(config, 2, np.random.default_rng(0))
    for _ in range(10):
        cur.step()
    v = 0.4 * np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)])
    np.testing.assert_allclose(cur.velocity(), [v, v], atol=1e-15)
