"""Boundaries: every comparison that decides a count or a branch, pinned at the edge.

Issue 26 (1). Each test puts a value *exactly* on a threshold and one floating-point step
(``np.nextafter``) to either side, so that turning a ``<`` into ``<=`` (or a half-open
interval into a closed one) fails a test. The oracle of each test is the convention as
documented (DESIGN.md §3, the docstrings named there), with the numbers chosen so that
the distances are exact in binary (e.g. d_safe = 1.5, offsets along one axis, the
Pythagorean (0.75, 1, 1.25)); no expected value comes from other toolbox code or a
recorded file.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rhc_toolbox.config.options import SMCPSOOptions
from rhc_toolbox.config.scenario import CommunicationConfig, Scenario
from rhc_toolbox.control import reach
from rhc_toolbox.control.desired_motion import MotionBounds
from rhc_toolbox.control.problem import ProblemParameters, ProblemSettings, RHCProblem
from rhc_toolbox.sim import metrics
from rhc_toolbox.sim.links import Links
from rhc_toolbox.solvers.collision import collision_repair_function
from rhc_toolbox.solvers.smc import penultimate_function
from rhc_toolbox.stability.gains import eq21_conditions, eq24_condition, eq25_condition
from rhc_toolbox.world.formation import Formation
from rhc_toolbox.world.reference import PolylineReference
from tests.helpers import asymmetric_settings

D_SAFE = 1.5  # exact square 2.25
DT = 0.5
U_MAX = 2.0
OMEGA_MAX = 1.0  # ≠ u_max, so a bound read from the wrong input shows


def below(x: float) -> float:
    """The largest double below ``x``."""
    return float(np.nextafter(x, -np.inf))


def above(x: float) -> float:
    """The smallest double above ``x``."""
    return float(np.nextafter(x, np.inf))


def settings(horizon: int = 1, n_others: int = 1, **changes: float) -> ProblemSettings:
    fixed = {"dt": DT, "d_safe": D_SAFE, "u_max": U_MAX, "omega_max": OMEGA_MAX}
    return asymmetric_settings(horizon=horizon, n_others=n_others, **{**fixed, **changes})


def params(horizon: int, others: np.ndarray, **changes: np.ndarray) -> ProblemParameters:
    M = horizon
    base = ProblemParameters(
        eta0=np.zeros(3),
        eta_d=np.zeros((M + 1, 3)),
        u_d=np.zeros(M + 1),
        omega_d=np.zeros(M),
        current=np.zeros(2),
        others=others,
    )
    return dataclasses.replace(base, **changes)


# -- metrics: collisions (2ρ), windows, steady window --------------------------------------

TWO_RHO = 1.0  # 2ρ with the paper's ρ = 0.5 m
PAPER_WINDOWS = ((40.0, 80.0), (80.0, 120.0), (120.0, 160.0))


def test_a_collision_is_a_distance_strictly_below_two_rho() -> None:
    """Oracle: DESIGN.md §3 "a collision is a pairwise distance below 2ρ": a distance of
    exactly 2ρ is no event, one ulp below is one event (start = end = its sample)."""
    time = np.array([0.0, 1.0, 2.0])
    at = np.array([[2.0], [TWO_RHO], [2.0]])
    assert metrics.collision_events(time, at, TWO_RHO, [(0, 1)]) == []
    inside = np.array([[2.0], [below(TWO_RHO)], [2.0]])
    (event,) = metrics.collision_events(time, inside, TWO_RHO, [(0, 1)])
    assert (event.pair, event.start, event.end) == ((0, 1), 1.0, 1.0)
    assert event.min_distance == below(TWO_RHO)
    assert metrics.collisions_per_window(time, at, TWO_RHO, ((0.0, 3.0),)) == (0,)
    assert metrics.collisions_per_window(time, inside, TWO_RHO, ((0.0, 3.0),)) == (1,)


def test_the_result_counts_collisions_below_two_rho_not_below_d_safe(short: Scenario) -> None:
    """Oracle: DESIGN.md §3: the collision metric's threshold is 2ρ (here 2·0.5 = 1 m),
    not the controller's d_safe (1.4 m)."""
    from rhc_toolbox.sim.result import SimulationResult

    threshold = SimulationResult.collision_threshold.fget  # type: ignore[attr-defined]
    fake = type("R", (), {"scenario": short})()
    assert threshold(fake) == 2 * 0.5
    assert short.controller.d_safe == 1.4


