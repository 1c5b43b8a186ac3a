"""Formation geometry by hand: Eq. 2 at a heading that is not a multiple of π/2, the
pattern schedule exactly at its switch times, the blend of ``transition_time``, the
desired motion of Eq. 4 through a corner (the last horizon step included), N ≠ 4,
the heading fallback of a still vehicle, and shifting broadcasts.

Issue 26. Every expected number is worked out in the docstrings. The main reference is
the segment (0, 0) → (8, 6) at 1 m/s: ψ_r = atan2(6, 8), cos ψ_r = 0.8, sin ψ_r = 0.6,
p_r(t) = (0.8t, 0.6t), so R(ψ_r)(x, y) = (0.8x − 0.6y, 0.6x + 0.8y) is exact enough to
check by hand. The corner reference (0, 0) → (10, 0) → (10, 10) at 1 m/s turns by π/2
at t = 10 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rhc_toolbox.config.scenario import (
    FormationConfig,
    GraphConfig,
    ReferenceConfig,
    Scenario,
    ScheduleEntry,
)
from rhc_toolbox.world.formation import Formation, shift_trajectories, shift_trajectory, unwrap_rows
from rhc_toolbox.world.reference import PolylineReference

SLANT = PolylineReference.from_config(ReferenceConfig("polyline", ((0.0, 0.0), (8.0, 6.0)), 1.0))
CORNER = PolylineReference.from_config(
    ReferenceConfig("polyline", ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0)), 1.0)
)
A = ((1.0, 2.0), (-1.0, 0.5), (0.1, -1.3))
B = ((3.0, 0.0), (0.0, -2.0), (-1.0, 1.0))
C = ((0.0, 4.0), (2.0, 2.0), (5.0, -3.0))


def formation(
    patterns: dict[str, tuple[tuple[float, float], ...]],
    schedule: tuple[tuple[float, str], ...],
    mu: tuple[int, ...],
    neighbors: tuple[tuple[int, ...], ...],
    reference: PolylineReference = SLANT,
    transition_time: float = 0.0,
    u_max: float = np.inf,
    omega_max: float = np.inf,
) -> Formation:
    """A formation built the public way, from its configuration (1-based neighbours)."""
    config = FormationConfig(
        patterns=patterns,
        schedule=tuple(ScheduleEntry(s, p) for s, p in schedule),
        graph=GraphConfig(mu=mu, neighbors=neighbors),
        transition_time=transition_time,
    )
    return Formation.from_config(config, reference, u_max, omega_max)


# --- Eq. 2 -----------------------------------------------------------------------------


def test_eq2_at_a_slanted_heading_with_three_vehicles() -> None:
    """t = 5 s: p_r = (4, 3). Graph μ = (1, 0, 1), N_1 = {}, N_2 = {1}, N_3 = {1, 2};
    believed p_1 = (10, 20), p_2 = (−4, 7).

    v1: p_r + R p_1 = (4, 3) + (0.8 − 1.2, 0.6 + 1.6) = (3.6, 5.2);
    v2: p_1 + R(p_2 − p_1) = (10, 20) + R(−2, −1.5) = (10, 20) + (−0.7, −2.4) = (9.3, 17.6);
    v3: [p_1 + R(p_3 − p_1)] + [p_2 + R(p_3 − p_2)] + [p_r + R p_3], over 3:
        R(−0.9, −3.3) = (1.26, −3.18), R(1.1, −1.8) = (1.96, −0.78), R(0.1, −1.3) =
        (0.86, −0.98) → ((11.26 − 2.04 + 4.86), (16.82 + 6.22 + 2.02)) / 3
        = (14.08, 25.06) / 3.
    """
    f = formation({"A": A}, ((0.0, "A"),), (1, 0, 1), ((), (1,), (1, 2)))
    believed = np.array([[10.0, 20.0], [-4.0, 7.0], [99.0, -99.0]])[:, None, :]
    got = f.desired_positions_all([5.0], believed)[:, 0]
    np.testing.assert_allclose(
        got, [[3.6, 5.2], [9.3, 17.6], [14.08 / 3, 25.06 / 3]], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(f.desired_now(5.0, believed[:, 0]), got, rtol=0, atol=0)


def test_eq2_without_any_neighbour() -> None:
    """Every vehicle has the reference and no neighbour (no neighbour slot at all):
    desired = p_r + R(ψ_r)p_j. At t = 5 s: (3.6, 5.2), (4, 3) + (−0.8 − 0.3, −0.6 + 0.4)
    = (2.9, 2.8), (4.86, 2.02). The frames hold zero relative slots: (S, 0, N, K, 2)."""
    f = formation({"A": A}, ((0.0, "A"),), (1, 1, 1), ((), (), ()))
    got = f.desired_positions_all([5.0], np.zeros((3, 1, 2)))[:, 0]
    np.testing.assert_allclose(got, [[3.6, 5.2], [2.9, 2.8], [4.86, 2.02]], atol=1e-12)
    frames = f.reference_frames(np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]))
    assert frames.relative.shape == (3, 0, 3, 2, 2)
    assert frames.base.shape == (3, 3, 2, 2)


def test_frames_of_a_formation_with_another_graph_are_refused() -> None:
    """desired_horizons_at takes the frames of its own formation: frames with two
    neighbour slots do not fit a formation with none (the slots are zipped strictly)."""
    with_slots = formation({"A": A}, ((0.0, "A"),), (1, 0, 1), ((), (1,), (1, 2)))
    without = formation({"A": A}, ((0.0, "A"),), (1, 1, 1), ((), (), ()))
    frames = with_slots.reference_frames(1.0 + np.arange(4.0)[None]).at(0)
    with pytest.raises(ValueError):
        without.desired_horizons_at(frames, 1.0, np.zeros((3, 4, 2)))


# --- schedule, switches and blends -----------------------------------------------------


def test_pattern_switches_exactly_at_their_times() -> None:
    """Schedule A at 0 s, B at 20 s, C at 40 s, no blend: the new pattern holds from
    its start time itself, the old one up to the float before it; before 0 s the first
    pattern holds, after the last start the last."""
    f = formation(
        {"A": A, "B": B, "C": C}, ((0.0, "A"), (20.0, "B"), (40.0, "C")), (1,) * 3, ((),) * 3
    )
    before = np.nextafter(20.0, 0.0)
    got = f.offsets_at([-3.0, 0.0, before, 20.0, np.nextafter(40.0, 0.0), 40.0, 500.0])
    np.testing.assert_array_equal(got, np.array([A, A, A, B, B, C, C]))
    assert [f.pattern_names[e] for e in f.entry_at([-3.0, 20.0, 40.0, 500.0])] == list("ABCC")


def test_blended_switches_start_from_the_previous_pattern() -> None:
    """transition_time T = 10 s (set in the configuration): over [start, start + T) the
    offsets are (1 − α)·previous + α·active, α = (t − start)/T. At 20 s exactly: A;
    25 s: (A + B)/2; 30 s: B. The third pattern blends from the second, not the first:
    40 s: B, 42.5 s: 0.75·B + 0.25·C, 50 s: C."""
    f = formation(
        {"A": A, "B": B, "C": C},
        ((0.0, "A"), (20.0, "B"), (40.0, "C")),
        (1,) * 3,
        ((),) * 3,
        transition_time=10.0,
    )
    a, b, c = np.array(A), np.array(B), np.array(C)
    got = f.offsets_at([20.0, 25.0, 30.0, 40.0, 42.5, 50.0])
    expected = [a, (a + b) / 2, b, b, 0.75 * b + 0.25 * c, c]
    np.testing.assert_allclose(got, np.array(expected), rtol=0, atol=1e-15)
    assert f.transition_time == 10.0


def test_a_one_second_blend_is_a_blend() -> None:
    """Any T > 0 blends, T = 1 s included: halfway, at 20.5 s, (A + B)/2."""
    f = formation(
        {"A": A, "B": B}, ((0.0, "A"), (20.0, "B")), (1,) * 3, ((),) * 3, transition_time=1.0
    )
    np.testing.assert_allclose(f.offsets_at([20.5])[0], (np.array(A) + np.array(B)) / 2)


def test_the_first_pattern_is_not_blended_with_itself() -> None:
    """The first entry has no predecessor: its offsets come out as they are, bit for
    bit. Blending them with themselves would not: 0.8·0.1 + 0.2·0.1 rounds to
    0.10000000000000002 (t = 2 s, T = 10 s), and a weight outside [0, 1] would overflow
    (2·1e308 = ∞)."""
    first = ((0.1, -1.3), (1e308, 2.9), (0.3, 0.0))
    f = formation(
        {"F": first, "B": B}, ((0.0, "F"), (20.0, "B")), (1,) * 3, ((),) * 3, transition_time=10.0
    )
    got = f.offsets_at([1.0, 2.0, 9.5])
    np.testing.assert_array_equal(got, np.array([first] * 3))


def test_integer_configuration_gives_float_patterns() -> None:
    """Offsets and start times written as integers are stored as floats (the attributes
    are float arrays)."""
    ints = {"I": ((1, 2), (-1, 0), (0, 3)), "J": ((2, 2), (0, 0), (1, 1))}
    f = formation(ints, ((0, "I"), (20, "J")), (1,) * 3, ((),) * 3)  # type: ignore[arg-type]
    assert f.pattern_offsets.dtype == np.float64 and f.starts.dtype == np.float64
    np.testing.assert_array_equal(f.starts, [0.0, 20.0])


def test_from_scenario_takes_the_vehicles_bounds(paper: Scenario) -> None:
    """The paper's vehicles: u_max = 2 m/s, ω_max = π/2 rad/s; at the sharp corner at
    40 s the raw desired speed of vehicle 1 jumps beyond 2 m/s, the saturated one stays
    at 2 m/s."""
    f = Formation.from_scenario(paper)
    assert f.u_max == 2.0 and f.omega_max == pytest.approx(math.pi / 2)
    h = f.desired_horizons(39.0, 0.2, 10, np.zeros((4, 12, 2)))
    assert h.u_d_peak[0] > 2.0
    assert h.u_d[0].max() == 2.0
    assert np.abs(h.omega_d).max() <= math.pi / 2


# --- Eq. 4: the desired horizon --------------------------------------------------------


def corner_pair(**bounds: float) -> Formation:
    """Two vehicles with the reference (μ = 1, no neighbours) on CORNER: offsets (0, 0)
    and (−1, 0)."""
    return formation(
        {"P": ((0.0, 0.0), (-1.0, 0.0))}, ((0.0, "P"),), (1, 1), ((), ()), CORNER, **bounds
    )


def test_desired_horizon_through_the_corner_by_hand() -> None:
    """t = 8.5 s, δt = 1 s, M = 2: times 8.5, 9.5, 10.5, 11.5; p_r = (8.5, 0), (9.5, 0),
    (10, 0.5), (10, 1.5), ψ_r = 0, 0, π/2, π/2.

    v1 (offset 0): p_d = p_r, ṗ = (1, 0), (0.5, 0.5), (0, 1): u = 1, √0.5, 1;
        ψ = 0, π/4, π/2; ω = π/4, π/4.
    v2 (offset (−1, 0) → R(ψ_r)(−1, 0) = (−1, 0), (−1, 0), (0, −1), (0, −1)):
        p_d = (7.5, 0), (8.5, 0), (10, −0.5), (10, 0.5); ṗ = (1, 0), (1.5, −0.5), (0, 1):
        u = 1, √2.5, 1; ψ = 0, −atan(1/3), π/2; ω = −atan(1/3), π/2 + atan(1/3).
    Saturated with u_max = 1.2, ω_max = 1: v2's u → 1, 1.2, 1 and ω → −atan(1/3), 1;
    the raw peaks stay √0.5…: u_peak = 1 and √2.5, ω_peak = π/4 and π/2 + atan(1/3).
    The last step's pose is p_d at step M, its speed from steps M and M + 1.
    """
    f = corner_pair(u_max=1.2, omega_max=1.0)
    h = f.desired_horizons(8.5, 1.0, 2, np.zeros((2, 4, 2)))
    q = math.atan(1 / 3)
    np.testing.assert_allclose(
        h.eta_d,
        [
            [[8.5, 0, 0], [9.5, 0, math.pi / 4], [10, 0.5, math.pi / 2]],
            [[7.5, 0, 0], [8.5, 0, -q], [10, -0.5, math.pi / 2]],
        ],
        atol=1e-12,
    )
    np.testing.assert_allclose(h.u_d, [[1, math.sqrt(0.5), 1], [1, 1.2, 1]], atol=1e-12)
    np.testing.assert_allclose(h.omega_d, [[math.pi / 4, math.pi / 4], [-q, 1.0]], atol=1e-12)
    np.testing.assert_allclose(h.u_d_peak, [1.0, math.sqrt(2.5)], atol=1e-12)
    np.testing.assert_allclose(h.omega_d_peak, [math.pi / 4, math.pi / 2 + q], atol=1e-12)
    one = f.desired_horizon(1, 8.5, 1.0, 2, np.zeros((2, 4, 2)))
    assert isinstance(one.u_d_peak, float) and isinstance(one.omega_d_peak, float)
    assert one.u_d_peak == pytest.approx(math.sqrt(2.5))
    assert one.omega_d_peak == pytest.approx(math.pi / 2 + q)
    np.testing.assert_allclose(one.omega_d, [-q, 1.0], atol=1e-12)


def test_a_horizon_of_zero_steps() -> None:
    """M = 0: one pose, one speed (from t and t + δt), no yaw rate, peak yaw rate 0."""
    h = corner_pair().desired_horizons(8.5, 1.0, 0, np.zeros((2, 2, 2)))
    assert h.eta_d.shape == (2, 1, 3) and h.omega_d.shape == (2, 0)
    np.testing.assert_allclose(h.u_d, [[1.0], [1.0]])
    np.testing.assert_array_equal(h.omega_d_peak, [0.0, 0.0])


def still_follower() -> Formation:
    """Vehicle 2 follows vehicle 1 only (μ_2 = 0, N_2 = {1}) with the same offset, so
    its desired position is vehicle 1's believed position at every heading."""
    return formation({"P": ((0.0, 0.0), (0.0, 0.0))}, ((0.0, "P"),), (1, 0), ((), (1,)), CORNER)


