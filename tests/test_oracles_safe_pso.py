"""Oracles for safe-pso (``solvers/safe_pso.py``): its search objective at every option,
at values other than the defaults, against penalties worked out by hand on plans whose
predicted positions are known exactly (straight lines, no current), with two
neighbours that intrude to different depths at different steps; the ordering
``clearance_first`` imposes on two plans built for it; and what ``keep_plan`` does to
the warm start and so to the returned plan.

The problem is :data:`tests.helpers.ASYMMETRIC` with M = 3 and two other vehicles:
δt = 0.2 s, P = 50 (so δt·P = 10), d_safe = 1.4 m, u_max = 2 m/s; the margin is
δ = margin_steps·δt·u_max = 0.4·margin_steps m, the clearance radius d_c = d_safe + δ.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.config.options import CLEARANCE_PRIORITY, SafePSOOptions
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import FleetJob, solve_fleet
from rhc_toolbox.solvers.safe_pso import safe_objective
from tests.helpers import asymmetric_settings

M = 3
DT_P = 10.0
"""δt·P of the problem."""


@pytest.fixture(scope="module")
def small() -> RHCProblem:
    """M = 3, two other vehicles, u ∈ [0.5, 2] (so u_max − u_min ≠ u_max)."""
    problem = RHCProblem(asymmetric_settings(horizon=M, n_others=2, u_min=0.5))
    s = problem.settings
    assert (s.dt * s.collision_penalty, s.d_safe, s.u_max) == (DT_P, 1.4, 2.0)
    return problem


def params_with(
    path: np.ndarray, others: np.ndarray, psi0: float = 0.0, u_d: float = 1.0
) -> ProblemParameters:
    """The vehicle at ``path[0]`` heading ``psi0``, desired to follow ``path`` (M + 1, 2)
    at ``u_d``, no current; ``others`` (2, M + 1, 2)."""
    eta_d = np.column_stack([path, np.full(M + 1, psi0)])
    return ProblemParameters(
        eta0=eta_d[0].copy(),
        eta_d=eta_d,
        u_d=np.full(M + 1, u_d),
        omega_d=np.zeros(M),
        current=np.zeros(2),
        others=others,
    )


DRIVE = RHCProblem.join(np.column_stack([np.full(M, 1.0), np.zeros(M)]))
"""u = 1 m/s, ω = 0: from the origin heading ψ the vehicle is at 0.2·m·(cos ψ, sin ψ)."""
STAND = RHCProblem.join(np.zeros((M, 2)))
"""u = 0, ω = 0: the vehicle stays where it is."""

# Neighbour offsets from the driving vehicle's predicted position, steps m = 0..3
# (heading +x): A ahead then to port, B to starboard. Distances by hand (3-4-5 triangles):
#   A: m1 (1.7, 0) 1.7, m2 (0, 1.1) 1.1, m3 (1.5, 2.0) 2.5;
#   B: m1 (0, −1.85) 1.85, m2 (0, −2.1) 2.1, m3 (0.93, −1.24) 1.55.
# At m = 0 both sit deep inside d_safe, where no term may look (its sums run m = 1..M).
OFFSETS = np.array(
    [
        [[0.6, 0.8], [1.7, 0.0], [0.0, 1.1], [1.5, 2.0]],
        [[0.0, -0.5], [0.0, -1.85], [0.0, -2.1], [0.93, -1.24]],
    ]
)


def drive_problem(problem: RHCProblem, psi0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(p, predicted positions) of :data:`DRIVE` with :data:`OFFSETS` rotated by ψ0."""
    m = np.arange(M + 1)
    heading = np.array([math.cos(psi0), math.sin(psi0)])
    path = 0.2 * m[:, None] * heading[None, :]
    c, s = math.cos(psi0), math.sin(psi0)
    rotated = OFFSETS @ np.array([[c, s], [-s, c]])  # each offset rotated by ψ0
    p = problem.pack(params_with(path, path[None] + rotated, psi0))
    np.testing.assert_allclose(problem.trajectory(DRIVE, p)[:, :2], path, atol=1e-15)
    return p, path