def _one_sample_event(t_event: float) -> tuple[int, ...]:
    """Windows hit by a one-sample event at ``t_event`` (other samples far apart)."""
    time = np.array([0.0, t_event, 200.0])
    distances = np.array([[5.0], [0.0], [5.0]])
    return metrics.collisions_per_window(time, distances, TWO_RHO, PAPER_WINDOWS)


@pytest.mark.parametrize(
    ("t_event", "expected"),
    [
        (below(40.0), (0, 0, 0)),  # before the first window
        (40.0, (1, 0, 0)),  # [40, …: closed at its start
        (below(80.0), (1, 0, 0)),
        (80.0, (0, 1, 0)),  # … 80): open at its end, so 80 s is the second window's
        (below(120.0), (0, 1, 0)),
        (120.0, (0, 0, 1)),
        (160.0, (0, 0, 1)),  # the last window is closed: [120, 160]
        (above(160.0), (0, 0, 0)),
    ],
)
def test_corner_windows_are_half_open_the_last_closed(
    t_event: float, expected: tuple[int, ...]
) -> None:
    """Oracle: DESIGN.md §3 and ``collisions_per_window``'s docstring: windows [40, 80),
    [80, 120), [120, 160] (the last closed); an event exactly at an edge belongs to the
    window that starts there."""
    assert _one_sample_event(t_event) == expected


def test_an_event_across_a_window_edge_counts_once_where_it_starts() -> None:
    """Oracle: DESIGN.md §3: the README's event 79.8 s → 80.4 s is one observation in
    [40, 80), not one in each; one that starts before every window counts in the first
    window it reaches (here from 39.8 s to 40.0 s: it reaches 40 s); one that ends
    before 40 s meets no window."""
    time = np.round(np.arange(0.0, 160.0 + 1e-9, 0.2), 10)
    for (lo, hi), expected in [
        ((79.8, 80.4), (1, 0, 0)),
        ((80.0, 80.4), (0, 1, 0)),
        ((39.8, 40.0), (1, 0, 0)),
        ((39.0, 39.8), (0, 0, 0)),
        ((119.8, 160.0), (0, 1, 0)),
    ]:
        d = np.where((time >= lo - 1e-9) & (time <= hi + 1e-9), 0.5, 3.0)[:, None]
        got = metrics.collisions_per_window(time, d, TWO_RHO, PAPER_WINDOWS)
        assert got == expected, (lo, hi)


def test_two_events_of_one_pair_in_one_window_are_one_observation() -> None:
    """Oracle: DESIGN.md §3: one 0/1 observation per window, however many events."""
    time = np.arange(40.0, 80.0, 1.0)
    d = np.full((time.size, 1), 3.0)
    d[[3, 10]] = 0.2
    assert len(metrics.collision_events(time, d, TWO_RHO, [(0, 1)])) == 2
    assert metrics.collisions_per_window(time, d, TWO_RHO, PAPER_WINDOWS) == (1, 0, 0)


def test_three_vehicles_have_three_pairs_in_lexicographic_order() -> None:
    """Oracle: N = 3 (≠ 4): the pairs are (0,1), (0,2), (1,2) and column c of
    ``pairwise_distances`` is the Euclidean distance of pair c, by hand."""
    assert metrics.vehicle_pairs(3) == ((0, 1), (0, 2), (1, 2))
    assert metrics.vehicle_pairs(1) == ()
    states = np.array([[[0.0, 0.0, 0.0], [3.0, 4.0, 1.0], [0.0, -1.0, 2.0]]])
    np.testing.assert_array_equal(metrics.pairwise_distances(states), [[5.0, 1.0, 34**0.5]])
    assert metrics.pairwise_distances(states[:, :1]).shape == (1, 0)


