"""Collision pruning by a bound on travel (rhc_toolbox.control.reach) against the brute force.

Random vehicles, currents and broadcasts (many of them near the reach boundary), random
admissible particles — and particles that drive straight at a neighbour at full speed,
the worst case of the bound: the pruned problem's cost, collision count and collision
repair equal the full problem's bit for bit, and no pair that the brute-force check
finds close is ever pruned. In closed loop, a run with collision slots equals the
brute-force run bit for bit, through steps that fall back to the full problem.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rhc_toolbox import load_scenario
from rhc_toolbox.control import reach
from rhc_toolbox.control.problem import ProblemParameters, ProblemSettings, RHCProblem
from rhc_toolbox.sim.loop import ClosedLoop
from rhc_toolbox.solvers.collision import collision_repair_function
from rhc_toolbox.solvers.swarm import uniform_particles

N_OTHERS, SLOTS = 6, 3


@pytest.fixture(scope="module")
def problems() -> tuple[RHCProblem, RHCProblem]:
    base = ProblemSettings.from_scenario(load_scenario("paper-square"))
    full = RHCProblem(dataclasses.replace(base, n_others=N_OTHERS))
    return full, RHCProblem(dataclasses.replace(base, n_others=SLOTS))


def random_case(problem: RHCProblem, seed: int) -> tuple[ProblemParameters, np.ndarray]:
    """Broadcasts at random distances around the reach radius (some moving), and
    particles: uniform ones plus full speed straight at each neighbour."""
    rng = np.random.default_rng(seed)
    s = problem.settings
    M, dt = s.horizon, s.dt
    eta0 = np.array([*rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi)])
    current = rng.uniform(-0.5, 0.5, 2)
    centres = reach.drift_centres(eta0, current, dt, M)
    radius = reach.reach_radii(s)[-1]
    others = np.empty((N_OTHERS, M + 1, 2))
    for i in range(N_OTHERS):
        bearing = rng.uniform(-np.pi, np.pi)
        distance = radius * rng.uniform(0.3, 1.6)
        velocity = rng.uniform(-0.6, 0.6, 2)
        start = centres[0] + distance * np.array([np.cos(bearing), np.sin(bearing)])
        others[i] = start + dt * np.arange(M + 1)[:, None] * (velocity + current)
    steps = np.arange(M + 1)
    params = ProblemParameters(
        eta0=eta0,
        eta_d=np.column_stack([eta0[0] + 0.1 * steps, eta0[1] + 0.1 * steps, np.zeros(M + 1)]),
        u_d=np.full(M + 1, 0.5),
        omega_d=np.zeros(M),
        current=current,
        others=others,
    )
    Z = uniform_particles(40, problem.lower, problem.upper, rng)
    toward = []
    for i in range(N_OTHERS):
        # turn to face neighbour i at step 0 within one step, then full speed
        aim = others[i, M] - centres[M]
        turn = np.clip(
            np.angle(np.exp(1j * (np.arctan2(aim[1], aim[0]) - eta0[2]))) / dt,
            -s.omega_max,
            s.omega_max,
        )
        z = np.concatenate([np.full(M, s.u_max), np.r_[turn, np.zeros(M - 1)]])
        toward.append(z)
    return params, np.vstack([Z, *toward])


def close_pairs(problem: RHCProblem, params: ProblemParameters, Z: np.ndarray) -> set[int]:
    """Brute force in numpy: other vehicles within d_safe of some particle at m = 1..M."""
    p = problem.pack(params)
    found = set()
    for z in Z:
        path = problem.trajectory(z, p)[1:, :2]
        distance = np.linalg.norm(params.others[:, 1:] - path[None], axis=2)
        found |= set(np.flatnonzero((distance < problem.settings.d_safe).any(axis=1)).tolist())
    return found


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**32 - 1))
def test_pruning_never_misses_a_pair_and_changes_nothing(
    problems: tuple[RHCProblem, RHCProblem], seed: int
) -> None:
    full, pruned_problem = problems
    params, Z = random_case(full, seed)
    keep = reach.reachable(params, full.settings)
    assert close_pairs(full, params, Z) <= set(np.flatnonzero(keep).tolist())
    pruned = reach.prune(params, full.settings, SLOTS)
    if pruned is None:
        assert keep.sum() > SLOTS
        return
    p_full, p_pruned = full.pack(params), pruned_problem.pack(pruned)
    J, n = (np.asarray(v) for v in full.batch("cost_and_count", len(Z)).evaluate(Z, p_full))
    Jp, n_p = (
        np.asarray(v) for v in pruned_problem.batch("cost_and_count", len(Z)).evaluate(Z, p_pruned)
    )
    assert np.array_equal(n, n_p) and np.array_equal(J, Jp)
    repair_full = collision_repair_function(full, 1e-6)
    repair_pruned = collision_repair_function(pruned_problem, 1e-6)
    for z in Z[::7]:
        a = [np.asarray(v) for v in repair_full(z, p_full)]
        b = [np.asarray(v) for v in repair_pruned(z, p_pruned)]
        assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_sentinel_is_out_of_reach(problems: tuple[RHCProblem, RHCProblem]) -> None:
    full, _ = problems
    params, _ = random_case(full, 7)
    ghost = reach.sentinel(params, full.settings)
    centres = reach.drift_centres(params.eta0, params.current, full.settings.dt, full.horizon)
    assert (np.linalg.norm(ghost - centres, axis=1) > 2 * reach.reach_radii(full.settings)).all()


def test_non_finite_estimate_keeps_every_vehicle(problems: tuple[RHCProblem, RHCProblem]) -> None:
    full, _ = problems
    params, _ = random_case(full, 3)
    blind = dataclasses.replace(params, current=np.array([np.nan, 0.0]))
    assert reach.reachable(blind, full.settings).all()
    assert reach.prune(blind, full.settings, SLOTS) is None


@pytest.mark.parametrize("solver", ["pso", "smc-pso"])
def test_closed_loop_with_slots_equals_brute_force(solver: str) -> None:
    """Paper scenario, 12 s through the start-up: with one slot most solves are pruned and
    some fall back to the full problem; states and inputs are bit-identical."""
    overrides = {"solver.particles": 20, "solver.generations": 15, "solver.candidates": 30}
    scenario = load_scenario("paper-square", duration=12.0, **overrides)
    sloted = dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, collision_slots=1)
    )
    runs = []
    counts = []
    for sc in (scenario, sloted):
        loop = ClosedLoop(sc, solver=solver)
        loop.reset(seed=5)
        states, inputs, used = [], [], []
        while not loop.done:
            record = loop.step()
            states.append(record.states)
            inputs.append(record.inputs)
            used.append(record.collision_others)
        runs.append((np.array(states), np.array(inputs)))
        counts.append(np.array(used))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    assert (counts[0] == 3).all()
    assert (counts[1] == 1).any() and (counts[1] == 3).any()  # pruned and fallen back


def test_fleet_reachability_equals_the_per_vehicle_bound() -> None:
    """reachable_fleet row j is reachable() of vehicle j's own problem, exactly."""
    base = ProblemSettings.from_scenario(load_scenario("paper-square"))
    n = 9
    settings_ = dataclasses.replace(base, n_others=n - 1)
    rng = np.random.default_rng(11)
    M = settings_.horizon
    eta = np.column_stack([rng.uniform(-8, 8, (n, 2)), rng.uniform(-3, 3, n)])
    current = rng.uniform(-0.5, 0.5, (n, 2))
    current[4] = np.nan  # a vehicle without an estimate keeps everyone
    believed = eta[:, None, :2] + np.cumsum(rng.normal(0, 0.4, (n, M + 1, 2)), axis=1)
    fleet = reach.reachable_fleet(eta, current, believed, settings_)
    assert fleet.shape == (n, n - 1) and fleet[4].all() and not fleet.all()
    for j in range(n):
        params = ProblemParameters(
            eta0=eta[j],
            eta_d=np.zeros((M + 1, 3)),
            u_d=np.zeros(M + 1),
            omega_d=np.zeros(M),
            current=current[j],
            others=np.delete(believed, j, axis=0),
        )
        assert np.array_equal(fleet[j], reach.reachable(params, settings_))