def extra(problem: RHCProblem, options: SafePSOOptions, z: np.ndarray, p: np.ndarray) -> float:
    """The search objective less the one cost (or its tracking part)."""
    base = (
        problem.evaluate_cost(z, p)
        if options.objective == "shared"
        else float(problem.tracking_cost(z, p))
    )
    return float(safe_objective(problem, options)(z, p)) - base


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        # δ = 0.6, d_c = 2.0: depths A (0.5, 1.5, 0), B (0.25, 0, 0.75); Σ depth² =
        # 0.25 + 2.25 + 0.0625 + 0.5625 = 3.125; deepest 1.5 (A at m = 2, not B's 0.75).
        # clearance_first: 10·0.7·(10⁴·3·1.5² + 3.125) = 7·67503.125
        (SafePSOOptions(margin_steps=1.5, clearance_weight=0.7), 7.0 * 67503.125),
        # without it: 10·0.7·3.125
        (SafePSOOptions(margin_steps=1.5, clearance_weight=0.7, clearance_first=False), 21.875),
        # δ = 0.4, d_c = 1.8: depths A (0.25, 1.75, 0), B (0, 0, 0.625):
        # Σ = 0.0625 + 3.0625 + 0.390625 = 3.515625; 10·0.7·3.515625
        (SafePSOOptions(clearance_weight=0.7, clearance_first=False), 24.609375),
        # the default margin with clearance_first at weight 0.2: deepest 1.75:
        # 10·0.2·(10⁴·3·1.75² + 3.515625) = 2·(91875 + 3.515625)
        (SafePSOOptions(clearance_weight=0.2), 2.0 * 91878.515625),
        # the tracking objective: the same terms on the tracking part
        (
            SafePSOOptions(
                margin_steps=1.5, clearance_weight=0.7, clearance_first=False, objective="tracking"
            ),
            21.875,
        ),
        # passing preference only, range 2·d_safe = 2.8 m: B to starboard at m = 1, 2, 3
        # (port = −1, −1, −0.8): (0.95 + 0.7 + 0.8·1.25)/2.8 = 2.65/2.8; A to port or
        # dead ahead adds nothing: 10·0.4·2.65/2.8
        (
            SafePSOOptions(clearance_weight=0.0, starboard_weight=0.4, starboard_range=2.0),
            4.0 * 2.65 / 2.8,
        ),
        # range 1.5·d_safe = 2.1 m: B at 1.85 and 1.55 only: (0.25 + 0.8·0.55)/2.1
        (
            SafePSOOptions(clearance_weight=0.0, starboard_weight=0.4, starboard_range=1.5),
            4.0 * 0.69 / 2.1,
        ),
        # both terms: 21.875 + 4·2.65/2.8
        (
            SafePSOOptions(
                margin_steps=1.5,
                clearance_weight=0.7,
                clearance_first=False,
                starboard_weight=0.4,
                starboard_range=2.0,
            ),
            21.875 + 4.0 * 2.65 / 2.8,
        ),
    ],
)
def test_the_search_objective_is_the_cost_plus_the_hand_penalty(
    small: RHCProblem, options: SafePSOOptions, expected: float
) -> None:
    """J_search − J = δt·P·(w·(first + Σ_m Σ_i depth²) + w_s·starboard), each number of
    the parametrisation worked out by hand from :data:`OFFSETS` (see the comments)."""
    p, _ = drive_problem(small)
    assert extra(small, options, DRIVE, p) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("psi0", [math.pi / 2, -2.0])
def test_the_passing_preference_turns_with_the_heading(small: RHCProblem, psi0: float) -> None:
    """The same encounter with the vehicle heading ψ0 (the neighbours' offsets turned with
    it): starboard is to the right of the heading, not of +x, so the term is the same
    10·0.4·2.65/2.8 (and the clearance's 21.875 too, distances being unchanged)."""
    p, _ = drive_problem(small, psi0)
    options = SafePSOOptions(
        margin_steps=1.5, clearance_weight=0.7, clearance_first=False,
        starboard_weight=0.4, starboard_range=2.0,
    )  # fmt: skip
    assert extra(small, options, DRIVE, p) == pytest.approx(21.875 + 4.0 * 2.65 / 2.8, rel=1e-9)


