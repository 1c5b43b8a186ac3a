"""Collision repair (Alg. 3, Eq. 28) and RHPSO's rejection and yaw-rate repair."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rhc_toolbox.config.options import RHPSOOptions, SMCPSOOptions
from rhc_toolbox.control.problem import ProblemParameters, ProblemSettings, RHCProblem
from rhc_toolbox.solvers.rhpso import RHPSOSolver
from rhc_toolbox.solvers.smc_pso import SMCPSOSolver

SETTINGS = ProblemSettings(
    horizon=10,
    dt=0.2,
    gamma=2.0,
    Q=(0.2, 0.2, 0.02),
    R=(0.04, 0.04),
    collision_penalty=50.0,
    d_safe=1.4,
    u_min=0.0,
    u_max=2.0,
    omega_max=np.pi / 2,
    K_x=0.2,
    K_psi=0.2,
    n_others=2,
)


@pytest.fixture(scope="module")
def two_others() -> RHCProblem:
    return RHCProblem(SETTINGS)


def params_with(others: np.ndarray, M: int = 10) -> ProblemParameters:
    dt = 0.2
    m = np.arange(M + 1)
    return ProblemParameters(
        eta0=np.zeros(3),
        eta_d=np.column_stack([1.0 + 0.5 * dt * m, np.zeros(M + 1), np.zeros(M + 1)]),
        u_d=np.full(M + 1, 0.5),
        omega_d=np.zeros(M),
        current=np.array([0.1, 0.05]),
        others=others,
    )


def standing(x: float, y: float, M: int = 10) -> np.ndarray:
    return np.tile([x, y], (M + 1, 1))


FAR = standing(60.0, 60.0)


def min_distance_to_others(problem: RHCProblem, z: np.ndarray, params: ProblemParameters) -> float:
    traj = problem.trajectory(z, problem.pack(params))[1:, :2]
    return float(min(np.linalg.norm(traj - o[1:], axis=1).min() for o in params.others))


PARTICLE_AND_NEIGHBOUR = {
    "u": st.lists(st.floats(0.0, 2.0), min_size=10, max_size=10),
    "w": st.lists(st.floats(-np.pi / 2, np.pi / 2), min_size=10, max_size=10),
    "ox": st.floats(0.0, 3.0),
    "oy": st.floats(-1.0, 1.0),
}
"""A particle's speeds and yaw rates, and where the other vehicle stands."""


@pytest.fixture(scope="module")
def smc(two_others: RHCProblem) -> SMCPSOSolver:
    return SMCPSOSolver(two_others, SMCPSOOptions(particles=8))


@settings(max_examples=60, deadline=None)
@given(**PARTICLE_AND_NEIGHBOUR)
def test_repair_invariants(
    smc: SMCPSOSolver, u: list[float], w: list[float], ox: float, oy: float
) -> None:
    problem = smc.problem
    params = params_with(np.stack([standing(ox, oy), FAR]))
    p = problem.pack(params)
    z = np.array(u + w)
    X = np.tile(z, (8, 1))
    repaired, flag = smc.repair(X, p)
    z_new = repaired[0]
    assert np.all(z_new >= problem.lower - 1e-12) and np.all(z_new <= problem.upper + 1e-12)
    if flag[0] == 0:
        assert min_distance_to_others(problem, z_new, params) >= SETTINGS.d_safe - 1e-9
    if min_distance_to_others(problem, z, params) >= SETTINGS.d_safe:
        np.testing.assert_array_equal(z_new, z)  # nothing close: untouched
        assert flag[0] == 0


def test_repair_moves_a_waypoint_out(smc: SMCPSOSolver) -> None:
    problem = smc.problem
    M = problem.horizon
    z = problem.join(np.column_stack([np.full(M, 1.0), np.zeros(M)]))
    path = problem.trajectory(z, problem.pack(params_with(np.stack([FAR, FAR]))))[:, :2]
    # a vehicle stands beside waypoint 5, 1 cm inside d_safe; its neighbours stay outside
    heading = path[6] - path[4]
    normal = np.array([-heading[1], heading[0]]) / np.linalg.norm(heading)
    params = params_with(np.stack([standing(*(path[5] + (SETTINGS.d_safe - 0.01) * normal)), FAR]))
    p = problem.pack(params)
    assert min_distance_to_others(problem, z, params) == pytest.approx(SETTINGS.d_safe - 0.01)
    repaired, flag = smc.repair(np.tile(z, (8, 1)), p)
    assert flag[0] == 0
    assert not np.array_equal(repaired[0], z)
    assert min_distance_to_others(problem, repaired[0], params) >= SETTINGS.d_safe
    new_path = problem.trajectory(repaired[0], p)[:, :2]
    moved = np.linalg.norm(new_path - path, axis=1)
    assert moved[5] == pytest.approx(0.01, abs=1e-5)  # Eq. 28: out to d_safe
    np.testing.assert_allclose(np.delete(moved, 5), 0.0, atol=1e-9)  # every other waypoint kept
    costs, ranked = smc.particle_costs(np.tile(z, (8, 1)), p)
    np.testing.assert_array_equal(ranked[0], repaired[0])  # ranked as repaired
    assert costs[0] == pytest.approx(float(problem.tracking_cost(repaired[0], p)), abs=1e-12)