def test_steady_window_is_the_last_w_seconds_open_at_its_start() -> None:
    """Oracle: ``steady_error``'s docstring t ∈ (T − w, T]: on the paper's grid
    t_k = 0.2 k, T = 160, w = 20 it is the last 100 samples (k = 701..800); the sample at
    exactly 140 s is out, the one at 140.2 s in."""
    time = np.arange(801) * 0.2
    errors = np.zeros(801)
    errors[700] = 1e6  # t = 140 s: outside
    errors[701:] = 2.0
    assert metrics.steady_error(time, errors, 20.0) == 2.0
    errors[701] = 102.0  # t = 140.2 s: inside, the mean moves by 100/100
    assert metrics.steady_error(time, errors, 20.0) == pytest.approx(3.0, abs=1e-12)
    exact = np.array([0.0, 1.0, 2.0, 3.0])  # T = 3, w = 2: (1, 3] holds t = 2, 3
    assert metrics.steady_error(exact, np.array([9.0, 9.0, 1.0, 3.0]), 2.0) == 2.0


# -- the problem: h^m, step 0, M = 1, N = 1, clipping -------------------------------------


def _indicator(problem: RHCProblem, p: ProblemParameters, z: np.ndarray) -> np.ndarray:
    return np.asarray(problem.collision_indicator(z, problem.pack(p))).ravel()


@pytest.mark.parametrize(("dy", "h"), [(D_SAFE, 0.0), (below(D_SAFE), 1.0), (above(D_SAFE), 0.0)])
def test_h_is_one_strictly_closer_than_d_safe(dy: float, h: float) -> None:
    """Oracle: Eq. 10 as pinned in DESIGN.md §3, h^m = 1 when *closer than* d_safe:
    M = 1 (the last horizon step is also the first moved one), z = [u_0 = 1, ω_0 = 0],
    δt = 0.5 from the origin: η¹ = (0.5, 0); the other vehicle at (0.5, dy) is exactly
    |dy| away. The cost differs from the tracking cost by exactly δt·P·h."""
    problem = RHCProblem(settings(horizon=1))
    others = np.array([[[40.0, 40.0], [0.5, dy]]])
    p = params(1, others)
    z = np.array([1.0, 0.0])
    assert (dy * dy < D_SAFE**2) == bool(h)  # the premise, exact in binary
    np.testing.assert_array_equal(_indicator(problem, p, z), [h])
    packed = problem.pack(p)
    jump = problem.evaluate_cost(z, packed) - float(problem.tracking_cost(z, packed))
    assert jump == pytest.approx(DT * 50.0 * h, abs=1e-12)


def test_step_zero_is_never_charged() -> None:
    """Oracle: DESIGN.md §3, h^m for m = 1..M only: another vehicle *on* the measured
    pose at step 0 but 10 m away at step 1 gives no collision step."""
    problem = RHCProblem(settings(horizon=1))
    others = np.array([[[0.0, 0.0], [0.5, 10.0]]])
    np.testing.assert_array_equal(_indicator(problem, params(1, others), np.array([1.0, 0.0])), [0])