def test_a_still_vehicle_takes_the_reference_heading() -> None:
    """Vehicle 1 believed at rest at (3, 4): vehicle 2's desired speed is 0, its heading
    falls back to ψ_r at each step, 0, 0, π/2 over t = 8.5, 9.5, 10.5 (the corner)."""
    believed = np.zeros((2, 4, 2))
    believed[0] = [3.0, 4.0]
    h = still_follower().desired_horizons(8.5, 1.0, 2, believed)
    np.testing.assert_array_equal(h.u_d[1], 0.0)
    np.testing.assert_allclose(h.eta_d[1, :, :2], [[3.0, 4.0]] * 3, rtol=0, atol=0)
    np.testing.assert_allclose(h.eta_d[1, :, 2], [0.0, 0.0, math.pi / 2], atol=1e-15)


def test_a_desired_speed_exactly_at_the_stillness_threshold_counts_as_still() -> None:
    """The heading is atan2(ẏ, ẋ) only above 1e-9 m/s: vehicle 1 creeps 1e-9 m north
    in the first step (δt = 1 s, speed exactly 1e-9) and then rests: vehicle 2's first
    heading is ψ_r = 0, not north (π/2)."""
    believed = np.zeros((2, 4, 2))
    believed[0, 1:, 1] = 1e-9
    h = still_follower().desired_horizons(8.5, 1.0, 2, believed)
    assert h.u_d[1, 0] == 1e-9
    assert h.eta_d[1, 0, 2] == 0.0


