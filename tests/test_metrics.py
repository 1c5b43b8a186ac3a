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


WINDOWS = ((40.0, 80.0), (80.0, 120.0), (120.0, 160.0))


def windowed(*intervals: tuple[int, float, float]) -> tuple[int, ...]:
    """collisions_per_window of a 160 s run (δt = 0.2) with pair ``column`` below 2ρ = 1 m
    on each closed interval [start, end] (s)."""
    time = np.round(np.arange(0, 801) * 0.2, 10)
    distances = np.full((len(time), 3), 5.0)
    for column, start, end in intervals:
        distances[(time >= start - 1e-9) & (time <= end + 1e-9), column] = 0.5
    return metrics.collisions_per_window(time, distances, 1.0, WINDOWS)


def test_an_event_across_a_window_edge_counts_once_where_it_starts() -> None:
    assert windowed((0, 79.8, 80.4)) == (1, 0, 0)  # was (1, 1, 0): counted twice
    assert windowed((0, 80.0, 80.4)) == (0, 1, 0)  # starts at the edge: the later window
    assert windowed((0, 119.8, 125.0)) == (0, 1, 0)
    assert windowed((0, 60.0, 130.0)) == (1, 0, 0)  # spans a whole window: still once


def test_two_events_count_in_their_own_windows_and_pairs_separately() -> None:
    # pair 0 across 80 s, pair 1 starting inside [80, 120): two events, two windows
    assert windowed((0, 79.8, 80.4), (1, 80.2, 81.0)) == (1, 1, 0)
    # the same pair leaves and re-enters: a second event, counted where it starts
    assert windowed((0, 79.8, 80.2), (0, 81.0, 81.4)) == (1, 1, 0)


def test_an_event_before_every_window_counts_in_the_first_it_reaches() -> None:
    assert windowed((2, 10.0, 20.0)) == (0, 0, 0)  # meets no window
    assert windowed((2, 39.6, 40.2)) == (1, 0, 0)  # starts before 40 s, reaches [40, 80)
    assert windowed((2, 159.8, 160.0)) == (0, 0, 1)  # the last window is closed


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


def test_held_current_error_of_a_linearly_changing_current() -> None:
    """V_k = a·k: |V_{k+m} − V_k| = |a|m, so the mean over m = 1..M is |a|(M + 1)/2, and
    holding V_k misplaces the horizon's end by δt·|a|·Σ_{m<M} m = δt|a|M(M − 1)/2."""
    from rhc_toolbox.sim.metrics import held_current_error

    a = np.array([0.003, -0.004])  # |a| = 0.005 m/s per step
    K, N, M, dt = 40, 3, 4, 0.2
    V = np.arange(K + 1)[:, None, None] * a[None, None, :] * np.ones((1, N, 1))
    got = held_current_error(V, M, dt)
    assert got["change"] == pytest.approx(0.005 * (M + 1) / 2, rel=1e-12)
    assert got["displacement"] == pytest.approx(dt * 0.005 * M * (M - 1) / 2, rel=1e-12)
    assert (
        held_current_error(np.zeros((3, N, 2)), M, dt)["change"]
        != held_current_error(np.zeros((3, N, 2)), M, dt)["change"]
    )  # NaN: shorter than a horizon
    steady = held_current_error(np.ones((K + 1, N, 2)), M, dt)
    assert steady == {"change": 0.0, "displacement": 0.0}