def test_a_single_vehicle_has_no_collision_terms() -> None:
    """Oracle: N = 1: no other vehicle, so h ≡ 0, no margins, and the cost is the
    tracking cost of Eq. 10 computed by hand: M = 1, δt = 0.5, z = [1, 0.4], η_d = (1, 0, 0)
    held, u_d = 0.5, ω_d = 0.1, V̂_c = 0: η_e⁰ = (1, 0, 0), η¹ = (0.5, 0, 0.2),
    η_e¹ = R(0.2)ᵀ(0.5, 0, −0.2), u_e⁰ = 1 − 0.5 = 0.5, ω_e⁰ = 0.4 − 0.1 = 0.3."""
    problem = RHCProblem(settings(horizon=1, n_others=0))
    p = params(
        1,
        np.zeros((0, 2, 2)),
        eta_d=np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
        u_d=np.array([0.5, 0.5]),
        omega_d=np.array([0.1]),
    )
    z = np.array([1.0, 0.4])
    packed = problem.pack(p)
    np.testing.assert_array_equal(np.asarray(problem.collision_indicator(z, packed)).ravel(), [0])
    assert problem.collision_margins(z, packed).shape == (0, 1)
    c, s = math.cos(0.2), math.sin(0.2)
    e1 = np.array([c * 0.5, -s * 0.5, -0.2])
    J = 0.5 * 2.0 * float(e1 @ e1) + DT * (0.3 * 1.0 + 0.04 * 0.5**2 + 0.07 * 0.3**2)
    assert problem.evaluate_cost(z, packed) == pytest.approx(J, abs=1e-14)


def test_ipopt_margin_is_zero_exactly_at_d_safe() -> None:
    """Oracle: the margins |p^m − o^m|² − d_safe² (g ≥ 0 feasible, problem docstring):
    0 at exactly d_safe, so the smooth constraint and h^m (strict) agree at the edge."""
    problem = RHCProblem(settings(horizon=1))
    others = np.array([[[40.0, 40.0], [0.5, D_SAFE]]])
    g = problem.collision_margins(np.array([1.0, 0.0]), problem.pack(params(1, others)))
    np.testing.assert_array_equal(np.asarray(g).ravel(), [0.0])


def test_clip_is_closed_at_each_inputs_own_bound() -> None:
    """Oracle: Eq. 12b–c, 0 ≤ u ≤ u_max and |ω| ≤ ω_max (closed): values on a bound stay,
    one ulp outside moves onto it; ω is clipped to ω_max = 1, not to u_max = 2."""
    problem = RHCProblem(settings(horizon=2, n_others=0))
    z = np.array([U_MAX, 0.0, OMEGA_MAX, -OMEGA_MAX])
    np.testing.assert_array_equal(problem.clip(z), z)
    out = np.array([above(U_MAX), below(0.0), above(OMEGA_MAX), below(-OMEGA_MAX)])
    np.testing.assert_array_equal(problem.clip(out), z)
    np.testing.assert_array_equal(problem.clip(np.array([1.5, 1.0, 1.5, -1.5])), [1.5, 1, 1, -1])


# -- collision repair (Alg. 3) -------------------------------------------------------------


@pytest.mark.parametrize("inside", [False, True])
def test_repair_acts_strictly_inside_d_safe(inside: bool) -> None:
    """Oracle: Alg. 3 "if |d| < d_safe": M = 2, δt = 0.5, z = [1, 1, 0, 0] from the origin
    gives p¹ = (0.5, 0), p² = (1, 0); the other vehicle is at (1, dy) at step 2 only.
    At dy = d_safe exactly nothing is repaired (z kept, flag 0, step 0, depth 0); one ulp
    inside, p² is moved away to d_safe + margin along −y, so by hand
    a = p²' − p¹ = (0.5, −(margin + ε)), u_1' = |a|/δt, ψ_1' = atan2(a_y, a_x),
    ω_0' = ψ_1'/δt, u_0 kept, and the step and depth of the intrusion are reported."""
    margin = 0.01
    problem = RHCProblem(settings(horizon=2))
    dy = below(D_SAFE) if inside else D_SAFE
    others = np.array([[[40.0, 40.0], [40.0, 40.0], [1.0, dy]]])
    repair = collision_repair_function(problem, margin)
    z = np.array([1.0, 1.0, 0.0, 0.0])
    z_new, flag, depth, step = (
        np.asarray(v).ravel() for v in repair(z, problem.pack(params(2, others)))
    )
    if not inside:
        np.testing.assert_array_equal(z_new, z)
        assert (flag[0], depth[0], step[0]) == (0, 0.0, 0)
        return
    shift = D_SAFE + margin - dy
    a = np.array([0.5, -shift])
    psi1 = math.atan2(a[1], a[0])
    np.testing.assert_allclose(z_new, [1.0, np.hypot(*a) / DT, psi1 / DT, 0.0], rtol=0, atol=1e-12)
    assert (flag[0], step[0]) == (0, 2)
    assert depth[0] == pytest.approx(D_SAFE - dy, abs=1e-15) and depth[0] > 0