# --- unwrap and shift ------------------------------------------------------------------


def test_unwrap_rows_of_integer_angles() -> None:
    """Angles 0, 4 rad (a jump above π) unwrap to 0, 4 − 2π, a float, as numpy.unwrap."""
    np.testing.assert_allclose(unwrap_rows(np.array([[0, 4]])), [[0.0, 4.0 - 2 * math.pi]])


def test_shift_by_hand_for_every_broadcast_length() -> None:
    """Shift one step, extend with the last increment (Alg. 1 lines 1, 17), d = 1:

    5 points 0, 1, 3, 6, 10 (last increment 4) → 3 points: 1, 3, 6; 4: 1, 3, 6, 10;
    6: 1, 3, 6, 10, 14, 18. 2 points 2, 5 (increment 3) → 3 points 5, 8, 11.
    """
    five = np.array([[[0.0], [1.0], [3.0], [6.0], [10.0]]])
    assert shift_trajectories(five, 3)[0, :, 0].tolist() == [1, 3, 6]
    assert shift_trajectories(five, 4)[0, :, 0].tolist() == [1, 3, 6, 10]
    assert shift_trajectories(five, 6)[0, :, 0].tolist() == [1, 3, 6, 10, 14, 18]
    two = np.array([[[2.0], [5.0]], [[0.0], [-1.0]]])
    np.testing.assert_array_equal(shift_trajectories(two, 3)[..., 0], [[5, 8, 11], [-1, -2, -3]])