def test_unrepairable_particle_carries_the_penalty(smc: SMCPSOSolver) -> None:
    problem = smc.problem
    M = problem.horizon
    z = problem.join(np.column_stack([np.full(M, 1.0), np.zeros(M)]))
    p0 = problem.trajectory(z, problem.pack(params_with(np.stack([FAR, FAR]))))
    # the other vehicle rides exactly on our first predicted waypoint: m = 1 cannot move
    params = params_with(np.stack([p0[:, :2], FAR]))
    p = problem.pack(params)
    repaired, flag = smc.repair(np.tile(z, (8, 1)), p)
    assert flag[0] == 1
    costs, _ = smc.particle_costs(np.tile(z, (8, 1)), p)
    penalty = SETTINGS.dt * SETTINGS.collision_penalty  # δt·P per close step (one cost)
    assert costs[0] >= float(problem.tracking_cost(repaired[0], p)) + penalty


def test_rhpso_rejects_a_crossing_particle(two_others: RHCProblem) -> None:
    problem = two_others
    rhpso = RHPSOSolver(problem, RHPSOOptions(particles=4))
    M = problem.horizon
    z = problem.join(np.column_stack([np.full(M, 1.0), np.zeros(M)]))
    X = np.tile(z, (4, 1))
    free, _ = rhpso.particle_costs(X, problem.pack(params_with(np.stack([FAR, FAR]))))
    # a neighbour crossing our path: it sweeps down through x = 1 while we pass
    crossing = np.column_stack([np.full(M + 1, 1.0), 3.0 - 0.6 * np.arange(M + 1)])
    crossed, _ = rhpso.particle_costs(X, problem.pack(params_with(np.stack([crossing, FAR]))))
    assert np.all(crossed >= free + SETTINGS.dt * SETTINGS.collision_penalty)


def test_rhpso_heading_repair_zeroes_terminal_heading_error(two_others: RHCProblem) -> None:
    problem = two_others
    rhpso = RHPSOSolver(problem, RHPSOOptions(particles=4))
    params = params_with(np.stack([FAR, FAR]))
    p = problem.pack(params)
    M = problem.horizon
    z = problem.join(np.column_stack([np.full(M, 1.0), np.full(M, 0.3)]))
    X = np.tile(z, (4, 1))
    rhpso.objective(X, p, __import__("rhc_toolbox.solvers.swarm", fromlist=["Clock"]).Clock())
    psi_M = problem.trajectory(X[0], p)[-1, 2]
    assert psi_M == pytest.approx(params.eta_d[-1, 2], abs=1e-12)
    np.testing.assert_array_equal(X[0, :M], z[:M])  # speeds untouched


@settings(max_examples=40, deadline=None)
@given(**PARTICLE_AND_NEIGHBOUR)
def test_repair_reports_the_intrusion_depth_and_first_close_step_of_the_particle(
    smc: SMCPSOSolver, u: list[float], w: list[float], ox: float, oy: float
) -> None:
    """The repair's diagnostic outputs, against the distances computed here: depth =
    max(0, d_safe − the smallest distance over m = 1..M), step = the first m closer than
    d_safe (0 when none), both of the particle before it is repaired."""
    problem = smc.problem
    params = params_with(np.stack([standing(ox, oy), FAR]))
    z = np.array(u + w)
    assert smc._repair is not None
    _, _, depth, step = smc._repair.evaluate(np.tile(z, (8, 1)), problem.pack(params))
    traj = problem.trajectory(z, problem.pack(params))[1:, :2]
    distance = np.linalg.norm(params.others[:, 1:] - traj[None], axis=2).min(axis=0)
    close = np.flatnonzero(distance < SETTINGS.d_safe)
    assert depth[0] == pytest.approx(max(0.0, SETTINGS.d_safe - distance.min()), abs=1e-12)
    assert step[0] == (close[0] + 1 if close.size else 0)


def test_a_repair_never_changes_the_first_speed_and_the_first_yaw_rate_only_at_m_2(
    smc: SMCPSOSolver,
) -> None:
    """Alg. 3 in this discretisation refits u_{m−1}, u_m and ω_{m−2}..ω_m around a
    waypoint m ≥ 2 (m = 1 cannot move): u^0 never changes, ω^0 only for m = 2."""
    problem = smc.problem
    M = problem.horizon
    z = problem.join(np.column_stack([np.full(M, 1.0), np.zeros(M)]))
    path = problem.trajectory(z, problem.pack(params_with(np.stack([FAR, FAR]))))[:, :2]
    for m in (2, 3, 6):
        heading = path[m + 1] - path[m - 1]
        normal = np.array([-heading[1], heading[0]]) / np.linalg.norm(heading)
        spot = path[m] + (SETTINGS.d_safe - 0.005) * normal
        params = params_with(np.stack([standing(*spot), FAR]))
        repaired, flag = smc.repair(np.tile(z, (8, 1)), problem.pack(params))
        assert flag[0] == 0, m
        assert repaired[0, 0] == z[0], m
        assert (repaired[0, M] != z[M]) == (m == 2), m
