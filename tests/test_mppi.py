"""MPPI (issue 23, in part): against IPOPT's optimum of a smooth problem, its history and
budget, and the shared contract through the registry (tests/test_contract.py)."""

from __future__ import annotations

import numpy as np
import pytest

from rhc_toolbox import ScenarioError, load_scenario, solvers
from rhc_toolbox.config.options import MPPIOptions
from rhc_toolbox.control.problem import RHCProblem
from tests.helpers import straight_params


def test_mppi_comes_near_ipopts_optimum_of_a_smooth_problem(problem: RHCProblem) -> None:
    """No neighbour near: the one cost is smooth and IPOPT's answer is its optimum. MPPI
    from the Eq. 19 plan closes most of the gap (cost within 1.5× the optimum, far below
    where it started), and never reports less than the optimum."""
    params = straight_params(problem)
    scenario = load_scenario("paper-square")
    optimum = solvers.make("ipopt", problem, scenario.solver.options_for("ipopt")).solve(params)
    start = problem.evaluate_cost(problem.terminal_plan(params), problem.pack(params))
    for seed in range(3):
        result = solvers.make("mppi", problem).solve(
            params, None, np.random.default_rng(seed), diagnostics=True
        )
        assert optimum.cost - 1e-9 <= result.cost <= 1.5 * optimum.cost
        assert result.cost < 0.5 * start
        assert result.diagnostics is not None
        history = result.diagnostics.history
        assert history.shape == (51,) and history[0] == pytest.approx(start)
        assert (np.diff(history) <= 0).all() and history[-1] == pytest.approx(result.cost)
        assert result.evaluations == 50 * 50 + 2


def test_mppi_is_deterministic_given_its_generator_and_warm_starts_when_told(
    problem: RHCProblem,
) -> None:
    params = straight_params(problem)
    solver = solvers.make("mppi", problem, particles=16, generations=8)
    a = solver.solve(params, None, np.random.default_rng(4))
    b = solver.solve(params, None, np.random.default_rng(4))
    np.testing.assert_array_equal(a.inputs, b.inputs)
    warm = problem.join(np.column_stack([np.full(problem.horizon, 0.5), np.zeros(problem.horizon)]))
    told = solvers.make("mppi", problem, particles=16, generations=8, warm_start=True)
    result = told.solve(params, warm, np.random.default_rng(4))
    assert result.cost <= problem.evaluate_cost(warm, problem.pack(params)) + 1e-12


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("particles", 1, r"particles: must be an integer in 2\.\."),
        ("generations", 0, r"generations: must be an integer in 1\.\."),
        ("temperature", 0, r"temperature: must be > 0"),
        ("noise", 1.5, r"noise: must be in \(0, 1\]"),
    ],
)
def test_bad_mppi_options_are_refused_naming_the_field(
    key: str, value: float, message: str
) -> None:
    with pytest.raises(ScenarioError, match=message):
        MPPIOptions(**{key: value})
