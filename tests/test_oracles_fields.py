"""Independent oracles for the spatial current fields (rhc_toolbox/world/fields.py).

Every expected value below is derived by hand from the formulas of the module docstring
(the double gyre of Shadden, Lekien & Marsden 2005 mapped onto a scenario's domain, the
Lamb–Oseen vortex, bilinear-in-space / linear-in-time grid interpolation) at points
chosen so that sin, cos and the interpolation weights are simple numbers. The domains,
centres, drifts and grids are asymmetric (s_x ≠ s_y, non-uniform grid spacing, drift
with both components) so that a swapped pair or a wrong scale changes the answer.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from rhc_toolbox.config.scenario import DoubleGyreConfig, GridConfig, Scenario, VortexConfig
from rhc_toolbox.errors import FieldExtentError
from rhc_toolbox.world.currents import GaussMarkovField
from rhc_toolbox.world.fields import (
    DoubleGyreField,
    ExpressionField,
    GridField,
    VortexField,
    field_of,
    make_field,
)
from rhc_toolbox.world.gridfile import GridData

# U = 0.3 m/s, period 8 s, ε = 0.25 on [10, 70] × [−5, 15]: s_x = 30 m, s_y = 20 m, so
# x = 10 + 30 x̂, y = −5 + 20 ŷ and the v scale is U s_y/s_x = 0.2 m/s.
GYRE = DoubleGyreConfig(amplitude=0.3, period=8.0, epsilon=0.25, domain=(10.0, -5.0, 70.0, 15.0))

# Γ = 3 m²/s, r_c = 2 m, centre (3, −2) at t = 0, drift (0.4, −0.1) m/s: at t = 5 s the
# centre is at (5, −2.5).
VORTEX = VortexConfig(circulation=3.0, core_radius=2.0, centre=(3.0, -2.0), drift=(0.4, -0.1))


def gyre_at(points: list[tuple[float, float]], t: float) -> np.ndarray:
    return DoubleGyreField(GYRE).velocity(np.array(points, dtype=float), t)


# --------------------------------------------------------------------------- double gyre


def test_double_gyre_at_t0_hand_values() -> None:
    """At t = 0: a = 0, b = 1, f = x̂, so u = −U sin(πx̂) cos(πŷ), v = 0.2 cos(πx̂) sin(πŷ).

    - gyre centres (x̂, ŷ) = (0.5, 0.5) → (25, 5) and (1.5, 0.5) → (55, 5): (0, 0);
    - bottom edge (0.5, 0) → (25, −5): u = −U = −0.3, v = 0;
    - (0.25, 0.25) → (17.5, 0): u = −0.3·½ = −0.15, v = 0.2·½ = 0.1;
    - separatrix x̂ = 1, ŷ = 0.25 → (40, 0): u = 0, v = 0.2·cos π·sin(π/4) = −0.2·√2/2.
    """
    got = gyre_at([(25, 5), (55, 5), (25, -5), (17.5, 0), (40, 0)], 0.0)
    want = [(0, 0), (0, 0), (-0.3, 0), (-0.15, 0.1), (0, -0.2 * math.sqrt(0.5))]
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_double_gyre_at_a_quarter_period_hand_values() -> None:
    """At t = period/4 = 2 s, sin ωt = 1: a = ε = 0.25, b = 1 − 2ε = 0.5,
    f = 0.25x̂² + 0.5x̂, ∂f/∂x̂ = 0.5x̂ + 0.5.

    - x̂ = 1, ŷ = 0.25 → (40, 0): f = 0.75, ∂f = 1: u = −0.3 sin(3π/4) cos(π/4) = −0.15,
      v = 0.2 cos(3π/4) sin(π/4)·1 = −0.1;
    - x̂ = 2, ŷ = 0.5 → (70, 5): f = 2, ∂f = 1.5: u = 0, v = 0.2·1·1·1.5 = 0.3;
    - x̂ = 0, ŷ = 0.5 → (10, 5): f = 0, ∂f = b = 0.5: u = 0, v = 0.1;
    - the separatrix f = 1 sits at x̂ = √5 − 1 (x̂² + 2x̂ − 4 = 0): u = 0 at any ŷ.
    """
    xs = 10 + 30 * (math.sqrt(5) - 1)
    got = gyre_at([(40, 0), (70, 5), (10, 5), (xs, 0.0), (xs, 11.0)], 2.0)
    np.testing.assert_allclose(got[:3], [(-0.15, -0.1), (0, 0.3), (0, 0.1)], atol=1e-12)
    np.testing.assert_allclose(got[3:, 0], 0.0, atol=1e-12)
    assert abs(got[3, 1]) > 0.05  # the flow runs along the separatrix, not across


def test_double_gyre_at_three_quarters_of_a_period_and_periodic() -> None:
    """At t = 6 s, sin ωt = −1: a = −0.25, b = 1.5, ∂f/∂x̂ = −0.5x̂ + 1.5.

    - x̂ = 0, ŷ = 0.5 → (10, 5): v = 0.2·1.5 = 0.3, u = 0;
    - x̂ = 2, ŷ = 0.5 → (70, 5): f = −1 + 3 = 2, ∂f = 0.5: v = 0.1, u = 0;
    - the separatrix moved to x̂ = 3 − √5 (x̂² − 6x̂ + 4 = 0): u = 0 there.
    The field has the period 8 s: t = 6 + 8 gives the same values.
    """
    xs = 10 + 30 * (3 - math.sqrt(5))
    for t in (6.0, 14.0):
        got = gyre_at([(10, 5), (70, 5), (xs, 2.0)], t)
        np.testing.assert_allclose(got[:2], [(0, 0.3), (0, 0.1)], atol=1e-12)
        assert abs(got[2, 0]) < 1e-12


def test_double_gyre_is_divergence_free_in_metres() -> None:
    """ψ = (U s_y/π) ψ̂ makes the field divergence-free in metres: ∂u/∂x + ∂v/∂y = 0
    (central differences, h = 1e-4 m, error O(h²)) at generic points and times, while
    each term alone is O(1e-3) 1/s."""
    h = 1e-4
    for x, y, t in ((31.7, 3.3, 1.3), (58.2, -1.9, 5.1), (14.0, 12.5, 7.7)):
        pts = [(x + h, y), (x - h, y), (x, y + h), (x, y - h)]
        v = gyre_at(pts, t)
        dudx = (v[0, 0] - v[1, 0]) / (2 * h)
        dvdy = (v[2, 1] - v[3, 1]) / (2 * h)
        assert abs(dudx) > 3e-4
        assert abs(dudx + dvdy) < 1e-9


# --------------------------------------------------------------------------- vortex


def test_vortex_is_the_drift_at_its_moving_centre() -> None:
    """At r = 0 the swirl is zero (1 − exp(0) = 0 over r² + 1e-300): V = drift, at the
    centre (3, −2) at t = 0 and at (3, −2) + 5·(0.4, −0.1) = (5, −2.5) at t = 5."""
    field = VortexField(VORTEX)
    np.testing.assert_array_equal(field.velocity(np.array([[3.0, -2.0]]), 0.0), [[0.4, -0.1]])
    np.testing.assert_array_equal(field.velocity(np.array([[5.0, -2.5]]), 5.0), [[0.4, -0.1]])


def test_vortex_swirl_at_hand_radii() -> None:
    """Centre (5, −2.5) at t = 5; swirl speed Γ/(2π r)(1 − exp(−r²/r_c²)), counter-clockwise.

    - (7, −2.5): r = r_c = 2 along +x, tangential +y: 3/(4π)(1 − e⁻¹) = 0.150907668 m/s,
      V = (0.4, −0.1 + 0.150907668);
    - (6, 0.5): (r_x, r_y) = (1, 3), r² = 10, k = (3/2π)(1 − e^{−2.5})/10 = 0.0438272129:
      V = (0.4 − 3k, −0.1 + k) = (0.268518361, −0.056172787);
    - (5, −4.5): r = 2 along −y, tangential +x: V = (0.4 + 0.150907668, −0.1).
    """
    got = VortexField(VORTEX).velocity(np.array([[7.0, -2.5], [6.0, 0.5], [5.0, -4.5]]), 5.0)
    want = [(0.4, 0.050907668), (0.268518361, -0.056172787), (0.550907668, -0.1)]
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_vortex_swirl_peaks_at_the_documented_radius() -> None:
    """The swirl (1 − e^{−s²})/s·Γ/(2π r_c), s = r/r_c, peaks at s = 1.120906 with
    0.638172686·3/(4π) = 0.152352506 m/s (module docstring), and is smaller at s ± 10 %;
    far out (r = 1000 m) it is Γ/(2π r) = 4.7746e-4 m/s."""
    field = VortexField(dataclasses.replace(VORTEX, drift=(0.0, 0.0)))
    centre = np.array(VORTEX.centre)
    speeds = []
    for s in (1.120906 * 0.9, 1.120906, 1.120906 * 1.1, 500.0):
        p = centre + np.array([0.6, 0.8]) * s * VORTEX.core_radius
        speeds.append(float(np.linalg.norm(field.velocity(p[None], 0.0))))
    assert abs(speeds[1] - 0.152352506) < 1e-9
    assert speeds[0] < speeds[1] and speeds[2] < speeds[1]
    assert abs(speeds[3] - 3.0 / (2 * math.pi * 1000.0)) < 1e-12


def test_a_tiny_vortex_near_its_centre_still_turns_counter_clockwise() -> None:
    """The 1e-300 only keeps r = 0 finite; it must not flip the swirl where r² is below
    it. r_c = 1e-145 m (r_c² = 1e-290), a point at r = 1e-151 m on the +x side
    (r² = 1e-302, r²/r_c² = 1e-12): k = (3/2π)·1e-12/(1e-302 + 1e-300) > 0, so
    v = k·r_x = (3/2π)·1e-12·1e-151/1.01e-300 ≈ 4.727e136 m/s, positive (counter-clockwise;
    1 − exp(−1e-12) carries a relative rounding error ~1e-4, hence rel = 1e-3)."""
    tiny = VortexConfig(circulation=3.0, core_radius=1e-145, centre=(0.0, 0.0))
    got = VortexField(tiny).velocity(np.array([[1e-151, 0.0]]), 0.0)
    assert got[0, 0] == 0.0
    assert got[0, 1] == pytest.approx(3.0 / (2 * math.pi) * 1e-163 / 1.01e-300, rel=1e-3)


# --------------------------------------------------------------------------- the base


def test_expression_field_api_shapes_and_order() -> None:
    """No parameters (n_params = 0, shape (N, 0)); velocity keeps the order of the
    points, takes a flat (x, y), gives (0, 2) for no points; expression ignores θ;
    samplers built for 2 points stay right after 3 points were asked for."""
    field = VortexField(VORTEX)
    assert field.n_params == 0
    assert field.parameters().shape == (0, 0)
    field.reset(3, np.random.default_rng(0))
    assert field.parameters().shape == (3, 0)
    assert field.velocity(np.zeros((0, 2)), 0.0).shape == (0, 2)
    np.testing.assert_allclose(field.velocity([7.0, -2.5], 5.0), [[0.4, 0.050907668]], atol=1e-9)
    two = np.array([[5.0, -4.5], [7.0, -2.5]])
    want = [(0.550907668, -0.1), (0.4, 0.050907668)]
    np.testing.assert_allclose(field.velocity(two, 5.0), want, atol=1e-9)
    field.velocity(np.zeros((3, 2)), 5.0)
    np.testing.assert_allclose(field.velocity(two, 5.0), want, atol=1e-9)
    xy, t = ca.SX.sym("p", 2), ca.SX.sym("s")
    f = ca.Function("f", [xy, t], [field.expression(xy, t, ca.SX(0, 1))])
    np.testing.assert_allclose(np.asarray(f([7.0, -2.5], 5.0)).ravel(), want[1], atol=1e-9)
    assert field.advance() is None
    with pytest.raises(NotImplementedError):
        ExpressionField().field(xy, t)


# --------------------------------------------------------------------------- grid

# x = [0, 2, 5] (non-uniform), y = [−1, 1], t = [0, 10]; u, v shaped (t, y, x).
U0 = [[1.0, 2.0, 4.0], [3.0, 5.0, 9.0]]
V0 = [[0.0, -1.0, -2.0], [1.0, 1.0, 1.0]]


def grid_data(t: tuple[float, ...] = (0.0, 10.0), nan: bool = False) -> GridData:
    u = np.array([U0, (np.array(U0) + 10.0).tolist()])[: len(t)]
    v = np.array([V0, (2.0 * np.array(V0)).tolist()])[: len(t)]
    if nan:
        u[:, 1, 2] = np.nan
    x, y = np.array([0.0, 2.0, 5.0]), np.array([-1.0, 1.0])
    return GridData(x=x, y=y, t=np.array(t), u=u, v=v)


def grid(edge: str = "error", **kw: object) -> GridField:
    return GridField(GridConfig(file="not-read.npz", edge=edge), grid_data(**kw))  # type: ignore[arg-type]


def test_grid_at_nodes_midpoints_and_times() -> None:
    """By hand (u at t = 10 is u + 10, v at t = 10 is 2v):

    - node (2, 1), t = 0: (5, 1); node (5, −1), t = 10: (14, −4);
    - x = 3.5 (midway 2..5) on y = −1, t = 0: ((2 + 4)/2, (−1 − 2)/2) = (3, −1.5);
    - x = 3 (a third of 2..5), y = −1, t = 0: u = 2 + 2/3;
    - cell centre (1, 0), t = 0: ((1 + 2 + 3 + 5)/4, (0 − 1 + 1 + 1)/4) = (2.75, 0.25);
      at t = 5 (half way): (2.75 + 5, (0.25 + 0.5)/2) = (7.75, 0.375);
    - node (0, −1) at t = 2.5: (1 + 2.5, 0).
    """
    g = grid()
    pts = np.array([[2.0, 1.0], [3.5, -1.0], [3.0, -1.0], [1.0, 0.0], [0.0, -1.0]])
    at0 = g.velocity(pts, 0.0)
    np.testing.assert_allclose(at0[:4], [(5, 1), (3, -1.5), (2 + 2 / 3, -4 / 3), (2.75, 0.25)])
    np.testing.assert_allclose(g.velocity(np.array([[5.0, -1.0]]), 10.0), [(14, -4)])
    np.testing.assert_allclose(g.velocity(np.array([[1.0, 0.0]]), 5.0), [(7.75, 0.375)])
    np.testing.assert_allclose(g.velocity(np.array([[0.0, -1.0]]), 2.5), [(3.5, 0.0)])


def test_grid_clamps_outside_its_extent() -> None:
    """edge = "clamp" holds the edge values (not CasADi's linear extrapolation):
    (7, 3) → (5, 1): (9, 1); (−3, −4) at t = 20 → (0, −1) at t = 10: (11, 0);
    (8, 0) → (5, 0): ((4 + 9)/2, (−2 + 1)/2) = (6.5, −0.5); t = −5 → t = 0."""
    g = grid("clamp")
    np.testing.assert_allclose(
        g.velocity(np.array([[7.0, 3.0], [8.0, 0.0]]), 0.0), [(9, 1), (6.5, -0.5)]
    )
    np.testing.assert_allclose(g.velocity(np.array([[-3.0, -4.0]]), 20.0), [(11, 0)])
    np.testing.assert_allclose(g.velocity(np.array([[-3.0, -4.0]]), -5.0), [(1, 0)])
    # the symbolic expression clamps as well (the plant's RK4 stages use it)
    xy, t = ca.SX.sym("xy", 2), ca.SX.sym("t")
    f = ca.Function("f", [xy, t], [g.field(xy, t)])
    np.testing.assert_allclose(np.asarray(f([7.0, 3.0], 0.0)).ravel(), [9, 1])
    np.testing.assert_allclose(np.asarray(f([-3.0, 8.0], 30.0)).ravel(), [13, 2])


def test_grid_error_edge_accepts_the_closed_extent_and_names_the_first_outsider() -> None:
    """edge = "error": the extent is closed (corners at t = 0 and t = 10 are inside);
    just outside in x, y or t raises naming the (1-based) vehicle, its position and
    time and the extent."""
    g = grid()
    corners = np.array([[0.0, -1.0], [5.0, 1.0], [0.0, 1.0], [5.0, -1.0]])
    for t in (0.0, 10.0):
        g.velocity(corners, t)
    extent = "x ∈ [0, 5] m, y ∈ [-1, 1] m, t ∈ [0, 10] s"
    cases = [
        ([[1.0, 0.0], [5.5, 0.0], [9.0, 9.0]], 3.0, "vehicle 2 at (x, y) = (5.5, 0) m, t = 3 s"),
        ([[-0.25, 0.0]], 3.0, "vehicle 1 at (x, y) = (-0.25, 0) m, t = 3 s"),
        ([[1.0, 0.0], [1.0, 0.0], [1.0, 1.5]], 3.0, "vehicle 3 at (x, y) = (1, 1.5) m"),
        ([[1.0, -1.5]], 3.0, "vehicle 1 at (x, y) = (1, -1.5) m"),
        ([[1.0, 0.0]], 10.5, "vehicle 1 at (x, y) = (1, 0) m, t = 10.5 s"),
        ([[1.0, 0.0]], -0.5, "t = -0.5 s"),
    ]
    for pts, t, text in cases:
        with pytest.raises(FieldExtentError) as info:
            g.velocity(np.array(pts), t)
        message = str(info.value)
        assert info.value.field == "current.grid"
        assert text in message and f"outside the grid's extent {extent}" in message
        assert "(edge = 'error'; edge = 'clamp' holds the edge values)" in message
    # clamp never checks the extent
    grid("clamp").velocity(np.array([[9.0, 9.0]]), 30.0)


def test_a_grid_with_three_times_is_linear_in_each_interval() -> None:
    """t = [0, 10, 30] with u = 1, 3, 7 and v = 0, −2, 2 at every node: at t = 20 (half
    of the second interval) V = (5, 0); t = 30 is inside, t = 40 is outside (error) or
    the last slice (clamp)."""
    ones = np.ones((2, 3))
    d = GridData(
        x=np.array([0.0, 2.0, 5.0]),
        y=np.array([-1.0, 1.0]),
        t=np.array([0.0, 10.0, 30.0]),
        u=np.array([ones, 3 * ones, 7 * ones]),
        v=np.array([0 * ones, -2 * ones, 2 * ones]),
    )
    g = GridField(GridConfig(file="not-read.npz"), d)
    p = np.array([[1.0, 0.0]])
    np.testing.assert_allclose(g.velocity(p, 20.0), [(5, 0)])
    np.testing.assert_allclose(g.velocity(p, 5.0), [(2, -1)])
    np.testing.assert_allclose(g.velocity(p, 30.0), [(7, 2)])
    with pytest.raises(FieldExtentError, match="t = 40 s"):
        g.velocity(p, 40.0)
    clamp = GridField(GridConfig(file="not-read.npz", edge="clamp"), d)
    np.testing.assert_allclose(clamp.velocity(p, 40.0), [(7, 2)])


def test_the_grid_expression_calls_the_named_interpolants() -> None:
    """The plant's expression of a grid calls two interpolants named ``grid_u`` and
    ``grid_v`` (the names the printed expression and the generated C show for the
    lookups), on the clamped query."""
    xy, t = ca.MX.sym("xy", 2), ca.MX.sym("t")
    text = str(grid().field(xy, t))
    assert "grid_u(" in text and "grid_v(" in text
    assert "fmin(5,fmax(0,xy[0]))" in text and "fmin(10,fmax(0,t))" in text


@pytest.mark.skipif(np.finfo(np.longdouble).nmant <= 52, reason="longdouble is float64 here")
def test_the_extent_check_judges_the_point_the_field_is_evaluated_at() -> None:
    """Positions are taken as float64 both for the extent check and for the evaluation:
    x = 5 + 2⁻⁶⁰ in extended precision rounds to the edge x = 5.0, so it is inside (no
    error) and gets the edge value u = (4 + 9)/2 = 6.5, v = (−2 + 1)/2 = −0.5 at y = 0."""
    x = np.longdouble(5) + np.longdouble(2) ** -60
    assert x > 5
    p = np.array([[x, np.longdouble(0)]], dtype=np.longdouble)
    np.testing.assert_allclose(grid().velocity(p, 0.0), [(6.5, -0.5)])


def test_a_steady_grid_holds_its_slice_at_every_time() -> None:
    """One time slice: the field is steady (the same bilinear values at t = −7, 3 and
    100 s) and edge = "error" does not check the time; space is still checked."""
    g = grid(t=(3.0,))
    for t in (-7.0, 3.0, 100.0):
        np.testing.assert_allclose(
            g.velocity(np.array([[1.0, 0.0], [3.5, -1.0]]), t), [(2.75, 0.25), (3, -1.5)]
        )
    with pytest.raises(FieldExtentError, match="vehicle 1"):
        g.velocity(np.array([[5.5, 0.0]]), 3.0)


def test_a_steady_grid_is_steady_bit_for_bit() -> None:
    """Steady means independent of time: at the grid's nodes (bilinear weights 0 or 1)
    the value is exactly the slice's node value at every time, 200 random times in
    [−10, 10] s around the slice's t = 3 s included (random node values, so no rounding
    is exact by luck)."""
    rng = np.random.default_rng(4)
    d = grid_data(t=(3.0,))
    d = GridData(x=d.x, y=d.y, t=d.t, u=rng.random((1, 2, 3)), v=rng.random((1, 2, 3)))
    g = GridField(GridConfig(file="not-read.npz"), d)
    nodes = np.array([[x, y] for y in d.y for x in d.x])
    want = np.stack([d.u[0].ravel(), d.v[0].ravel()], axis=1)
    for t in rng.uniform(-10.0, 10.0, 200):
        np.testing.assert_array_equal(g.velocity(nodes, float(t)), want)


def test_nan_in_the_grid_is_an_error_under_both_edges() -> None:
    """u is NaN at node (5, 1): a vehicle there is an error under "clamp" and "error",
    naming the first such vehicle (vehicle 2 of [ok, NaN, NaN])."""
    for edge in ("clamp", "error"):
        g = grid(edge, nan=True)
        np.testing.assert_allclose(g.velocity(np.array([[0.0, -1.0]]), 0.0), [(1, 0)])
        with pytest.raises(FieldExtentError) as info:
            g.velocity(np.array([[0.0, -1.0], [5.0, 1.0], [5.0, 1.0]]), 0.0)
        message = str(info.value)
        assert info.value.field == "current.grid"
        assert (
            "vehicle 2 at (x, y) = (5, 1) m, t = 0 s is where the grid has no value (NaN)"
            in message
        )
        assert "current.grid.margin grows it" in message


def test_grid_reads_its_file_only_without_data(tmp_path: Path) -> None:
    """Without ``data`` the grid is read from ``config.file`` (an .npz written here);
    with ``data`` the file is not read (a missing file is no error)."""
    d = grid_data()
    path = tmp_path / "g.npz"
    np.savez(path, x=d.x, y=d.y, t=d.t, u=d.u, v=d.v)
    g = GridField(GridConfig(file=str(path)))
    np.testing.assert_allclose(g.velocity(np.array([[1.0, 0.0]]), 5.0), [(7.75, 0.375)])
    other = GridData(x=d.x, y=d.y, t=d.t, u=d.u + 100.0, v=d.v)
    g2 = GridField(GridConfig(file=str(path)), other)
    np.testing.assert_allclose(g2.velocity(np.array([[1.0, 0.0]]), 5.0), [(107.75, 0.375)])
    assert g2.data is other


# --------------------------------------------------------------------------- selection


def test_field_of_and_make_field_pick_the_given_table(paper: Scenario) -> None:
    """field_of takes the double gyre before the vortex before the grid, None when no
    sub-table is given; make_field falls back to the Gauss–Markov field."""
    g = GridConfig(file="x.npz")
    assert isinstance(field_of(GYRE, VORTEX, g), DoubleGyreField)
    assert field_of(GYRE, VORTEX, g).config is GYRE  # type: ignore[union-attr]
    v = field_of(None, VORTEX, g)
    assert isinstance(v, VortexField) and v.config is VORTEX
    with pytest.raises(Exception, match=r"x\.npz"):  # the grid is read from its file
        field_of(None, None, g)
    assert field_of(None, None, None) is None
    gm = make_field(paper.current)
    assert isinstance(gm, GaussMarkovField) and gm.config is paper.current
    vortex = dataclasses.replace(paper.current, kind="vortex", vortex=VORTEX)
    made = make_field(vortex)
    assert isinstance(made, VortexField) and made.config is VORTEX
    gyre = dataclasses.replace(paper.current, kind="double-gyre", double_gyre=GYRE)
    assert isinstance(make_field(gyre), DoubleGyreField)


def test_make_field_reads_a_grid_table(paper: Scenario, tmp_path: Path) -> None:
    """kind = "grid" makes the gridded field of the table's file (not the Gauss–Markov
    fallback): its value at the cell centre (1, 0), t = 5 is the hand value (7.75, 0.375)."""
    d = grid_data()
    path = tmp_path / "g.npz"
    np.savez(path, x=d.x, y=d.y, t=d.t, u=d.u, v=d.v)
    table = GridConfig(file=str(path))
    made = make_field(dataclasses.replace(paper.current, kind="grid", grid=table))
    assert isinstance(made, GridField) and made.config is table
    np.testing.assert_allclose(made.velocity(np.array([[1.0, 0.0]]), 5.0), [(7.75, 0.375)])
