"""Metrics on tiny hand-made arrays: every expected number is worked out by hand.

Issue 26. Oracles for :mod:`rhc_toolbox.sim.metrics`: the estimation RMSE, the input
variation, collision windows with events exactly on the window edges (40/80/120/160 s)
and distances exactly at the threshold (a collision is strictly below 2ρ, DESIGN.md §3),
Eq. 29 at two times with different errors, the steady-state window's open lower end,
the solve-time statistics and the held-current error at its length boundary. The
arrays are a few entries long with axes of different lengths (K ≠ N ≠ 2), so that a
sum or mean over the wrong axis changes the answer.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from rhc_toolbox.config.scenario import (
    FormationConfig,
    GraphConfig,
    ReferenceConfig,
    Scenario,
    ScheduleEntry,
)
from rhc_toolbox.sim import metrics
from rhc_toolbox.world.formation import Formation
from rhc_toolbox.world.reference import PolylineReference

WINDOWS = ((40.0, 80.0), (80.0, 120.0), (120.0, 160.0))


# --- current_rmse --------------------------------------------------------------------


def test_current_rmse_by_hand_with_a_missing_step() -> None:
    """RMSE_j = √(mean_k |V̂_c(k) − V_c(k)|²) over the finite steps, K = 4, N = 3.

    Errors (estimate − true) per vehicle and step, the true current nonzero:
    vehicle 0: (3, 4), (0, 0), (1, 0), (0, −2) → |·|² = 25, 0, 1, 4 → √(30/4);
    vehicle 1: (0, 1), NaN, (−2, 0), (0, 0) → 1, missing, 4, 0 → √(5/3);
    vehicle 2: (1, 1) at every step → √2.
    """
    true = np.array([[0.5, -0.25], [0.1, 0.2], [1.0, 1.0]])[None] * np.ones((4, 1, 1))
    error = np.array(
        [
            [[3.0, 4.0], [0.0, 1.0], [1.0, 1.0]],
            [[0.0, 0.0], [np.nan, np.nan], [1.0, 1.0]],
            [[1.0, 0.0], [-2.0, 0.0], [1.0, 1.0]],
            [[0.0, -2.0], [0.0, 0.0], [1.0, 1.0]],
        ]
    )
    got = metrics.current_rmse(true + error, true)
    assert got.shape == (3,) and got.dtype == np.float64
    np.testing.assert_allclose(got, [math.sqrt(30 / 4), math.sqrt(5 / 3), math.sqrt(2.0)])


def test_current_rmse_of_a_vehicle_never_estimated_is_nan_silently() -> None:
    """A vehicle with no finite estimate has no RMSE: NaN (0 of 0 steps), without a
    numpy RuntimeWarning; the other vehicle's is unaffected: |(0.6, 0.8)| = 1."""
    true = np.zeros((2, 2, 2))
    estimate = np.array([[[np.nan, np.nan], [0.6, 0.8]], [[np.inf, 0.0], [0.6, 0.8]]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = metrics.current_rmse(estimate, true)
    assert math.isnan(got[0]) and got[1] == pytest.approx(1.0, rel=1e-15)


# --- input_variation -----------------------------------------------------------------


def test_input_variation_by_hand() -> None:
    """Σ_k |u_{k+1} − u_k| and Σ_k |ω_{k+1} − ω_k| per vehicle, then the mean over the
    vehicles; 4 steps, 3 vehicles:

    vehicle 0: u 1, 2, 0, 0 → 1 + 2 + 0 = 3;      ω 0, 0.5, 0.5, 0 → 0.5 + 0.5 = 1.0
    vehicle 1: u 0, 0, 0, 0 → 0;                   ω 0.1, −0.1, 0.1, 0.1 → 0.4
    vehicle 2: u 2, 1.5, 1.5, 2.5 → 0.5 + 1 = 1.5; ω 0, 0, −0.3, −0.3 → 0.3
    mean u = 4.5 / 3 = 1.5, mean ω = 1.7 / 3.
    """
    u = np.array([[1.0, 0.0, 2.0], [2.0, 0.0, 1.5], [0.0, 0.0, 1.5], [0.0, 0.0, 2.5]])
    w = np.array([[0.0, 0.1, 0.0], [0.5, -0.1, 0.0], [0.5, 0.1, -0.3], [0.0, 0.1, -0.3]])
    got = metrics.input_variation(np.stack([u, w], axis=2))
    assert set(got) == {"u", "omega"}
    assert got["u"] == pytest.approx(1.5, rel=1e-12)
    assert got["omega"] == pytest.approx(1.7 / 3, rel=1e-12)


def test_input_variation_of_one_vehicle_and_of_two_steps() -> None:
    """N = 1: u 0, 1, 3 → 1 + 2 = 3, ω 1, 1, 0 → 1. Two steps (one difference) of two
    vehicles: |4 − 1| = 3, |0 − 2| = 2 → mean u 2.5; |0.2 − 0| = 0.2, 0 → mean ω 0.1."""
    one = np.array([[[0.0, 1.0]], [[1.0, 1.0]], [[3.0, 0.0]]])
    assert metrics.input_variation(one) == pytest.approx({"u": 3.0, "omega": 1.0})
    two = np.array([[[1.0, 0.0], [2.0, 0.5]], [[4.0, 0.2], [0.0, 0.5]]])
    assert metrics.input_variation(two) == pytest.approx({"u": 2.5, "omega": 0.1})


def test_input_variation_without_differences_is_zero() -> None:
    """One step has no difference, and no vehicle has none to average: both are 0."""
    assert metrics.input_variation(np.array([[[1.0, 2.0], [3.0, 4.0]]])) == {
        "u": 0.0,
        "omega": 0.0,
    }
    assert metrics.input_variation(np.zeros((5, 0, 2))) == {"u": 0.0, "omega": 0.0}


@pytest.mark.parametrize("shape", [(5, 2), (5, 3, 3), (5, 3, 1), (2, 3, 2, 1)])
def test_input_variation_refuses_other_shapes(shape: tuple[int, ...]) -> None:
    """Only (steps, N, 2) is accepted, with a message naming the expected shape."""
    with pytest.raises(ValueError, match=r"expected shape \(steps, N, 2\)"):
        metrics.input_variation(np.zeros(shape))


# --- collisions: windows, events, thresholds -----------------------------------------


def test_events_starting_exactly_on_each_window_edge() -> None:
    """Windows [40, 80), [80, 120), [120, 160]: an event whose first sample is exactly
    40, 80 or 120 s belongs to the window that opens there; one sample at exactly
    160 s belongs to the last (closed) window; one ending at exactly 40 s (starting
    before) reaches [40, 80) with its last sample."""
    time = np.arange(0.0, 161.0, 1.0)  # integers: every edge is a sample, exactly
    for first, expected in ((40, (1, 0, 0)), (80, (0, 1, 0)), (120, (0, 0, 1))):
        d = np.full((len(time), 1), 3.0)
        d[first : first + 3, 0] = 0.5
        assert metrics.collisions_per_window(time, d, 1.0, WINDOWS) == expected
    d = np.full((len(time), 1), 3.0)
    d[160, 0] = 0.5
    assert metrics.collisions_per_window(time, d, 1.0, WINDOWS) == (0, 0, 1)
    d = np.full((len(time), 1), 3.0)
    d[30:41, 0] = 0.5
    assert metrics.collisions_per_window(time, d, 1.0, WINDOWS) == (1, 0, 0)
    d = np.full((len(time), 1), 3.0)
    d[30:40, 0] = 0.5  # ends at 39 s: meets no window
    assert metrics.collisions_per_window(time, d, 1.0, WINDOWS) == (0, 0, 0)


def test_a_distance_exactly_at_the_threshold_is_no_collision() -> None:
    """A collision is a distance strictly below the threshold: exactly 1.5 m is none,
    the next float below it is one."""
    time = np.arange(0.0, 161.0, 1.0)
    d = np.full((len(time), 2), 3.0)
    d[50:55, 0] = 1.5
    d[90, 1] = 1.5
    assert metrics.collisions_per_window(time, d, 1.5, WINDOWS) == (0, 0, 0)
    assert metrics.collision_events(time, d, 1.5, [(0, 1), (1, 2)]) == []
    d[90, 1] = np.nextafter(1.5, 0.0)
    assert metrics.collisions_per_window(time, d, 1.5, WINDOWS) == (0, 1, 0)


def test_one_sample_and_no_pairs() -> None:
    """A run of one sample at 50 s, below the threshold, is one collision in [40, 80);
    a fleet of one vehicle has no pairs (K × 0 distances) and no collisions."""
    assert metrics.collisions_per_window(np.array([50.0]), np.array([[0.5]]), 1.0, WINDOWS) == (
        1,
        0,
        0,
    )
    time = np.array([40.0, 60.0, 100.0])
    distances = metrics.pairwise_distances(np.zeros((3, 1, 3)))
    assert distances.shape == (3, 0)
    assert metrics.collisions_per_window(time, distances, 1.0, WINDOWS) == (0, 0, 0)
    assert metrics.collision_events(time, distances, 1.0, []) == []


def test_events_of_a_later_pair_after_a_pair_that_never_collides() -> None:
    """Pairs are scanned independently: pair (0, 1) never below, pair (0, 2) below at
    2–3 s (minimum 0.25), pair (1, 2) at 1 s (0.75); sorted by start, then pair; the
    JSON form has 1-based ids and the keys pair, start, end, min_distance."""
    time = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    d = np.array(
        [
            [2.0, 2.0, 2.0],
            [2.0, 2.0, 0.75],
            [2.0, 0.5, 2.0],
            [2.0, 0.25, 2.0],
            [2.0, 2.0, 2.0],
        ]
    )
    events = metrics.collision_events(time, d, 1.0, [(0, 1), (0, 2), (1, 2)])
    assert [e.to_dict() for e in events] == [
        {"pair": [2, 3], "start": 1.0, "end": 1.0, "min_distance": 0.75},
        {"pair": [1, 3], "start": 2.0, "end": 3.0, "min_distance": 0.25},
    ]


# --- Eq. 29, steady error, solve times, held current ---------------------------------


def test_tracking_error_per_time(paper: Scenario) -> None:
    """e(t) is per time: vehicle 1 (no neighbours) displaced 1 m at t = 10 s and 2 m at
    t = 30 s. Through Eq. 2 vehicles 2 and 3 (μ = 1, N = {1}) see half of it, vehicle 4
    none, so e² = (1/4)·0.2·(d² + 2(d/2)²) = 0.075·d²: e = √0.075 and 2√0.075."""
    formation = Formation.from_config(
        paper.formation, PolylineReference.from_config(paper.reference)
    )
    time = np.array([10.0, 30.0])
    p_r, _ = formation.reference.pose(time)
    states = np.concatenate(
        [p_r[:, None, :] + formation.pattern_offsets[0][None], np.zeros((2, 4, 1))], axis=2
    )
    states[0, 0, 1] += 1.0
    states[1, 0, 1] += 2.0
    e = metrics.tracking_errors(formation, time, states)
    assert e.shape == (2,)
    np.testing.assert_allclose(e, [math.sqrt(0.075), 2 * math.sqrt(0.075)], rtol=1e-12)


def test_steady_error_window_is_open_below_by_the_1e9_margin() -> None:
    """The mean over t ∈ (T − window, T] with the lower end moved up by 1e-9 (so that a
    sample at T − window that rounding put a hair above it stays out): T = 1, window 1
    → t ≥ 1e-9 counts. Samples at 0, 1e-9 and 1 with errors 7, 2, 4: mean of 2 and 4."""
    time = np.array([0.0, 1e-9, 1.0])
    assert metrics.steady_error(time, np.array([7.0, 2.0, 4.0]), 1.0) == pytest.approx(3.0)


def test_solve_time_stats_percentile() -> None:
    """Solve times 0, 1, …, 20 ms: median 10, 95th percentile (linear interpolation at
    rank 0.95·20 = 19) 19 ms, maximum 20 ms."""
    stats = metrics.solve_time_stats(np.arange(21) * 1e-3)
    assert set(stats) == {"median", "p95", "max"}
    assert stats["median"] == pytest.approx(10.0)
    assert stats["p95"] == pytest.approx(19.0, abs=1e-9)
    assert stats["max"] == pytest.approx(20.0)


def test_held_current_error_at_exactly_one_horizon_and_one_more_sample() -> None:
    """steps = samples − M. With M = 2 and 3 samples (steps = 1) there is one start:
    V = (0,0), (3,4), (6,8) → change = mean(|V₁ − V₀|, |V₂ − V₀|) = (5 + 10)/2 = 7.5,
    displacement = δt·|0 + (V₁ − V₀)| = 0.5·5 = 2.5. With 2 samples (steps = 0) the run
    is shorter than a horizon: both NaN, without a RuntimeWarning."""
    V = np.array([[[0.0, 0.0]], [[3.0, 4.0]], [[6.0, 8.0]]])
    got = metrics.held_current_error(V, 2, 0.5)
    assert got == pytest.approx({"change": 7.5, "displacement": 2.5})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        short = metrics.held_current_error(V[:2], 2, 0.5)
    assert set(short) == {"change", "displacement"}
    assert all(math.isnan(v) for v in short.values())


# --- precision: single-precision inputs are computed in, and returned as, doubles ----------

F32 = np.float32


def test_single_precision_inputs_are_computed_in_double() -> None:
    """Each metric widens its input to float64 first (the float32 values are exact in
    float64), so its result is the double-precision value of the stored numbers, not a
    float32-rounded one. Oracles, with f = float32 values widened:

    - solve time 0.0015 s stored as float32: median = f(0.0015)·1000 = 1.50000001303…
      ms (float32 arithmetic would give 1.5);
    - held current V = (0, 0), (0.3, 0.4), M = 1: change = hypot(f(0.3), f(0.4))
      = 0.50000001192… (float32: 0.5);
    - input variation u = 0, 0.1, 100, 0.3: Σ|Δu| = f(0.1) + (100 − f(0.1)) +
      (100 − f(0.3)) = 199.69999998807… (float32: 199.6999969…);
    - pairwise distance of (0, 0) and (0.3, 0.4), current RMSE: float64 arrays.
    """
    stats = metrics.solve_time_stats(np.array([0.0015], dtype=F32))
    assert stats["median"] == pytest.approx(float(F32(0.0015)) * 1e3, rel=1e-14, abs=0)
    V = np.array([[[0.0, 0.0]], [[0.3, 0.4]]], dtype=F32)
    change = metrics.held_current_error(V, 1, 0.2)["change"]
    assert change == pytest.approx(math.hypot(float(F32(0.3)), float(F32(0.4))), rel=1e-14)
    u = np.array([0.0, 0.1, 100.0, 0.3], dtype=F32)
    inputs = np.stack([u, np.zeros(4, dtype=F32)], axis=1)[:, None, :]
    expected = float(u[1]) + (100.0 - float(u[1])) + (100.0 - float(u[3]))
    assert metrics.input_variation(inputs)["u"] == pytest.approx(expected, rel=1e-14)
    d = metrics.pairwise_distances(np.array([[[0.0, 0.0, 0.0], [0.3, 0.4, 0.0]]], dtype=F32))
    assert d.dtype == np.float64
    assert d[0, 0] == pytest.approx(math.hypot(float(F32(0.3)), float(F32(0.4))), rel=1e-7)
    rmse = metrics.current_rmse(np.ones((2, 1, 2), dtype=F32), np.zeros((2, 1, 2), dtype=F32))
    assert rmse.dtype == np.float64 and rmse[0] == pytest.approx(math.sqrt(2.0), rel=1e-7)


def test_extended_precision_weights_and_estimates_are_taken_as_doubles() -> None:
    """On platforms whose long double is wider than a double (elsewhere they are one
    type): Eq. 29's weights are rounded to float64 first. One vehicle with the
    reference, offset 0, displaced 1 m along its heading 0: η_e = (±1, 0, 0), so
    e = √w_x, computed as √(double(w_x)); for w_x = 1/7 in long double that is
    0.3779644730092272, not the long-double root rounded (0.37796447300922725). The
    current RMSE of long-double estimates is a float64 array: |(1, 1)| = √2."""
    config = FormationConfig(
        patterns={"P": ((0.0, 0.0),)},
        schedule=(ScheduleEntry(0.0, "P"),),
        graph=GraphConfig(mu=(1,), neighbors=((),)),
    )
    reference = PolylineReference.from_config(
        ReferenceConfig("polyline", ((0.0, 0.0), (10.0, 0.0)), 1.0)
    )
    single = Formation.from_config(config, reference)
    states = np.array([[[4.0, 0.0, 0.0]]])  # t = 3 s: p_r = (3, 0)
    w = np.array([np.longdouble(1) / 7, 0, 0], dtype=np.longdouble)
    e = metrics.tracking_errors(single, np.array([3.0]), states, w)
    assert e.dtype == np.float64 and e[0] == math.sqrt(float(w[0]))
    rmse = metrics.current_rmse(
        np.ones((2, 1, 2), dtype=np.longdouble), np.zeros((2, 1, 2), dtype=np.longdouble)
    )
    assert rmse.dtype == np.float64 and rmse[0] == pytest.approx(math.sqrt(2.0))
