"""Bounded desired motion (the paper's premises 0 ≤ u_jd ≤ u_max, |ω_jd| ≤ ω_max),
rounded corners (reference.corner_radius) and blended patterns (formation.transition_time)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.config import registry
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.sim.result import SimulationResult
from rhc_toolbox.world import geometry
from rhc_toolbox.world.formation import Formation
from rhc_toolbox.world.reference import PolylineReference

CORNERS_AND_SWITCHES = (200, 400, 600)  # steps of t = 40, 80 (corner + P1→P2), 120 s
WINDOW = 8  # steps before (horizons that reach the event) and after


def event_steps() -> list[int]:
    return [k for c in CORNERS_AND_SWITCHES for k in range(c - WINDOW, c + WINDOW)]


ONE_PER_FAMILY = ("smc-pso", "pso", "mppi", "sqp")
"""The paper's method and one backend of each family (swarm, sampling, gradient): the
desired motion is bounded by the closed loop before any backend sees it, so the other
seven added about a minute of CI time (the gradient ones 5–18 s each), not a case."""


@pytest.fixture(scope="module", params=ONE_PER_FAMILY)
def through_corners(request: pytest.FixtureRequest) -> SimulationResult:
    """A backend through the square's first three corners and both pattern switches."""
    small = (
        {"solver.particles": 8, "solver.generations": 4}
        if registry.backend(request.param).stochastic
        else {"solver.max_iter": 10}
    )
    scenario = load_scenario("paper-square", duration=122.0, **small)
    return simulate(scenario, solver=request.param, seed=0, snapshot_steps=event_steps())


def test_desired_motion_in_the_cost_is_bounded_at_every_corner_and_switch(
    through_corners: SimulationResult,
) -> None:
    v = through_corners.scenario.vehicles
    snapshots = through_corners.snapshots
    assert {(s.step, s.vehicle) for s in snapshots} == {
        (k, j) for k in event_steps() for j in range(v.count)
    }
    for snap in snapshots:
        u_d, omega_d = snap.params.u_d, snap.params.omega_d
        assert np.all((u_d >= 0) & (u_d <= v.u_max)), (snap.step, snap.vehicle)
        assert np.all(np.abs(omega_d) <= v.omega_max), (snap.step, snap.vehicle)


def test_raw_transients_stay_visible_in_the_result(through_corners: SimulationResult) -> None:
    """Before saturation, each event gives one-step desired speeds far above u_max."""
    v = through_corners.scenario.vehicles
    peaks = through_corners.desired_speed_peak
    for c in CORNERS_AND_SWITCHES:
        window = peaks[c - WINDOW : c + WINDOW]
        assert window.max() > 5 * v.u_max, c  # tens of m/s, as the issue measured
    calm = peaks[100:150]  # the middle of the first side: no speed jump
    assert calm.max() < v.u_max
    summary = through_corners.summary()
    assert summary["desired_speed_peak"] == pytest.approx(peaks.max())
    assert summary["desired_yaw_rate_peak"] > v.omega_max
    assert summary["desired_saturated_steps"] >= len(CORNERS_AND_SWITCHES)


def test_corner_radius_gives_a_continuous_heading_and_the_analytic_length() -> None:
    square = [(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0)]
    ref = PolylineReference(np.array(square), 0.5, corner_radius=3.0)
    expected = 80.0 - 3 * (2 * 3.0 * math.tan(math.pi / 4) - 3.0 * math.pi / 2)
    assert ref.length == pytest.approx(expected, abs=1e-12)
    t = np.linspace(0, ref.length / 0.5, 20001)
    positions, headings = ref.pose(t)
    step = np.abs(np.angle(np.exp(1j * np.diff(headings))))
    assert step.max() <= 0.5 * (t[1] - t[0]) / 3.0 + 1e-9  # turn rate speed / radius
    speed = np.linalg.norm(np.diff(positions, axis=0), axis=1) / (t[1] - t[0])
    np.testing.assert_allclose(speed, 0.5, rtol=1e-6)  # traversed at the path speed
    np.testing.assert_allclose(positions[-1], [0.0, 0.0], atol=1e-12)
    # the first arc: from the tangent point (17, 0) to (20, 3), centre (17, 3)
    on_arc, _ = ref.pose([(17.0 + 3.0 * math.pi / 4) / 0.5])
    np.testing.assert_allclose(
        on_arc[0], [17 + 3 * math.sin(math.pi / 4), 3 - 3 * math.cos(math.pi / 4)]
    )


