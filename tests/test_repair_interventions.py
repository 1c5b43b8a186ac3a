"""The mechanism studies' two interventions on Alg. 3 (issue 33, item 3).

``repair_first_input``: a close first waypoint is moved along the measured heading by
re-fitting u⁰ (the paper's Alg. 3 cannot move it). ``rank_repaired = False``: a particle
that went through Alg. 3 counts +∞ in that generation's ranking, so the applied plan never
comes out of a repair. Checked against distances and roots computed here, on the compiled
driver and the CasADi virtual machine alike, at M = 10 and at the last-step edge M = 1.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rhc_toolbox import solvers
from rhc_toolbox.config.options import SMCPSOOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.solvers.base import FleetJob, SolveStatus, solve_fleet
from rhc_toolbox.solvers.smc_pso import SMCPSOSolver
from tests.test_repair import SETTINGS, params_with, standing

CURRENT = np.array([0.1, 0.05])  # test_repair.params_with's current
MARGIN = 1e-6


def problem_of(M: int) -> RHCProblem:
    return RHCProblem(dataclasses.replace(SETTINGS, horizon=M))


def smc_of(problem: RHCProblem, compiled: bool = True, **options: object) -> SMCPSOSolver:
    backend = solvers.make("smc-pso", problem, particles=8, compiled=compiled, **options)
    assert isinstance(backend, SMCPSOSolver)
    return backend


def straight(problem: RHCProblem, speed: float = 1.0) -> np.ndarray:
    M = problem.horizon
    return problem.join(np.column_stack([np.full(M, speed), np.zeros(M)]))


@pytest.mark.parametrize("M", [10, 1])
@pytest.mark.parametrize("ahead", [0.0, 0.4])
def test_the_first_waypoint_moves_along_the_heading_to_d_safe(M: int, ahead: float) -> None:
    """A vehicle 1.35 m beside the line p¹(s) = p⁰ + δtV̂_c + s[1, 0] (ψ⁰ = 0) and
    ``ahead`` along it, at steps 0 and 1 only (far away after), 1.36 m from p¹ (s = 0.2):
    the repair slides p¹ along the heading to the root of |p¹(s) − o| = d_safe + margin
    nearest the old s with a speed in [0, 2] (computed here: the vehicle speeds up past it
    for ``ahead`` 0, slows down for 0.4), sets u⁰ = s/δt and keeps every later waypoint
    and heading."""
    problem = problem_of(M)
    dt, d_safe = SETTINGS.dt, SETTINGS.d_safe
    z = straight(problem)
    base = np.zeros(2) + dt * CURRENT  # p¹(s) = base + s·[1, 0]
    o = base + np.array([ahead, 1.35])
    passing = standing(60.0, 60.0, M)
    passing[:2] = o
    params = params_with(np.stack([passing, standing(60.0, 60.0, M)]), M)
    p = problem.pack(params)
    paper, flag = smc_of(problem).repair(np.tile(z, (8, 1)), p)
    assert flag[0] == 1  # the paper's Alg. 3 cannot move p¹
    np.testing.assert_array_equal(paper[0], z)
    repaired, flag = smc_of(problem, repair_first_input=True).repair(np.tile(z, (8, 1)), p)
    assert flag[0] == 0
    # |base + s e_x − o|² = R²: s = (o − base)_x ± sqrt(R² − (o − base)_y²)
    rel = o - base
    R = d_safe + MARGIN
    roots = rel[0] + np.array([-1.0, 1.0]) * np.sqrt(R**2 - rel[1] ** 2)
    feasible = roots[(roots >= 0) & (roots <= dt * SETTINGS.u_max)]
    s_new = feasible[np.argmin(np.abs(feasible - dt * 1.0))]
    assert repaired[0, 0] == pytest.approx(s_new / dt, abs=1e-12)
    old_path = problem.trajectory(z, p)
    new_path = problem.trajectory(repaired[0], p)
    assert (repaired[0, 0] > 1.0) == (ahead == 0.0)
    assert np.linalg.norm(new_path[1, :2] - o) == pytest.approx(R, abs=1e-9)  # out to R
    np.testing.assert_allclose(new_path[2:, :2], old_path[2:, :2], atol=1e-9)  # rest kept
    if M > 1:
        assert new_path[2, 2] == pytest.approx(old_path[2, 2], abs=1e-12)  # heading kept


def test_a_first_waypoint_no_speed_can_clear_stays_flagged() -> None:
    """The vehicle stands on the heading line where neither crossing is a speed in
    [u_min, u_max]: nothing moves, and the particle is flagged (it pays the penalty)."""
    problem = problem_of(10)
    dt = SETTINGS.dt
    o = dt * CURRENT + np.array([0.2, 0.0])  # on p¹ itself: roots at s = 0.2 ± 1.4
    params = params_with(np.stack([standing(*o, 10), standing(60.0, 60.0, 10)]), 10)
    z = straight(problem)
    repaired, flag = smc_of(problem, repair_first_input=True).repair(
        np.tile(z, (8, 1)), problem.pack(params)
    )
    assert flag[0] == 1
    assert repaired[0, 0] == z[0]


@settings(max_examples=60, deadline=None)
@given(
    u=st.lists(st.floats(0.0, 2.0), min_size=10, max_size=10),
    w=st.lists(st.floats(-np.pi / 2, np.pi / 2), min_size=10, max_size=10),
    ox=st.floats(-1.0, 3.0),
    oy=st.floats(-1.5, 1.5),
)
def test_first_input_repair_keeps_the_bounds_and_clears_when_unflagged(
    u: list[float], w: list[float], ox: float, oy: float
) -> None:
    problem = _PROBLEM
    params = params_with(np.stack([standing(ox, oy, 10), standing(60.0, 60.0, 10)]), 10)
    p = problem.pack(params)
    z = np.array(u + w)
    repaired, flag = _FIRST.repair(np.tile(z, (8, 1)), p)
    z_new = repaired[0]
    assert np.all(z_new >= problem.lower - 1e-12) and np.all(z_new <= problem.upper + 1e-12)
    traj = problem.trajectory(z_new, p)[1:, :2]
    distance = np.linalg.norm(params.others[:, 1:] - traj[None], axis=2).min()
    if flag[0] == 0:
        assert distance >= SETTINGS.d_safe - 1e-9
    before = np.linalg.norm(params.others[:, 1:] - problem.trajectory(z, p)[None, 1:, :2], axis=2)
    if before.min() >= SETTINGS.d_safe:
        np.testing.assert_array_equal(z_new, z)


_PROBLEM = problem_of(10)
_FIRST = smc_of(_PROBLEM, repair_first_input=True)


def crowded(problem: RHCProblem) -> tuple[np.ndarray, np.ndarray]:
    """A repairable particle (a vehicle 1 cm inside d_safe beside waypoint 5) and a free
    one, and the packed parameters."""
    M = problem.horizon
    z = straight(problem)
    path = problem.trajectory(z, problem.pack(params_with(np.stack([standing(60, 60, M)] * 2), M)))
    heading = path[6, :2] - path[4, :2]
    normal = np.array([-heading[1], heading[0]]) / np.linalg.norm(heading)
    spot = path[5, :2] + (SETTINGS.d_safe - 0.01) * normal
    params = params_with(np.stack([standing(*spot, M), standing(60.0, 60.0, M)]), M)
    free = problem.join(np.column_stack([np.full(M, 0.5), np.full(M, -0.4)]))
    return np.stack([z, free] * 4), problem.pack(params)


@pytest.mark.parametrize("compiled", [True, False])
def test_an_unranked_repaired_particle_costs_infinity_and_a_free_one_its_cost(
    compiled: bool,
) -> None:
    problem = _PROBLEM
    X, p = crowded(problem)
    ranked_costs, ranked = smc_of(problem, compiled).particle_costs(X, p)
    costs, as_ranked = smc_of(problem, compiled, rank_repaired=False).particle_costs(X, p)
    assert np.isfinite(ranked_costs[0])  # the paper ranks the repaired particle
    assert np.all(np.isinf(costs[0::2]))  # unranked: +inf
    np.testing.assert_array_equal(costs[1::2], ranked_costs[1::2])  # free: untouched
    np.testing.assert_array_equal(as_ranked, ranked)  # the repair itself is the same
    assert ranked_costs[1] == pytest.approx(float(problem.cost(X[1], p)), abs=1e-12)


@pytest.mark.parametrize("compiled", [True, False])
def test_with_repaired_particles_unranked_no_applied_plan_comes_out_of_a_repair(
    compiled: bool,
) -> None:
    """Solves beside a standing vehicle, where Alg. 3 works on most particles: by default
    some returned plans come out of a repair; unranked, none of the plans that may be
    applied does, each keeps d_safe, and a solve whose every particle had a close step
    is INFEASIBLE (the controller falls back) instead of returning a repaired plan."""
    problem = _PROBLEM
    spots = [(x, y) for x in (1.2, 1.6, 2.0) for y in (-1.0, 1.0)]
    repaired_best = {True: 0, False: 0}
    statuses = set()
    for rank in (True, False):
        backend = smc_of(problem, compiled, rank_repaired=rank, generations=10)
        for k, (x, y) in enumerate(spots):
            par = params_with(np.stack([standing(x, y, 10), standing(60.0, 60.0, 10)]), 10)
            result = backend.solve(par, rng=np.random.default_rng(k), diagnostics=True)
            assert result.diagnostics is not None and result.diagnostics.repair is not None
            if rank:
                assert result.status is SolveStatus.SUCCESS
            else:
                statuses.add(result.status)
            if not result.status.ok:
                continue
            repaired_best[rank] += result.diagnostics.repair.best_repaired
            if not rank:
                traj = problem.trajectory(problem.join(result.inputs), problem.pack(par))[1:, :2]
                assert np.linalg.norm(traj - np.array([x, y]), axis=1).min() >= SETTINGS.d_safe
    assert repaired_best[True] > 0
    assert repaired_best[False] == 0
    assert statuses == {SolveStatus.SUCCESS, SolveStatus.INFEASIBLE}


@pytest.mark.parametrize("field", ["rank_repaired", "repair_first_input"])
def test_the_interventions_are_options_checked_before_a_solver_is_built(field: str) -> None:
    with pytest.raises(ScenarioError, match=f"{field}.*true or false"):
        solvers.make("smc-pso", _PROBLEM, **{field: "no"})
    assert getattr(SMCPSOOptions(), field) is (field == "rank_repaired")  # the paper's


def test_a_fleet_step_with_repaired_particles_unranked_equals_its_single_solves() -> None:
    """The fleet-batched C call carries the ranking mode and the INFEASIBLE status: each
    job's result is its own solve's (the spots of the test above)."""
    problem = _PROBLEM
    backend = smc_of(problem, True, rank_repaired=False, generations=10)
    spots = [(1.2, -1.0), (1.2, 1.0), (2.0, 1.0)]
    params = [
        params_with(np.stack([standing(x, y, 10), standing(60.0, 60.0, 10)]), 10) for x, y in spots
    ]
    jobs = [FleetJob(par, None, np.random.default_rng(k)) for k, par in enumerate(params)]
    batched = solve_fleet(backend, jobs)
    single = [backend.solve(par, rng=np.random.default_rng(k)) for k, par in enumerate(params)]
    assert [r.status for r in batched] == [r.status for r in single]
    assert SolveStatus.INFEASIBLE in {r.status for r in single}
    for b, s in zip(batched, single, strict=True):
        np.testing.assert_array_equal(b.inputs, s.inputs)