def test_the_passing_preference_reads_the_heading_of_its_own_step(small: RHCProblem) -> None:
    """A plan that turns on the spot (u = 0, ω = 0.9 rad/s): ψ_m = 0.18·m at the origin.
    Neighbour A sits 1.4 m exactly to starboard of each step's heading,
    1.4·(sin ψ_m, −cos ψ_m), so port = −1 at every step; range 2·d_safe = 2.8 m: each
    step adds (2.8 − 1.4)/2.8 = 0.5, in all 10·0.4·1.5 = 6 (with the previous step's
    heading it would be 6·cos 0.18). B is 40 m off; no clearance term (weight 0)."""
    turn = RHCProblem.join(np.column_stack([np.zeros(M), np.full(M, 0.9)]))
    psi = 0.18 * np.arange(M + 1)
    a = 1.4 * np.column_stack([np.sin(psi), -np.cos(psi)])
    others = np.stack([a, np.full((M + 1, 2), 40.0)])
    p = small.pack(params_with(np.zeros((M + 1, 2)), others, u_d=0.0))
    np.testing.assert_allclose(small.trajectory(turn, p)[:, 2], psi, atol=1e-15)
    options = SafePSOOptions(clearance_weight=0.0, starboard_weight=0.4, starboard_range=2.0)
    assert extra(small, options, turn, p) == pytest.approx(6.0, rel=1e-9)


def two_plans(problem: RHCProblem) -> np.ndarray:
    """p for :data:`STAND` and :data:`DRIVE` from the origin heading +x, desired to stand
    still there. Neighbour A rides 1.56 m ahead of the driving plan (m ≥ 1); B sits at
    (−1.5, 0) at m = 1 and 20 m behind otherwise; both at (0, 0.5) at m = 0."""
    m = np.arange(M + 1)
    drive = np.column_stack([0.2 * m, np.zeros(M + 1)])
    a = drive + np.array([1.56, 0.0])
    b = np.array([[-20.0, 0.0], [-1.5, 0.0], [-20.0, 0.0], [-20.0, 0.0]])
    a[0] = b[0] = (0.0, 0.5)
    return problem.pack(params_with(np.zeros((M + 1, 2)), np.stack([a, b]), u_d=0.0))


def test_clearance_first_orders_two_plans_by_their_deepest_step(small: RHCProblem) -> None:
    """δ = 0.4, d_c = 1.8. STAND (at the origin): A at 1.76, 1.96, 2.16 m, depth 0.1 at
    m = 1; B at 1.5 m at m = 1, depth 0.75: Σ = 0.01 + 0.5625 = 0.5725, deepest 0.75.
    DRIVE: A 1.56 m ahead at every step, depth 0.6 three times; B at 1.7 m at m = 1,
    depth 0.25: Σ = 1.08 + 0.0625 = 1.1425, deepest 0.6. No step comes within d_safe
    (the one cost has no step penalty); STAND tracks the desired standstill exactly
    (cost 0), DRIVE does not.

    With clearance_first (weight 1): STAND 10·(10⁴·3·0.5625 + 0.5725) = 168755.725,
    DRIVE 10·(10⁴·3·0.36 + 1.1425) = 108011.425 on top of its cost: DRIVE ranks first,
    its worst step being shallower. Without: 5.725 and 11.425 — STAND ranks first
    (smaller sum, better tracking). At m = 0 both plans sit 0.5 m from both neighbours,
    which must not count."""
    p = two_plans(small)
    assert small.evaluate_cost(STAND, p) == 0.0
    assert float(small.collision_count(STAND, p)) == float(small.collision_count(DRIVE, p)) == 0
    first, summed = SafePSOOptions(), SafePSOOptions(clearance_first=False)
    assert extra(small, first, STAND, p) == pytest.approx(168755.725, rel=1e-9)
    assert extra(small, first, DRIVE, p) == pytest.approx(108011.425, rel=1e-9)
    assert extra(small, summed, STAND, p) == pytest.approx(5.725, rel=1e-9)
    assert extra(small, summed, DRIVE, p) == pytest.approx(11.425, rel=1e-9)
    by_first, by_sum = safe_objective(small, first), safe_objective(small, summed)
    assert float(by_first(DRIVE, p)) < float(by_first(STAND, p))
    assert float(by_sum(STAND, p)) < float(by_sum(DRIVE, p))
    assert CLEARANCE_PRIORITY == 1e4


# -- keep_plan: the warm start in the swarm -----------------------------------------


WARM = RHCProblem.join(np.array([[1.2, 0.1], [1.0, -0.2], [0.8, 0.3]]))
"""A plan inside the bounds; the desired motion below is its own rollout."""


