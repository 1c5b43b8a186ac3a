"""One contract suite run against every registered backend (pyswarms-style)."""

from __future__ import annotations

import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.config import registry
from rhc_toolbox.control.problem import RHCProblem
from tests.helpers import straight_params

SMALL = {"particles": 16, "generations": 12}
SWARMS = frozenset(spec.name for spec in registry.BACKENDS if spec.stochastic)


def options_for(name: str) -> dict[str, int]:
    return SMALL if name in SWARMS else {}


@pytest.fixture(params=solvers.available())
def backend(request: pytest.FixtureRequest, problem: RHCProblem) -> solvers.Solver:
    return solvers.make(request.param, problem, **options_for(request.param))


@pytest.mark.parametrize("close", [False, True], ids=["free", "crowded"])
def test_result_contract(backend: solvers.Solver, problem: RHCProblem, close: bool) -> None:
    params = straight_params(problem, others_far=not close)
    p = problem.pack(params)
    result = backend.solve(params, None, np.random.default_rng(7))
    M = problem.horizon
    assert result.inputs.shape == (M, 2) and result.z.shape == (2 * M,)
    assert np.all(result.z >= problem.lower) and np.all(result.z <= problem.upper)
    if backend.name in SWARMS or not close:
        assert result.status.ok
    else:  # the others sit on the vehicle: the hard collision constraints cannot hold
        assert not result.status.ok  # no gradient backend may claim a plan
        if backend.name.startswith("ipopt") or backend.name == "uno":  # they can tell
            assert result.status is solvers.SolveStatus.INFEASIBLE
    if backend.name in SWARMS:
        assert result.iterations == SMALL["generations"]
        assert result.evaluations >= SMALL["particles"] * SMALL["generations"]
    else:
        assert result.iterations >= 1 and result.evaluations >= 1
    assert result.wall_time_s > 0
    assert result.cost == pytest.approx(problem.evaluate_cost(result.z, p), rel=1e-12, abs=1e-12)


def test_seed_determinism(backend: solvers.Solver, problem: RHCProblem) -> None:
    params = straight_params(problem, others_far=False)
    a = backend.solve(params, None, np.random.default_rng(11))
    b = backend.solve(params, None, np.random.default_rng(11))
    c = backend.solve(params, None, np.random.default_rng(12))
    np.testing.assert_array_equal(a.inputs, b.inputs)
    assert a.cost == b.cost
    if backend.name in SWARMS:  # stochastic backends: another seed, another swarm
        assert not np.array_equal(a.inputs, c.inputs)


@pytest.mark.parametrize("name", solvers.available())
def test_warm_start_is_respected_when_asked_for(name: str, problem: RHCProblem) -> None:
    params = straight_params(problem)
    M = problem.horizon
    warm = problem.join(np.column_stack([np.full(M, 0.9), np.zeros(M)]))
    extra = {"warm_start": True, **SMALL} if name in SWARMS else {}
    result = solvers.make(name, problem, **extra).solve(params, warm, np.random.default_rng(0))
    p = problem.pack(params)
    # every backend ranks by the shared cost, so it never returns worse than the warm start
    assert result.cost <= problem.evaluate_cost(warm, p) + 1e-9


@pytest.mark.parametrize("name", sorted(SWARMS - {"safe-pso"}))
def test_swarms_start_from_random_particles_by_default(name: str, problem: RHCProblem) -> None:
    """Paper-faithful: without warm_start the given plan does not enter the swarm."""
    params = straight_params(problem)
    M = problem.horizon
    warm = problem.join(np.column_stack([np.full(M, 0.9), np.zeros(M)]))
    backend = solvers.make(name, problem, particles=4, generations=1)
    assert backend.options.warm_start is False  # type: ignore[attr-defined]
    cold = backend.solve(params, None, np.random.default_rng(0))
    given = backend.solve(params, warm, np.random.default_rng(0))
    np.testing.assert_array_equal(given.inputs, cold.inputs)


def test_safe_pso_keeps_the_plan_by_default_and_only_when_told(problem: RHCProblem) -> None:
    """safe-pso (beyond the paper) warm-starts by default (``keep_plan``), whatever
    ``warm_start`` says; with both off the given plan does not enter the swarm."""
    params = straight_params(problem)
    M = problem.horizon
    warm = problem.join(np.column_stack([np.full(M, 0.9), np.zeros(M)]))
    runs = {}
    for keep in (True, False):
        backend = solvers.make("safe-pso", problem, particles=4, generations=1, keep_plan=keep)
        cold = backend.solve(params, None, np.random.default_rng(0))
        given = backend.solve(params, warm, np.random.default_rng(0))
        runs[keep] = np.array_equal(given.inputs, cold.inputs)
        if keep:  # the plan is a particle (others far: the search objective is the one cost)
            assert given.cost <= problem.evaluate_cost(warm, problem.pack(params)) + 1e-9
    assert runs == {True: False, False: True}


def test_non_finite_parameters_give_a_failed_status(
    backend: solvers.Solver, problem: RHCProblem
) -> None:
    params = straight_params(problem)
    bad = type(params)(**{**params.__dict__, "current": np.array([np.nan, 0.0])})
    result = backend.solve(bad, None, np.random.default_rng(0))
    assert not result.status.ok
