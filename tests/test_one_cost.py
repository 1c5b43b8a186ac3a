"""One cost for every backend (DESIGN.md §3, Eq. 10 discretised).

J = (γ/2)|η_e^M|² + Σ_{m<M} δt(η_eᵀQη_e + u_eᵀRu_e) + δt·P·Σ_{m=1}^{M} h^m. For random
particles and random broadcasts — some within d_safe of the particle's prediction at
random steps, including a collision only at the last step M, and one at step 0 that no
input can move — every PSO-family backend's internal objective (compiled and virtual
machine paths) equals ``problem.cost`` of the particle as ranked (repair may change the
particle, never the objective) to 1e-12, and both equal the tracking cost plus δt·P
times the close steps counted here in numpy from the predicted positions. IPOPT reports
the same function of its answer.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rhc_toolbox import solvers
from rhc_toolbox.config import registry
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.swarm import SwarmBackend, uniform_particles
from tests.helpers import straight_params

SMALL = {"particles": 16, "generations": 12}
SWARMS = [spec.name for spec in registry.BACKENDS if spec.stochastic and spec.name != "safe-pso"]
"""The swarms whose search objective is the one cost (or, with ``objective =
"tracking"``, its tracking part); safe-pso adds terms of its own, checked against numbers
by hand in ``tests/test_safe_pso.py``."""
N_PARTICLES = SMALL["particles"]


@pytest.fixture(scope="module")
def swarms(problem: RHCProblem) -> dict[tuple[str, bool], SwarmBackend]:
    built = {}
    for name in SWARMS:
        for compiled in (True, False):
            backend = solvers.make(name, problem, compiled=compiled, **SMALL)
            assert isinstance(backend, SwarmBackend)
            built[(name, compiled)] = backend
    return built


def scenario_params(
    problem: RHCProblem, seed: int, close: dict[int, list[int]], radius: float
) -> tuple[ProblemParameters, np.ndarray]:
    """Random particles, and broadcasts that sit near particle 0's prediction at the
    steps in ``close[i]`` for other vehicle i (far elsewhere)."""
    rng = np.random.default_rng(seed)
    base = straight_params(problem)
    M = problem.horizon
    params = ProblemParameters(
        eta0=np.array([*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi)]),
        eta_d=base.eta_d + rng.normal(0, 0.3, base.eta_d.shape),
        u_d=np.clip(base.u_d + rng.normal(0, 0.2, M + 1), 0, 2),
        omega_d=rng.uniform(-0.5, 0.5, M),
        current=rng.normal(0, 0.2, 2),
        others=base.others.copy(),
    )
    Z = uniform_particles(N_PARTICLES, problem.lower, problem.upper, rng)
    path = problem.trajectory(Z[0], problem.pack(params))[:, :2]
    others = params.others
    for i, steps in close.items():
        for m in steps:
            angle = rng.uniform(0, 2 * np.pi)
            others[i, m] = path[m] + radius * np.array([np.cos(angle), np.sin(angle)])
    return params, Z


def shared_cost_by_hand(problem: RHCProblem, z: np.ndarray, params: ProblemParameters) -> float:
    """Tracking cost + δt·P·(steps m = 1..M closer than d_safe to any broadcast)."""
    s = problem.settings
    p = problem.pack(params)
    path = problem.trajectory(z, p)[:, :2]
    distance = np.linalg.norm(params.others - path[None], axis=2)  # (n_o, M+1)
    close_steps = int((distance[:, 1:].min(axis=0) < s.d_safe).sum())
    return float(problem.tracking_cost(z, p)) + s.dt * s.collision_penalty * close_steps


steps_st = st.lists(st.integers(0, 10), max_size=4, unique=True)
close_st = st.fixed_dictionaries({0: steps_st, 1: steps_st, 2: steps_st})


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**31), close=close_st, radius=st.floats(0.0, 1.3))
@example(seed=1, close={0: [10], 1: [], 2: []}, radius=0.5)  # a collision only at step M
@example(seed=2, close={0: [0], 1: [0], 2: []}, radius=0.2)  # only at step 0: never charged
@example(seed=3, close={0: [1, 5, 10], 1: [5], 2: [2, 9]}, radius=1.0)
def test_every_swarm_ranks_by_the_shared_cost(
    problem: RHCProblem,
    swarms: dict[tuple[str, bool], SwarmBackend],
    seed: int,
    close: dict[int, list[int]],
    radius: float,
) -> None:
    params, Z = scenario_params(problem, seed, close, radius)
    p = problem.pack(params)
    for (name, compiled), backend in swarms.items():
        costs, ranked = backend.particle_costs(Z, p)
        for k in range(N_PARTICLES):
            shared = problem.evaluate_cost(ranked[k], p)
            assert costs[k] == pytest.approx(shared, rel=1e-12, abs=1e-12), (name, compiled, k)
            by_hand = shared_cost_by_hand(problem, ranked[k], params)
            assert shared == pytest.approx(by_hand, rel=1e-12, abs=1e-12), (name, compiled, k)


def test_a_collision_only_at_step_M_is_charged(problem: RHCProblem) -> None:
    params, Z = scenario_params(problem, 1, {0: [problem.horizon], 1: [], 2: []}, 0.5)
    p = problem.pack(params)
    s = problem.settings
    expected = float(problem.tracking_cost(Z[0], p)) + s.dt * s.collision_penalty
    assert problem.evaluate_cost(Z[0], p) == pytest.approx(expected, abs=1e-12)
    pso = solvers.make("pso", problem, **SMALL)
    assert isinstance(pso, SwarmBackend)
    assert pso.particle_costs(Z, p)[0][0] == pytest.approx(expected, abs=1e-12)


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**31), close=close_st, radius=st.floats(0.0, 1.3))
@example(seed=1, close={0: [10], 1: [], 2: []}, radius=0.5)
def test_every_backend_reports_the_shared_cost(
    problem: RHCProblem, seed: int, close: dict[int, list[int]], radius: float
) -> None:
    params, Z = scenario_params(problem, seed, close, radius)
    for name in registry.names(registry.BACKENDS):
        backend = solvers.make(name, problem, **(SMALL if name in SWARMS else {}))
        result = backend.solve(params, Z[0], np.random.default_rng(seed))
        by_hand = shared_cost_by_hand(problem, result.z, params)
        assert result.cost == pytest.approx(by_hand, rel=1e-12, abs=1e-12), name


@pytest.fixture(scope="module")
def tracking_swarms(problem: RHCProblem) -> dict[tuple[str, bool], SwarmBackend]:
    built = {}
    for name in SWARMS:
        for compiled in (True, False):
            backend = solvers.make(name, problem, compiled=compiled, objective="tracking", **SMALL)
            assert isinstance(backend, SwarmBackend)
            built[(name, compiled)] = backend
    return built


@settings(
    max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**31), close=close_st, radius=st.floats(0.0, 1.3))
@example(seed=3, close={0: [1, 5, 10], 1: [5], 2: [2, 9]}, radius=1.0)
def test_the_tracking_objective_ranks_without_the_penalty_and_reports_the_shared_cost(
    problem: RHCProblem,
    tracking_swarms: dict[tuple[str, bool], SwarmBackend],
    seed: int,
    close: dict[int, list[int]],
    radius: float,
) -> None:
    """``objective = "tracking"`` (the paper's conventional PSO): the ranking is the shared
    cost by hand minus δt·P per close step, i.e. the tracking cost; the reported cost of
    a solve is still the shared cost of its plan."""
    params, Z = scenario_params(problem, seed, close, radius)
    p = problem.pack(params)
    s = problem.settings
    for (name, compiled), backend in tracking_swarms.items():
        costs, ranked = backend.particle_costs(Z, p)
        for k in range(N_PARTICLES):
            path = problem.trajectory(ranked[k], p)[:, :2]
            distance = np.linalg.norm(params.others - path[None], axis=2)
            close_steps = int((distance[:, 1:].min(axis=0) < s.d_safe).sum())
            by_hand = shared_cost_by_hand(problem, ranked[k], params)
            expected = by_hand - s.dt * s.collision_penalty * close_steps
            assert costs[k] == pytest.approx(expected, rel=1e-12, abs=1e-12), (name, compiled)
    result = tracking_swarms[("pso", True)].solve(params, None, np.random.default_rng(seed))
    assert result.cost == pytest.approx(
        shared_cost_by_hand(problem, result.z, params), rel=1e-12, abs=1e-12
    )