def test_shift_keeps_the_points_asked_for_with_d_not_m() -> None:
    """(M + 1) = 5 points in d = 2 asked for 3: the first 3 shifted points."""
    traj = np.arange(10.0).reshape(5, 2)
    np.testing.assert_array_equal(shift_trajectory(traj, 3), traj[1:4])


def test_a_one_point_broadcast_is_held_still() -> None:
    """A broadcast of one point (M = 0) has no increment: the shifted trajectory holds
    the point (zero step), as :func:`rhc_toolbox.sim.links.shift_by` does at age 1.
    Asked for no point, it gives none."""
    one = np.array([[[1.0, 2.0]], [[-3.0, 0.5]]])
    np.testing.assert_array_equal(shift_trajectories(one, 3), np.repeat(one, 3, axis=1))
    assert shift_trajectories(one, 0).shape == (2, 0, 2)


def test_shift_gives_floats_for_an_integer_broadcast() -> None:
    """The result is a float array whether it is cut or extended: integer points
    0, 2, 4 → 2 points 2, 4; 3 points 2, 4, 6."""
    ints = np.array([[[0], [2], [4]]])
    for n, values in ((2, [2, 4]), (3, [2, 4, 6])):
        got = shift_trajectories(ints, n)
        assert got.dtype == np.float64
        assert got[0, :, 0].tolist() == values


