"""SMC particle initialisation (Alg. 2, Eq. 26–27)."""

from __future__ import annotations

import numpy as np
import pytest

from rhc_toolbox.options import SMCPSOOptions
from rhc_toolbox.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.smc import SMCInitialiser, kernel_centre, legacy_random_from
from rhc_toolbox.solvers.swarm import uniform_particles


def turning_params(problem: RHCProblem) -> ProblemParameters:
    """Desired path 2 m to the left, heading up: a terminal region not met by chance."""
    M, dt = problem.horizon, problem.settings.dt
    m = np.arange(M + 1)
    eta_d = np.column_stack([np.full(M + 1, 1.0), 2.0 + 0.5 * dt * m, np.full(M + 1, np.pi / 2)])
    n_o = problem.settings.n_others
    others = np.full((n_o, M + 1, 2), 50.0)
    return ProblemParameters(
        eta0=np.zeros(3),
        eta_d=eta_d,
        u_d=np.full(M + 1, 0.5),
        omega_d=np.zeros(M),
        current=np.array([0.28, 0.28]),
        others=others,
    )


def residual_norm(problem: RHCProblem, X: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance to Ω (Eq. 22): |y_e(T)| plus the negative part of x_e(T)."""
    r = problem.batch("terminal_residuals", len(X))(X, p)
    return np.abs(r[:, 0]) + np.maximum(-r[:, 1], 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_smc_beats_uniform_initialisation(problem: RHCProblem, seed: int) -> None:
    options = SMCPSOOptions()
    smc = SMCInitialiser(problem, options)
    params = turning_params(problem)
    p = problem.pack(params)
    X_smc = smc(params, p, np.random.default_rng(seed))
    X_uni = uniform_particles(
        options.particles, problem.lower, problem.upper, np.random.default_rng(seed)
    )
    assert np.all(X_smc >= problem.lower) and np.all(X_smc <= problem.upper)
    assert np.median(residual_norm(problem, X_smc, p)) < 0.5 * np.median(
        residual_norm(problem, X_uni, p)
    )
    cost = problem.batch("cost", options.particles)
    assert cost(X_smc, p).min() < cost(X_uni, p).min()


def test_kernel_centre_is_one_desired_step_back(problem: RHCProblem) -> None:
    params = turning_params(problem)
    centre = kernel_centre(params, problem.settings.dt)
    np.testing.assert_allclose(centre, params.eta_d[-1, :2] - [0.0, 0.5 * problem.settings.dt])


def test_last_input_is_the_terminal_controller(problem: RHCProblem) -> None:
    options = SMCPSOOptions(smc_iterations=0)
    params = turning_params(problem)
    p = problem.pack(params)
    X = SMCInitialiser(problem, options)(params, p, np.random.default_rng(0))
    from rhc_toolbox import model

    M = problem.horizon
    s = problem.settings
    control = model.terminal_control_function(s.K_x, s.K_psi)
    for z in X[:5]:
        eta = problem.trajectory(z, p)[M - 1]
        expected = np.asarray(
            control(
                eta, params.eta_d[M - 1], params.u_d[M - 1], params.omega_d[M - 1], params.current
            )
        ).ravel()
        expected = np.clip(expected, [s.u_min, -s.omega_max], [s.u_max, s.omega_max])
        np.testing.assert_allclose([z[M - 1], z[2 * M - 1]], expected, atol=1e-12)


def test_legacy_generator_is_restored() -> None:
    # deliberately the legacy global generator: it is what filterpy's resamplers use
    np.random.seed(123)  # noqa: NPY002
    before = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    with legacy_random_from(np.random.default_rng(0)) as reseed:
        inside = np.random.random()  # noqa: NPY002
        reseed()
        second = np.random.random()  # noqa: NPY002
    assert np.random.random() == before  # noqa: NPY002
    with legacy_random_from(np.random.default_rng(0)) as reseed:
        assert np.random.random() == inside  # noqa: NPY002
        reseed()
        assert np.random.random() == second  # noqa: NPY002
