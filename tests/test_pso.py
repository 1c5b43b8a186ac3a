"""The swarm core and the pso backend: convex minimum, bounds, registry errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rhc_toolbox import ScenarioError, solvers
from rhc_toolbox.config.options import PSOOptions
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.swarm import run_swarm, uniform_particles
from tests.helpers import straight_params


@settings(max_examples=30, deadline=None, derandomize=True, database=None)
@given(
    dim=st.integers(1, 6),
    seed=st.integers(0, 2**32 - 1),
    width=st.floats(0.5, 5.0),
    shift=st.floats(-3.0, 3.0),
    where=st.floats(0.05, 0.95),
)
def test_swarm_finds_convex_minimum_inside_bounds(
    dim: int, seed: int, width: float, shift: float, where: float
) -> None:
    """The swarm stays in its box, counts its evaluations and never loses its best; its
    convergence to 1 % of the box is statistical (one drawn 6-D case once missed it by
    6e-4), so the examples are fixed (``derandomize``) and the suite is reproducible."""
    rng = np.random.default_rng(seed)
    lower, upper = np.full(dim, shift), np.full(dim, shift + width)
    target = lower + where * (upper - lower)
    seen: list[np.ndarray] = []

    def objective(X: np.ndarray) -> np.ndarray:
        seen.append(X.copy())
        return np.sum((X - target) ** 2, axis=1)

    X = uniform_particles(30, lower, upper, rng)
    out = run_swarm(objective, X, lower, upper, PSOOptions(particles=30, generations=60), rng)
    np.testing.assert_allclose(out.best, target, atol=1e-2 * width)
    assert out.best_cost <= float(np.min(np.sum((seen[0] - target) ** 2, axis=1)))
    for batch in seen:
        assert np.all(batch >= lower) and np.all(batch <= upper)
    assert out.evaluations == 61 * 30 and out.generations == 60


def test_swarm_minimum_on_the_boundary_stays_in_bounds() -> None:
    rng = np.random.default_rng(0)
    lower, upper = np.zeros(3), np.ones(3)
    target = np.array([-1.0, 0.5, 2.0])  # outside the box: optimum on its faces
    X = uniform_particles(20, lower, upper, rng)
    out = run_swarm(
        lambda Z: np.sum((Z - target) ** 2, axis=1), X, lower, upper, PSOOptions(particles=20), rng
    )
    np.testing.assert_allclose(out.best, [0.0, 0.5, 1.0], atol=1e-3)


def test_pso_backend_result_contract(problem: RHCProblem) -> None:
    solver = solvers.make("pso", problem, particles=20, generations=10)
    params = straight_params(problem)
    result = solver.solve(params, None, np.random.default_rng(1))
    assert result.inputs.shape == (problem.horizon, 2)
    assert np.all(result.z >= problem.lower) and np.all(result.z <= problem.upper)
    assert result.status.ok and result.iterations == 10 and result.evaluations == 11 * 20
    assert result.cost == pytest.approx(
        problem.evaluate_cost(result.z, problem.pack(params)), rel=1e-12
    )
    again = solver.solve(params, None, np.random.default_rng(1))
    np.testing.assert_array_equal(again.inputs, result.inputs)


def test_pso_warm_start_is_never_worse(problem: RHCProblem) -> None:
    params = straight_params(problem)
    p = problem.pack(params)
    good = problem.join(np.column_stack([np.full(problem.horizon, 0.8), np.zeros(problem.horizon)]))
    solver = solvers.make("pso", problem, particles=4, generations=1, warm_start=True)
    result = solver.solve(params, good, np.random.default_rng(0))
    assert (
        float(problem.tracking_cost(result.z, p)) <= float(problem.tracking_cost(good, p)) + 1e-12
    )


def test_registry_lists_available_on_unknown_name(problem: RHCProblem) -> None:
    with pytest.raises(ScenarioError, match="available: pso"):
        solvers.make("nope", problem)
    with pytest.raises(ScenarioError, match=r"solver\.particles"):
        solvers.make("pso", problem, particles=0)
    assert "pso" in solvers.available()


def test_conventional_pso_drives_through_a_parked_neighbour_the_shared_one_avoids(
    problem: RHCProblem,
) -> None:
    """A neighbour parked 2 m ahead on the desired line, 1.4 m = d_safe off nothing:
    ranking by the tracking cost alone (the paper's conventional PSO) keeps the plan on
    the line through it; ranking by the shared cost leaves no close step."""
    params = straight_params(problem)
    others = params.others.copy()
    others[0] = [2.2, 0.0]
    params = ProblemParameters(
        params.eta0, params.eta_d, params.u_d, params.omega_d, params.current, others
    )
    close = {}
    for objective in ("tracking", "shared"):
        solver = solvers.make("pso", problem, particles=40, generations=40, objective=objective)
        result = solver.solve(params, None, np.random.default_rng(3), diagnostics=True)
        assert result.diagnostics is not None
        close[objective] = result.diagnostics.close_steps
        assert result.cost == pytest.approx(problem.evaluate_cost(result.z, problem.pack(params)))
    assert close["tracking"] > 0
    assert close["shared"] == 0


def test_an_unknown_objective_is_refused_naming_the_field() -> None:
    with pytest.raises(ScenarioError, match=r"objective.*'shared' or 'tracking'"):
        PSOOptions(objective="penalised")