# -- reach (collision_slots pruning) -------------------------------------------------------


def test_reach_keeps_strictly_inside_its_radius() -> None:
    """Oracle: reach's docstring: with |p^m − (p⁰ + mδtV̂_c)| ≤ mδt u_max, a vehicle
    farther than d_safe + mδt u_max (+ SLACK) at every step is dropped. M = 1: the radius
    is 1.5 + 0.5·2 + 10⁻⁶; a vehicle exactly on it is dropped, one ulp inside kept, and so
    is one exactly at d_safe + δt u_max (the closest an admissible step brings it is
    d_safe, not closer, but the pruning keeps it: SLACK is conservative). The current
    moves the centre: V̂_c = (0.5, 0) puts it at (0.25, 0)."""
    s = settings(horizon=1)
    radius = D_SAFE + 1 * DT * U_MAX + reach.SLACK
    current = np.array([0.5, 0.0])
    for x, kept in [(radius, False), (below(radius), True), (D_SAFE + DT * U_MAX, True)]:
        others = np.array([[[0.0, 0.0], [0.25 + x, 0.0]]])
        p = params(1, others, current=current)
        assert reach.reachable(p, s).tolist() == [kept], x
        positions = np.array([[[0.0, 0.0], [0.25, 0.0]], [[0.0, 0.0], [0.25 + x, 0.0]]])
        eta0 = np.zeros((2, 3))
        eta0[1, :2] = [0.25 + x - 0.25, 0.0]  # vehicle 1's own centre: far from vehicle 0
        fleet = reach.reachable_fleet(eta0, np.stack([current, np.zeros(2)]), positions, s)
        assert bool(fleet[0, 0]) == kept, x


# -- SMC (Alg. 2): Eq. 27 is strict ---------------------------------------------------------


@pytest.mark.parametrize(("u_max", "omega_max", "violates"), [
    (2.5, 1.5, True),  # speed exactly u_max
    (above(2.5), 1.5, False),
    (3.0, 1.0, True),  # turn rate exactly ω_max
    (3.0, above(1.0), False),
])  # fmt: skip
def test_eq27_fails_on_its_bounds(u_max: float, omega_max: float, violates: bool) -> None:
    """Oracle: Eq. 27 (strict: |ψ_e|/δt < ω_max and |p_e|/δt < u_max; the docstring of
    ``penultimate_function``: it fails when speed ≥ u_max or turn rate ≥ ω_max). M = 1, so
    η^{M−1} = η⁰ = (0, 0, 0.25); V̂_c = (0.25, −0.5), δt = 0.5; η_d(T) = (0.875, 0.75, 0.75),
    so the water-relative step is η_d(T) − p⁰ − δtV̂_c = (0.75, 1.0), |·| = 1.25: speed
    2.5 m/s, turn (0.75 − 0.25)/0.5 = 1 rad/s. The weight is the kernel of Eq. 26 around
    η_μ = η_d(T) − u_d δt (cos, sin)ψ_d(T), times violation_weight when it fails."""
    s = settings(horizon=1, n_others=0, u_max=u_max, omega_max=omega_max)
    problem = RHCProblem(s)
    options = SMCPSOOptions()
    p = params(
        1,
        np.zeros((0, 2, 2)),
        eta0=np.array([0.0, 0.0, 0.25]),
        eta_d=np.array([[0.0, 0.0, 0.0], [0.875, 0.75, 0.75]]),
        u_d=np.array([0.0, 0.4]),
        current=np.array([0.25, -0.5]),
    )
    out = np.asarray(penultimate_function(problem, options)(np.zeros(2), problem.pack(p))).ravel()
    assert (out[5], out[6]) == (2.5, 1.0)
    centre = np.array([0.875 - 0.4 * DT * math.cos(0.75), 0.75 - 0.4 * DT * math.sin(0.75)])
    kernel = math.exp(-0.5 * float(centre @ centre) / options.kernel_sigma**2)
    factor = options.violation_weight if violates else 1.0
    assert out[7] == pytest.approx(kernel * factor, rel=1e-12)


