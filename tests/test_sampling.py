"""The sampling backends, MPPI and CEM / iCEM (issue 23, in part): against IPOPT's optimum
of a smooth problem, their history and budget, CEM's coloured noise, bad options; the
shared contract covers them through the registry (tests/test_contract.py)."""

from __future__ import annotations

import numpy as np
import pytest

from rhc_toolbox import ScenarioError, load_scenario, solvers
from rhc_toolbox.config.options import CEMOptions, MPPIOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.cem import colored_noise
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
