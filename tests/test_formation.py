"""Reference path, Eq. 2 desired positions, desired horizon (Eq. 4), broadcast shifting."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rhc_toolbox.config import layout
from rhc_toolbox.config.scenario import (
    FormationConfig,
    GraphConfig,
    ReferenceConfig,
    Scenario,
    ScheduleEntry,
)
from rhc_toolbox.world.formation import Formation, shift_trajectories, shift_trajectory, unwrap_rows
from rhc_toolbox.world.reference import PolylineReference


@pytest.fixture()
def formation(paper: Scenario) -> Formation:
    return Formation.from_config(paper.formation, PolylineReference.from_config(paper.reference))


def test_square_reference_corners(formation: Formation) -> None:
    pos, psi = formation.reference.pose([0.0, 20.0, 40.0, 60.0, 80.0, 120.0, 160.0, 200.0])
    np.testing.assert_allclose(
        pos, [[0, 0], [10, 0], [20, 0], [20, 10], [20, 20], [0, 20], [0, 0], [0, 0]], atol=1e-12
    )
    np.testing.assert_allclose(psi[:6], [0, 0, np.pi / 2, np.pi / 2, np.pi, -np.pi / 2])
    assert formation.reference.length == pytest.approx(80.0)


def test_schedule(formation: Formation) -> None:
    entries = formation.entry_at([0.0, 79.9, 80.0, 119.9, 120.0, 160.0])
    assert [formation.pattern_names[e] for e in entries] == [
        "P1",
        "P1",
        "P2",
        "P2",
        "P3",
        "P3",
    ]


def test_eq2_reference_only_and_with_neighbor(formation: Formation) -> None:
    t = 50.0  # second side: ψ_r = π/2, p_r = (20, 5), pattern P1
    positions = np.zeros((4, 1, 2))
    positions[0, 0] = [21.0, 7.0]  # vehicle 1 believed here
    # vehicle 1: μ = 1, N = {} → p_r + R(ψ_r) p_1 = (20, 5) + R(π/2)(2.5, 0) = (20, 7.5)
    desired = formation.desired_positions_all([t], positions)  # (N, 1, 2)
    np.testing.assert_allclose(desired[0], [[20.0, 7.5]], atol=1e-12)
    # vehicle 2: μ = 1, N = {1}: ((p_1 + R p_21) + (p_r + R p_2)) / 2, p_21 = (−5, 0)
    v2 = (
        np.array([21.0, 7.0])
        + np.array([0.0, -5.0])
        + np.array([20.0, 5.0])
        + np.array([0.0, -2.5])
    ) / 2
    np.testing.assert_allclose(desired[1], [v2], atol=1e-12)


def test_desired_horizon_on_a_straight_side(formation: Formation) -> None:
    M, dt = 10, 0.2
    positions = np.zeros((4, M + 2, 2))
    h = formation.desired_horizon(0, 10.0, dt, M, positions)
    assert h.eta_d.shape == (M + 1, 3) and h.u_d.shape == (M + 1,) and h.omega_d.shape == (M,)
    np.testing.assert_allclose(h.eta_d[:, 0], 10 * 0.5 + 2.5 + 0.5 * dt * np.arange(M + 1))
    np.testing.assert_allclose(h.eta_d[:, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(h.u_d, 0.5)
    np.testing.assert_allclose(h.omega_d, 0.0, atol=1e-12)


def test_desired_heading_is_unwrapped_through_the_corner(formation: Formation) -> None:
    h = formation.desired_horizon(0, 118.0, 0.2, 20, np.zeros((4, 22, 2)))
    assert np.all(np.abs(np.diff(h.eta_d[:, 2])) <= np.pi + 1e-12)


def test_desired_now_is_zero_error_for_exact_formation(formation: Formation) -> None:
    t = 30.0
    p_r, _ = formation.reference.pose([t])
    exact = p_r + formation.pattern_offsets[0]
    np.testing.assert_allclose(formation.desired_now(t, exact), exact, atol=1e-12)


def test_shift_trajectory_extrapolates_linearly() -> None:
    traj = np.column_stack([np.arange(4.0), 2 * np.arange(4.0)])
    out = shift_trajectory(traj, 5)
    np.testing.assert_allclose(out, np.column_stack([np.arange(1.0, 6.0), 2 * np.arange(1.0, 6.0)]))
    np.testing.assert_allclose(shift_trajectory(traj, 2), traj[1:3])


def eq2_one_vehicle(
    formation: Formation, j: int, times: np.ndarray, positions: np.ndarray
) -> np.ndarray:
    """Eq. 2 for vehicle j alone, (K × 2), written out as the per-vehicle sum:
    (Σ_{i∈N_j}(p_i + R(ψ_r)(p_j − p_i)) + μ_j(p_r + R(ψ_r)p_j)) / (|N_j| + μ_j)."""

    def rotate(vectors: np.ndarray, psi: np.ndarray) -> np.ndarray:
        c, s = np.cos(psi), np.sin(psi)
        return np.stack(
            [c * vectors[:, 0] - s * vectors[:, 1], s * vectors[:, 0] + c * vectors[:, 1]], axis=1
        )

    p_r, psi_r = formation.reference.pose(times)
    offsets = formation.offsets_at(times)  # (K, N, 2)
    total = formation.mu[j] * (p_r + rotate(offsets[:, j], psi_r))
    for i in formation.neighbors[j]:
        total = total + positions[i] + rotate(offsets[:, j] - offsets[:, i], psi_r)
    return np.asarray(total / (len(formation.neighbors[j]) + formation.mu[j]))


def test_fleet_batched_desired_motion_equals_the_per_vehicle_form_bit_for_bit() -> None:
    """Eq. 2 for all vehicles at once (16 generated vehicles, k-nearest graph, mixed μ,
    mid-transition offsets, a rounded corner) equals the per-vehicle sum exactly."""

    n = 16
    offsets_a = layout.pattern_offsets("grid", n, 3.0, columns=2)
    offsets_b = layout.pattern_offsets("wedge", n, 3.0, angle_deg=30.0)
    edges = layout.graph_edges("k-nearest", n, k=3, offsets=offsets_a)
    config = FormationConfig(
        patterns={"A": tuple(map(tuple, offsets_a)), "B": tuple(map(tuple, offsets_b))},
        schedule=(ScheduleEntry(0.0, "A"), ScheduleEntry(30.0, "B")),
        graph=GraphConfig(mu=tuple([1, 0, 1] + [0] * (n - 3)), neighbors=edges),
        transition_time=10.0,
    )
    reference = PolylineReference.from_config(
        ReferenceConfig("polyline", ((0.0, 0.0), (30.0, 0.0), (30.0, 30.0)), 0.5, 5.0)
    )
    formation = Formation.from_config(config, reference, 2.0, 1.5)
    rng = np.random.default_rng(1)
    M, dt = 10, 0.2
    for t in (0.0, 29.0, 33.0, 55.0, 70.0):
        believed = rng.normal(0.0, 20.0, (n, M + 2, 2))
        batch = formation.desired_horizons(t, dt, M, believed)
        times = t + dt * np.arange(M + 2)
        fleet = formation.desired_positions_all(times, believed)
        for j in range(n):
            single = eq2_one_vehicle(formation, j, times, believed)
            assert np.array_equal(fleet[j], single)
            assert np.array_equal(batch.eta_d[j, :, :2], single[:-1])
        assert batch.eta_d.shape == (n, M + 1, 3) and batch.omega_d.shape == (n, M)
        assert (batch.u_d <= 2.0).all() and (np.abs(batch.omega_d) <= 1.5).all()


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scale=st.sampled_from([0.3, 3.0, 10.0]),
    jumps=st.booleans(),
)
def test_unwrap_rows_is_numpy_unwrap(seed: int, scale: float, jumps: bool) -> None:
    """Bit for bit, jumps of exactly ±π (numpy's ambiguous boundary) included."""
    rng = np.random.default_rng(seed)
    angles = np.cumsum(rng.normal(scale=scale, size=(4, 12)), axis=1)
    if jumps:
        angles[:, 1::3] = angles[:, 0::3][:, : angles[:, 1::3].shape[1]] + np.pi
    np.testing.assert_array_equal(unwrap_rows(angles), np.unwrap(angles, axis=1))


def test_shift_trajectories_is_shift_trajectory_per_vehicle() -> None:
    rng = np.random.default_rng(6)
    for points in (3, 5, 8):  # shorter, equal and longer than the broadcasts
        broadcasts = rng.normal(size=(3, 5, 3))
        fleet = shift_trajectories(broadcasts, points)
        for j in range(3):
            np.testing.assert_array_equal(fleet[j], shift_trajectory(broadcasts[j], points))