def warm_params(problem: RHCProblem) -> ProblemParameters:
    """The desired path is :data:`WARM`'s Euler rollout from the origin (no current), the
    desired inputs its own, the others 40 m off: WARM's cost (and search objective) is 0."""
    x = y = psi = 0.0
    path = [(x, y, psi)]
    for u, omega in problem.split(WARM):
        x, y, psi = x + 0.2 * u * math.cos(psi), y + 0.2 * u * math.sin(psi), psi + 0.2 * omega
        path.append((x, y, psi))
    eta_d = np.array(path)
    return ProblemParameters(
        eta0=np.zeros(3),
        eta_d=eta_d,
        u_d=np.r_[problem.split(WARM)[:, 0], 0.8],
        omega_d=problem.split(WARM)[:, 1],
        current=np.zeros(2),
        others=np.full((2, M + 1, 2), 40.0),
    )


FROZEN: dict[str, Any] = {"particles": 5, "generations": 2, "c1": 0.0, "c2": 0.0}
"""c1 = c2 = 0 with zero initial velocities: no particle ever moves, so a solve returns the
initial particle of least search objective."""


def hand_pick(problem: RHCProblem, p: np.ndarray, seed: int, warm: np.ndarray | None) -> np.ndarray:
    """The initial swarm by hand — lower + (upper − lower)·U, U = rng.random((5, 6)), the
    warm start (if any) as particle 0 — and its particle of least one cost (the others
    are far: the search objective is the one cost)."""
    rng = np.random.default_rng(seed)
    X = problem.lower + (problem.upper - problem.lower) * rng.random((5, 2 * M))
    if warm is not None:
        X[0] = warm
    return X[int(np.argmin([problem.evaluate_cost(x, p) for x in X]))]


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize(
    ("keep_plan", "warm_start", "kept"),
    [(True, False, True), (False, True, True), (False, False, False), (True, True, True)],
)
def test_keep_plan_puts_the_given_plan_in_the_swarm_whatever_warm_start_says(
    small: RHCProblem, compiled: bool, keep_plan: bool, warm_start: bool, kept: bool
) -> None:
    """safe-pso warm-starts when ``keep_plan`` or ``warm_start`` is true. A frozen swarm
    returns its best initial particle: WARM (cost 0, the desired motion's own plan)
    when it is in the swarm, else the best of five uniform particles drawn by hand —
    not WARM (its cost by hand is > 0)."""
    params = warm_params(small)
    p = small.pack(params)
    assert small.evaluate_cost(WARM, p) == pytest.approx(0.0, abs=1e-24)
    options = SafePSOOptions(
        keep_plan=keep_plan, warm_start=warm_start, compiled=compiled, **FROZEN
    )
    solver = solvers.make("safe-pso", small, options)
    result = solver.solve(params, WARM, np.random.default_rng(9))
    expected = hand_pick(small, p, 9, WARM if kept else None)
    np.testing.assert_array_equal(small.join(result.inputs), expected)
    assert np.array_equal(expected, WARM) is kept


def test_each_fleet_job_keeps_its_own_plan(small: RHCProblem) -> None:
    """In one compiled fleet call three jobs with different warm starts (WARM, WARM with
    u scaled by 0.9, none), each desired to fly WARM; frozen swarms: job 0 returns WARM,
    job 1 its own plan if that beats its five hand-drawn particles (0.9·u is off the
    desired speed by 0.12, 0.1, 0.08 m/s — a small cost), job 2 its best hand-drawn
    particle: each job's pick by hand, with its own generator."""
    params = warm_params(small)
    p = small.pack(params)
    slower = WARM.copy()
    slower[:M] *= 0.9
    solver = solvers.make("safe-pso", small, SafePSOOptions(**FROZEN))
    assert solver.fleet is not None
    warms = [WARM, slower, None]
    jobs = [FleetJob(params, w, np.random.default_rng(20 + v)) for v, w in enumerate(warms)]
    results = solve_fleet(solver, jobs)
    picks = [small.join(r.inputs) for r in results]
    for v, w in enumerate(warms):
        np.testing.assert_array_equal(picks[v], hand_pick(small, p, 20 + v, w))
    np.testing.assert_array_equal(picks[0], WARM)
    np.testing.assert_array_equal(picks[1], slower)
    assert not any(np.array_equal(picks[2], w) for w in (WARM, slower))
