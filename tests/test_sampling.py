"""The sampling backends, MPPI and CEM / iCEM (issue 23, in part): against IPOPT's optimum
of a smooth problem, their history and budget, CEM's coloured noise, bad options; the
shared contract covers them through the registry (tests/test_contract.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import stats

from rhc_toolbox import ScenarioError, load_scenario, solvers
from rhc_toolbox.config.options import CEMOptions, MPPIOptions
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.cem import colored_noise
from rhc_toolbox.solvers.sampling import SamplingBackend
from tests.helpers import straight_params

SAMPLERS = {
    "mppi": {},
    "cem": {},
    "icem": {"colored_noise": 2.0, "keep_elites": 0.3},
}


@pytest.mark.parametrize("profile", SAMPLERS)
def test_sampling_comes_near_ipopts_optimum_of_a_smooth_problem(
    problem: RHCProblem, profile: str
) -> None:
    """No neighbour near: the one cost is smooth and IPOPT's answer is its optimum. From
    the Eq. 19 plan each sampler closes most of the gap (cost within 1.5× the optimum,
    far below where it started), and never reports less than the optimum."""
    params = straight_params(problem)
    scenario = load_scenario("paper-square")
    optimum = solvers.make("ipopt", problem, scenario.solver.options_for("ipopt")).solve(params)
    start = problem.evaluate_cost(problem.terminal_plan(params), problem.pack(params))
    for seed in range(3):
        name = "mppi" if profile == "mppi" else "cem"
        result = solvers.make(name, problem, **SAMPLERS[profile]).solve(
            params, None, np.random.default_rng(seed), diagnostics=True
        )
        assert optimum.cost - 1e-9 <= result.cost <= 1.5 * optimum.cost
        assert result.cost < 0.5 * start
        assert result.diagnostics is not None
        history = result.diagnostics.history
        assert history.shape == (51,) and history[0] == pytest.approx(start)
        assert (np.diff(history) <= 0).all() and history[-1] == pytest.approx(result.cost)
        assert result.evaluations == 50 * 50 + 2


@pytest.mark.parametrize("name", ["mppi", "cem"])
def test_sampling_is_deterministic_given_its_generator_and_warm_starts_when_told(
    problem: RHCProblem, name: str
) -> None:
    params = straight_params(problem)
    solver = solvers.make(name, problem, particles=16, generations=8)
    a = solver.solve(params, None, np.random.default_rng(4))
    b = solver.solve(params, None, np.random.default_rng(4))
    np.testing.assert_array_equal(a.inputs, b.inputs)
    warm = problem.join(np.column_stack([np.full(problem.horizon, 0.5), np.zeros(problem.horizon)]))
    told = solvers.make(name, problem, particles=16, generations=8, warm_start=True)
    result = told.solve(params, warm, np.random.default_rng(4))
    assert result.cost <= problem.evaluate_cost(warm, problem.pack(params)) + 1e-12


def test_colored_noise_has_unit_variance_and_beta_smooths_it() -> None:
    """Each coloured row has standard deviation 1 (white noise is N(0, 1)); the larger
    β, the smaller the step-to-step change (a 1/f^β spectrum puts the power at low
    frequencies); β = 0 is white."""
    rng = np.random.default_rng(0)
    wobble = {}
    for beta in (0.0, 1.0, 2.0, 3.0):
        noise = colored_noise(beta, (400, 10), rng)
        if beta:  # scaled row by row
            np.testing.assert_allclose(noise.std(axis=1), 1.0, rtol=1e-9)
        else:  # white: N(0, 1) samples
            assert noise.std() == pytest.approx(1.0, rel=0.05)
        wobble[beta] = float(np.abs(np.diff(noise, axis=1)).mean())
    assert wobble[0.0] > wobble[1.0] > wobble[2.0] > wobble[3.0]
    assert wobble[0.0] == pytest.approx(2 / np.sqrt(np.pi), rel=0.1)  # E|x − y|, x, y ~ N(0, 1)


@pytest.mark.parametrize(
    ("options", "key", "value", "message"),
    [
        (MPPIOptions, "particles", 1, r"particles: must be an integer in 2\.\."),
        (MPPIOptions, "generations", 0, r"generations: must be an integer in 1\.\."),
        (MPPIOptions, "temperature", 0, r"temperature: must be > 0"),
        (MPPIOptions, "noise", 1.5, r"noise: must be in \(0, 1\]"),
        (CEMOptions, "elite_fraction", 0, r"elite_fraction: must be in \(0, 1\]"),
        (CEMOptions, "smoothing", 1, r"smoothing: must be in \[0, 1\)"),
        (CEMOptions, "colored_noise", 6, r"colored_noise: must be in \[0, 5\]"),
        (CEMOptions, "keep_elites", 1.5, r"keep_elites: must be in \[0, 1\]"),
        (CEMOptions, "noise", 0, r"noise: must be in \(0, 1\]"),
    ],
)
def test_bad_sampling_options_are_refused_naming_the_field(
    options: type, key: str, value: float, message: str
) -> None:
    with pytest.raises(ScenarioError, match=message):
        options(**{key: value})


def parked_params(problem: RHCProblem) -> ProblemParameters:
    """A neighbour parked by the straight path's end: the one cost is not smooth."""
    params = straight_params(problem)
    others = params.others.copy()
    others[0] = [2.5, 0.3]
    return dataclasses.replace(params, others=others)