def test_corner_radius_zero_is_the_sharp_polyline() -> None:
    square = np.array([(0.0, 0.0), (20.0, 0.0), (20.0, 20.0)])
    sharp = PolylineReference(square, 0.5)
    positions, headings = sharp.pose([39.9, 40.0, 40.1])
    np.testing.assert_allclose(headings, [0.0, math.pi / 2, math.pi / 2])
    np.testing.assert_allclose(positions[1], [20.0, 0.0])


def test_rounded_corners_bound_the_desired_motion_without_saturation() -> None:
    scenario = load_scenario("paper-square", **{"reference.corner_radius": 3.0})
    formation = Formation.from_scenario(scenario)
    M, dt = scenario.controller.horizon, scenario.controller.dt
    for t in (38.0, 39.6, 40.0, 41.0):
        times = t + dt * np.arange(M + 2)
        believed = formation.desired_positions_all(times, np.zeros((4, M + 2, 2)))
        desired = formation.desired_horizon(0, t, dt, M, believed)  # the reference's own child
        assert desired.u_d_peak < scenario.vehicles.u_max
        assert desired.omega_d_peak < scenario.vehicles.omega_max


def test_transition_time_blends_offsets_to_the_midpoint() -> None:
    scenario = load_scenario("paper-square", **{"formation.transition_time": 5.0})
    formation = Formation.from_scenario(scenario)
    p1 = np.array(scenario.formation.patterns["P1"])
    p2 = np.array(scenario.formation.patterns["P2"])
    p3 = np.array(scenario.formation.patterns["P3"])
    offsets = formation.offsets_at([79.9, 80.0, 82.5, 85.0, 100.0, 122.5])
    np.testing.assert_allclose(offsets[0], p1)
    np.testing.assert_allclose(offsets[1], p1)  # the blend starts at the switch
    np.testing.assert_allclose(offsets[2], 0.5 * (p1 + p2))
    np.testing.assert_allclose(offsets[3], p2)
    np.testing.assert_allclose(offsets[4], p2)
    np.testing.assert_allclose(offsets[5], 0.5 * (p2 + p3))
    sharp = Formation.from_scenario(load_scenario("paper-square"))
    np.testing.assert_allclose(sharp.offsets_at([82.5])[0], p2)


@pytest.mark.parametrize(
    ("override", "field", "allowed"),
    [
        ({"reference.corner_radius": -1.0}, "reference.corner_radius", r"\[0, 10\] m"),
        ({"reference.corner_radius": 10.5}, "reference.corner_radius", r"\[0, 10\] m"),
        ({"formation.transition_time": -0.1}, "formation.transition_time", r"\[0, 40\] s"),
        ({"formation.transition_time": 41.0}, "formation.transition_time", r"\[0, 40\] s"),
        ({"current.speed": 1.8}, "current.speed", r"must be < 1.73913 m/s"),
    ],
)
def test_bad_geometry_and_current_band(override: dict, field: str, allowed: str) -> None:
    with pytest.raises(ScenarioError, match=allowed) as error:
        load_scenario("paper-square", **override)
    assert error.value.field == field


def test_largest_corner_radius_fits_the_square() -> None:
    square = [(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0)]
    assert geometry.max_corner_radius(square) == pytest.approx(10.0)
    scenario = load_scenario("paper-square", **{"reference.corner_radius": 10.0})
    assert scenario.reference.corner_radius == 10.0
    reversal = [(0.0, 0.0), (5.0, 0.0), (0.0, 0.0)]
    assert geometry.max_corner_radius(reversal) == 0.0
