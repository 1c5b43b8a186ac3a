"""IPOPT reference backend: optimality against the swarms, forced failures, one build."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from rhc_toolbox import ScenarioError, simulate, solvers
from rhc_toolbox.config.options import IpoptOptions
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers import SolveResult, SolveStatus
from rhc_toolbox.solvers.ipopt import IpoptSolver
from tests.helpers import straight_params


def test_ipopt_cost_is_no_worse_than_every_swarm(problem: RHCProblem) -> None:
    params = straight_params(problem)  # others 50 m away: no collision term is active
    p = problem.pack(params)
    ipopt = solvers.make("ipopt", problem).solve(params)
    assert ipopt.status is SolveStatus.SUCCESS
    for name in ("pso", "rhpso", "smc-pso"):
        swarm = solvers.make(name, problem).solve(params, None, np.random.default_rng(3))
        assert ipopt.cost <= problem.evaluate_cost(swarm.z, p) + 1e-6, name


@pytest.mark.parametrize("region", ["soft", "hard"])
def test_terminal_region_options_reduce_the_terminal_residual(
    problem: RHCProblem, region: str
) -> None:
    params = straight_params(problem)
    p = problem.pack(params)

    def residual(result: SolveResult) -> float:
        y_e, x_e = np.asarray(problem.terminal_residuals(result.z, p)).ravel()
        return float(abs(y_e) + max(0.0, -x_e))

    off = solvers.make("ipopt", problem).solve(params)
    on = solvers.make("ipopt", problem, terminal_region=region).solve(params)
    assert on.status.ok and residual(on) <= residual(off) + 1e-9
    if region == "hard":
        assert residual(on) <= 1e-6


def test_max_iter_one_reports_iteration_limit(problem: RHCProblem) -> None:
    result = solvers.make("ipopt", problem, max_iter=1).solve(straight_params(problem))
    assert result.status is SolveStatus.MAX_ITERATIONS
    assert np.isfinite(result.inputs).all()


def test_time_limit_is_a_status(problem: RHCProblem) -> None:
    result = solvers.make("ipopt", problem, max_cpu_time=1e-6).solve(straight_params(problem))
    assert result.status is SolveStatus.TIME_LIMIT and np.isfinite(result.inputs).all()


def test_nan_parameters_are_caught_before_ipopt(
    problem: RHCProblem, capfd: pytest.CaptureFixture[str]
) -> None:
    params = dataclasses.replace(straight_params(problem), current=np.array([np.nan, 0.0]))
    result = solvers.make("ipopt", problem).solve(params)
    assert result.status is SolveStatus.NUMERICAL_ERROR and result.iterations == 0
    assert np.isfinite(result.inputs).all()
    assert "NaN detected" not in capfd.readouterr().err


def test_bad_options_are_named(problem: RHCProblem) -> None:
    with pytest.raises(ScenarioError, match=r"solver\.terminal_region"):
        solvers.make("ipopt", problem, terminal_region="sometimes")
    with pytest.raises(ScenarioError, match=r"solver\.max_iter"):
        solvers.make("ipopt", problem, max_iter=0)


def test_max_iter_one_falls_back_in_closed_loop(short: Scenario) -> None:
    result = simulate(
        short, solver=lambda prob: IpoptSolver(prob, IpoptOptions(max_iter=1)), seed=0
    )
    assert result.fallbacks.all() and set(result.statuses.ravel()) == {"max_iterations"}
    assert np.isfinite(result.inputs).all() and np.isfinite(result.states).all()
    assert result.summary()["fallbacks"] == result.fallbacks.size


def test_contradictory_bounds_fall_back_in_closed_loop(short: Scenario) -> None:
    def factory(prob: RHCProblem) -> IpoptSolver:
        broken = RHCProblem(dataclasses.replace(prob.settings, u_min=3.0, u_max=2.0))
        return IpoptSolver(broken)

    result = simulate(short, solver=factory, seed=0)
    assert result.fallbacks.all()
    assert not any(SolveStatus(s).ok for s in result.statuses.ravel())
    assert np.isfinite(result.inputs).all() and np.isfinite(result.states).all()


class _NaNEveryThirdCall:
    """IPOPT whose parameters get a NaN current on every third call."""

    name = "ipopt-nan"

    def __init__(self, problem: RHCProblem) -> None:
        self.problem = problem
        self.inner = IpoptSolver(problem)
        self.calls = 0

    def solve(
        self,
        params: ProblemParameters,
        warm_start: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> SolveResult:
        self.calls += 1
        if self.calls % 3 == 0:
            params = dataclasses.replace(params, current=np.array([np.nan, 0.0]))
        return self.inner.solve(params, warm_start, rng)


def test_nan_parameters_fall_back_and_the_run_continues(short: Scenario) -> None:
    result = simulate(short, solver=_NaNEveryThirdCall, seed=0)
    calls = np.arange(1, result.statuses.size + 1).reshape(result.statuses.shape)
    poisoned = calls % 3 == 0
    assert result.fallbacks[poisoned].all()
    assert not result.fallbacks[~poisoned].any()
    assert np.isfinite(result.inputs).all() and np.isfinite(result.states).all()
    assert result.errors[-1] < result.errors[0]


def test_two_hundred_solves_reuse_one_nlpsol(
    problem: RHCProblem, monkeypatch: pytest.MonkeyPatch
) -> None:
    built: list[str] = []
    original = ca.nlpsol

    def counting(*args: object, **kwargs: object) -> ca.Function:
        built.append(str(args[0]))
        return original(*args, **kwargs)

    monkeypatch.setattr(ca, "nlpsol", counting)
    solver = IpoptSolver(problem)
    params = straight_params(problem)
    warm = None
    for _ in range(200):
        result = solver.solve(params, warm)
        warm = result.z
        assert result.status.ok
    assert built == ["rhc_ipopt"] and solver.builds == 1


def test_dual_warm_start_reaches_the_same_solution(problem: RHCProblem) -> None:
    params = straight_params(problem)
    warm = IpoptSolver(problem, IpoptOptions(warm_start_duals=True))
    cold = IpoptSolver(problem, IpoptOptions(warm_start_duals=False))
    first = warm.solve(params)
    start = problem.shift(first.z)  # what the simulator passes at the next step
    again = warm.solve(params, start)
    assert warm.dual_warm_starts == 1 and cold.dual_warm_starts == 0
    assert again.status.ok
    assert again.cost == pytest.approx(cold.solve(params, start).cost, rel=1e-6, abs=1e-8)
    other = warm.solve(params, first.z)  # not a shifted solution of this solver: no duals
    assert other.status.ok and warm.dual_warm_starts == 1