# --- precision: extended-precision inputs are taken as doubles -----------------------------

LONG = np.longdouble


def test_extended_precision_times_and_positions_are_taken_as_doubles() -> None:
    """Times and believed positions are rounded to float64 before use (on platforms
    whose long double is wider than a double; elsewhere the two are one type):

    - t = 20 − 2⁻⁵⁸ (a long double just below the switch at 20 s) rounds to 20.0:
      pattern B is active, not A;
    - with a 10 s blend from zeros to ones, t = 25 + 10⁻¹⁵ rounds to 25.0: α = 0.5
      exactly, the offsets are 0.5 (not 0.5 + 10⁻¹⁶ rounded up to 0.5000000000000001);
    - desired positions from long-double believed positions come out as float64.
    """
    f = formation({"A": A, "B": B}, ((0.0, "A"), (20.0, "B")), (1,) * 3, ((),) * 3)
    t = np.array([LONG(20) - LONG(2) ** -58])
    assert f.pattern_names[int(f.entry_at(t)[0])] == "B"
    blend = formation(
        {"Z": ((0.0, 0.0),), "O": ((1.0, 1.0),)},
        ((0.0, "Z"), (20.0, "O")),
        (1,),
        ((),),
        transition_time=10.0,
    )
    got = blend.offsets_at(np.array([LONG(25) + LONG(1e-15)]))
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, [[[0.5, 0.5]]])
    chain = formation({"A": A}, ((0.0, "A"),), (1, 0, 1), ((), (1,), (1, 2)))
    believed = np.array([[10.0, 20.0], [-4.0, 7.0], [0.0, 0.0]], dtype=LONG)[:, None, :]
    desired = chain.desired_positions_all([5.0], believed)
    assert desired.dtype == np.float64
    np.testing.assert_allclose(desired[1, 0], [9.3, 17.6], atol=1e-12)