# -- formation and reference: switch times -------------------------------------------------


def _line_formation(transition: float = 0.0) -> Formation:
    reference = PolylineReference(np.array([[0.0, 0.0], [100.0, 0.0]]), 0.5)
    patterns = np.array([[[1.0, 0.0], [-1.0, 0.0]], [[0.0, 2.0], [0.0, -2.0]]])
    return Formation(
        reference, patterns, np.array([0.0, 80.0]), ("a", "b"), (1, 1), ((), ()),
        transition_time=transition,
    )  # fmt: skip


def test_a_pattern_is_active_from_its_start_time() -> None:
    """Oracle: the schedule of DESIGN.md §4 (P1 0–80 s, P2 80–120 s) read as half-open
    [start, next start): at exactly 80 s the second pattern's offsets, one ulp before the
    first's."""
    formation = _line_formation()
    offsets = formation.offsets_at([below(80.0), 80.0, 200.0])
    np.testing.assert_array_equal(offsets[0], [[1.0, 0.0], [-1.0, 0.0]])
    np.testing.assert_array_equal(offsets[1], [[0.0, 2.0], [0.0, -2.0]])
    np.testing.assert_array_equal(offsets[2], [[0.0, 2.0], [0.0, -2.0]])


def test_transition_blend_starts_at_the_switch_and_ends_after_t() -> None:
    """Oracle: ``offsets_at``: offsets blend linearly from the previous pattern to the new
    one over [start, start + T): α = (t − start)/T; T = 4 s: α = 0 at 80 s, 1/4 at 81 s,
    1 at 84 s and after; before the first switch no blend (α = 1 at t = 0)."""
    formation = _line_formation(transition=4.0)
    old, new = np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([[0.0, 2.0], [0.0, -2.0]])
    offsets = formation.offsets_at([0.0, 80.0, 81.0, 84.0, 90.0])
    for got, alpha in zip(offsets, [None, 0.0, 0.25, 1.0, 1.0], strict=True):
        want = old if alpha is None else (1 - alpha) * old + alpha * new
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def test_a_sharp_corner_belongs_to_the_next_segment() -> None:
    """Oracle: ``PolylineReference``: "the square's second side covers 40 ≤ t < 80 s":
    at exactly 40 s ψ_r = π/2, one ulp before 0; the position is the corner (20, 0)."""
    square = PolylineReference(
        np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0], [0.0, 20.0], [0.0, 0.0]]), 0.5
    )
    positions, headings = square.pose([below(40.0), 40.0, 80.0])
    np.testing.assert_allclose(headings, [0.0, math.pi / 2, math.pi], rtol=0, atol=1e-15)
    np.testing.assert_allclose(positions[1], [20.0, 0.0], rtol=0, atol=1e-12)


# -- links: arrival after exactly 1 + delay steps ------------------------------------------