@pytest.mark.parametrize("profile", SAMPLERS)
@pytest.mark.parametrize("warm", [False, True])
def test_the_c_loop_is_the_numpy_loop_given_the_same_normals(
    problem: RHCProblem, profile: str, warm: bool
) -> None:
    """rhc_sample_run against SamplingBackend.search, operation for operation: the same
    plan, search objective and history from the same unit normals (up to the order of
    the weighted sums), here with a collision term in the cost."""
    name = "mppi" if profile == "mppi" else "cem"
    backend = solvers.make(name, problem, particles=12, generations=9, **SAMPLERS[profile])
    assert isinstance(backend, SamplingBackend) and backend.compiled
    params = parked_params(problem)
    p = problem.pack(params)
    rng = np.random.default_rng(4)
    nominal = problem.terminal_plan(params)
    if warm:
        nominal = problem.clip(nominal + 0.3 * rng.standard_normal(nominal.size))
    noise = np.stack([backend.unit_noise(rng) for _ in range(9)])
    draws = iter(noise)
    best, cost, history = backend.search(nominal, p, lambda: next(draws), diagnostics=True)
    c_best, c_cost, c_history = backend.compiled_search(nominal, p, 0, noise, diagnostics=True)
    np.testing.assert_allclose(c_best, best, rtol=0, atol=1e-12)
    assert c_cost == pytest.approx(cost, rel=1e-12, abs=1e-12)
    assert c_history is not None and history is not None
    np.testing.assert_allclose(c_history, history, rtol=1e-12, atol=1e-12)
    assert np.all(np.diff(history) <= 0)  # the best so far never rises


def test_the_c_loops_normals_are_standard_normal(problem: RHCProblem) -> None:
    """The Ziggurat's draws: mean 0, variance 1, no skew or excess kurtosis, the tail
    beyond its base layer (r ≈ 3.44) as often as a normal's, and a Kolmogorov–Smirnov
    test that does not reject; different seeds, different draws."""
    backend = solvers.make("mppi", problem)
    assert isinstance(backend, SamplingBackend)
    x = backend.compiled_normals(3, 400_000)
    se = 1 / np.sqrt(x.size)
    assert abs(x.mean()) < 5 * se
    assert abs(x.var() - 1) < 5 * np.sqrt(2) * se
    assert abs(stats.skew(x)) < 5 * np.sqrt(6) * se
    assert abs(stats.kurtosis(x)) < 5 * np.sqrt(24) * se
    for a in (1.0, 2.0, 3.0, 3.442619855899):
        expected = 2 * stats.norm.sf(a)
        assert abs((np.abs(x) > a).mean() - expected) < 5 * np.sqrt(expected / x.size)
    assert stats.kstest(x, "norm").pvalue > 1e-3
    assert not np.array_equal(x[:100], backend.compiled_normals(4, 100))
    np.testing.assert_array_equal(x[:100], backend.compiled_normals(3, 100))


def test_the_c_loop_refuses_normals_of_the_wrong_shape(problem: RHCProblem) -> None:
    backend = solvers.make("cem", problem, particles=8, generations=3)
    assert isinstance(backend, SamplingBackend)
    params = straight_params(problem)
    p, nominal = problem.pack(params), problem.terminal_plan(params)
    with pytest.raises(ValueError, match="noise"):
        backend.compiled_search(nominal, p, 0, np.zeros((2, 8, problem.n_z)))
    with pytest.raises(ValueError, match="p"):
        backend.compiled_search(nominal, p[:-1], 0)


@pytest.mark.parametrize("name", ["mppi", "cem"])
def test_compiled_and_numpy_solves_find_plans_of_equal_quality(
    problem: RHCProblem, name: str
) -> None:
    """Different random streams (C's and numpy's), the same method: over 8 seeds the
    median costs agree within 10 % on the smooth problem."""
    params = straight_params(problem)
    costs = {}
    for compiled in (True, False):
        backend = solvers.make(name, problem, compiled=compiled)
        costs[compiled] = np.median(
            [backend.solve(params, None, np.random.default_rng(s)).cost for s in range(8)]
        )
    assert costs[True] == pytest.approx(costs[False], rel=0.1)
