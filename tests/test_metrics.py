"""Eq. 29, collision windows and events, p_ca, solve-time statistics."""

from __future__ import annotations

import numpy as np
import pytest

from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.sim import metrics
from rhc_toolbox.world.formation import Formation
from rhc_toolbox.world.reference import PolylineReference


@pytest.fixture()
def formation(paper: Scenario) -> Formation:
    return Formation.from_config(paper.formation, PolylineReference.from_config(paper.reference))


def test_error_is_zero_in_exact_formation_and_known_offset(formation: Formation) -> None:
    time = np.array([10.0, 30.0])
    p_r, _ = formation.reference.pose(time)
    exact = p_r[:, None, :] + formation.pattern_offsets[0][None]
    states = np.concatenate([exact, np.full((2, 4, 1), 0.3)], axis=2)
    np.testing.assert_allclose(metrics.tracking_errors(formation, time, states), 0.0, atol=1e-12)
    # vehicle 1 (no neighbours) displaced by 1 m; vehicles 2, 3 see it through Eq. 2 (half)
    moved = states.copy()
    moved[:, 0, 1] += 1.0
    e = metrics.tracking_errors(formation, time, moved)
    # e² = (1/4)·0.2·(1 + 0.25 + 0.25 + 0) → vehicle 4's neighbour 2 sits where desired
    expected = np.sqrt(0.25 * 0.2 * (1.0 + 0.25 + 0.25))
    np.testing.assert_allclose(e, expected, atol=1e-12)


def test_collision_windows_and_events() -> None:
    time = np.arange(0.0, 160.2, 0.2)
    distances = np.full((len(time), 2), 5.0)
    distances[(time > 85) & (time < 86), 1] = 0.8
    distances[(time >= 159.9), 0] = 0.5  # at the very end: inside the closed last window
    windows = ((40.0, 80.0), (80.0, 120.0), (120.0, 160.0))
    assert metrics.collisions_per_window(time, distances, 1.0, windows) == (0, 1, 1)
    events = metrics.collision_events(time, distances, 1.0, [(0, 1), (0, 2)])
    assert [(e.pair, e.min_distance) for e in events] == [((0, 2), 0.8), ((0, 1), 0.5)]
    assert events[0].start > 85 and events[0].end < 86
    assert events[0].to_dict()["pair"] == [1, 3]


def test_success_rate_matches_paper_table1() -> None:
    assert metrics.success_rate(15, 90) == pytest.approx(83.333, abs=1e-3)
    assert metrics.success_rate(2, 90) == pytest.approx(97.8, abs=0.05)


def test_pairwise_distances_and_stats() -> None:
    states = np.array([[[0, 0, 0], [3, 4, 0], [0, 1, 0]]], dtype=float)
    np.testing.assert_allclose(metrics.pairwise_distances(states), [[5.0, 1.0, np.hypot(3, 3)]])
    stats = metrics.solve_time_stats(np.array([0.001, 0.002, 0.003]))
    assert stats["median"] == pytest.approx(2.0) and stats["max"] == pytest.approx(3.0)
    t = np.arange(0, 10.0, 1.0)
    assert metrics.steady_error(t, t.copy(), 3.0) == pytest.approx(8.0)  # (T − 3, T]