@pytest.mark.parametrize("delay", [0, 2])
def test_a_broadcast_arrives_at_exactly_s_plus_one_plus_delay(delay: int) -> None:
    """Oracle: CommunicationConfig's docstring: sent at step s, received at step
    s + 1 + delay (not one step earlier, not later)."""
    links = Links(CommunicationConfig(delay=delay), 2)
    initial = np.zeros((2, 2, 3))
    links.reset(initial, np.random.default_rng(0))
    sent = np.ones((2, 2, 3))
    sent[..., 0] = 7.0
    for k in range(0, 2 + delay):
        if k == 0:
            links.beliefs(0, 2)
            links.send(0, sent)
            continue
        _, age = links.beliefs(k, 2)
        # vehicle 0's belief about vehicle 1: the initial (sent at −1) until 1 + delay
        assert age[0, 1] == (k if k == 1 + delay else k + 1), k
        links.send(k, sent)


# -- stability conditions: non-strict where the paper says ≥ / ≤ ---------------------------


def test_eq21_holds_with_equality_and_fails_one_ulp_past(paper: Scenario) -> None:
    """Oracle: Eq. 21 γK_x − q_x − r_uK_x² ≥ 0 (non-strict): γ = 2, K_x = 0.5, r_u = 1,
    q_x = 0.75 gives exactly 0 (holds); q_x one ulp larger fails. The ψ_e condition is
    the other one with its own (q_ψ, r_ω, K_ψ) = (0.05, 0.07, 0.35): 0.641425."""
    controller = dataclasses.replace(
        paper.controller, gamma=2.0, K_x=0.5, K_psi=0.35, Q=(0.75, 0.2, 0.05), R=(1.0, 0.07)
    )
    x, psi = eq21_conditions(controller)
    assert (x.value, x.holds) == (0.0, True)
    assert psi.value == pytest.approx(2 * 0.35 - 0.05 - 0.07 * 0.35**2, abs=1e-15)
    worse = dataclasses.replace(controller, Q=(above(0.75), 0.2, 0.05))
    x, _ = eq21_conditions(worse)
    assert x.value < 0 and not x.holds


def _motion(sup_u_d: float, sup_omega_d: float, top: float) -> MotionBounds:
    return MotionBounds(
        sup_u_d=sup_u_d, sup_u_d_raw=sup_u_d, sup_omega_d=sup_omega_d, top_current=top,
        transients=(), samples=1,
    )  # fmt: skip


def test_eq25_is_closed_at_its_bound(paper: Scenario) -> None:
    """Oracle: Eq. 25 0 < K_ψ ≤ (ω_max − sup|ω_jd|)/π (gains docstring: derived from
    Eq. 23b): with ω_max = 1.5, sup|ω_jd| = 0.25 the bound is 1.25/π; K_ψ on it holds,
    one ulp above fails, a tiny K_ψ > 0 holds (K_ψ = 0 itself the [controller] table
    refuses, so the strict lower end is the table's)."""
    vehicles = dataclasses.replace(paper.vehicles, omega_max=1.5)
    motion = _motion(0.5, 0.25, 0.3)
    bound = 1.25 / math.pi
    for k, holds in [(bound, True), (above(bound), False), (1e-9, True)]:
        c = eq25_condition(dataclasses.replace(paper.controller, K_psi=k), vehicles, motion)
        assert c.bound == pytest.approx(bound, rel=1e-15)
        assert c.holds == holds, k


def test_eq24_speed_condition_is_non_strict(paper: Scenario) -> None:
    """Oracle: the condition after Eq. 24, u_max ≥ 2 sup(u_jd + V_c): sup u_jd = 0.5,
    top V_c = 0.25 → 1.5; u_max = 1.5 holds, one ulp below fails."""
    motion = _motion(0.5, 0.0, 0.25)
    for u_max, holds in [(1.5, True), (below(1.5), False)]:
        vehicles = dataclasses.replace(paper.vehicles, u_max=u_max)
        c = eq24_condition(paper.controller, vehicles, motion)
        assert (c.bound, c.holds) == (1.5, holds)
