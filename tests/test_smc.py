"""SMC particle initialisation (Alg. 2, Eq. 26–27): the Python reference, and the
compiled one in the driver, which gives the same particles from the same random numbers.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from filterpy.monte_carlo import systematic_resample
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rhc_toolbox import solvers
from rhc_toolbox.config.options import SMCPSOOptions
from rhc_toolbox.control.problem import BatchEvaluator, ProblemParameters, RHCProblem, map_particles
from rhc_toolbox.solvers.smc import (
    CompiledSMC,
    SMCInitialiser,
    free_inputs,
    kernel_centre,
    legacy_random_state,
    normalised_weights,
    penultimate_function,
    selection_sample,
)
from rhc_toolbox.solvers.smc_pso import SMCPSOSolver
from rhc_toolbox.solvers.swarm import uniform_particles
from tests.helpers import straight_params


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
    from rhc_toolbox.world import model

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
    with legacy_random_state() as seed:
        seed(7)
        inside = np.random.random()  # noqa: NPY002
        seed(7)
        assert np.random.random() == inside  # noqa: NPY002
    assert np.random.random() == before  # noqa: NPY002
    assert inside == np.random.RandomState(7).random_sample()


@pytest.fixture(scope="module")
def compiled_smc(problem: RHCProblem) -> SMCPSOSolver:
    solver = solvers.make("smc-pso", problem)
    assert isinstance(solver, SMCPSOSolver) and solver.compiled_smc is not None
    return solver


def filterpy_with_offset(weights: np.ndarray, seed: int) -> tuple[np.ndarray | None, float]:
    """filterpy's systematic_resample after seeding the legacy generator with ``seed``,
    and the offset it drew (None where filterpy indexes past the end)."""
    with legacy_random_state() as seed_legacy:
        seed_legacy(seed)
        u0 = np.random.random()  # noqa: NPY002
        seed_legacy(seed)
        try:
            index = systematic_resample(weights)
        except IndexError:  # rounding left a position above the total
            return None, u0
    return np.asarray(index), u0


weights_st = st.one_of(
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=120),
    st.lists(st.floats(0.0, 1e-300), min_size=1, max_size=60),
    st.lists(st.floats(1e-12, 1e12), min_size=1, max_size=60),
)


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(raw=weights_st, seed=st.integers(0, 2**32 - 1), spike=st.integers(0, 200))
@example(raw=[0.0] * 9 + [1.0], seed=0, spike=0)  # one non-zero weight, last
@example(raw=[1.0] + [0.0] * 9, seed=1, spike=0)  # one non-zero weight, first
@example(raw=[1.0] * 50, seed=2, spike=0)  # all equal
@example(raw=[5e-324] * 7, seed=3, spike=0)  # tiny (denormal) weights
@example(raw=[1.0], seed=4, spike=0)
def test_compiled_systematic_resample_is_filterpys(
    compiled_smc: SMCPSOSolver, raw: list[float], seed: int, spike: int
) -> None:
    assert compiled_smc.compiled_smc is not None
    w = np.array(raw, dtype=float)
    if spike and w.size > 1:  # one dominant weight among the others
        w[spike % w.size] = w.max() * 1e6 + 1.0
    weights = normalised_weights(w)
    expected, u0 = filterpy_with_offset(weights, seed)
    got = compiled_smc.compiled_smc.systematic_resample(weights, u0)
    if expected is None:  # filterpy fails; the driver clamps to the last index
        assert got[-1] == w.size - 1
        return
    np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"smc_iterations": 1},
        {"smc_iterations": 0},
        {"smc_iterations": 5, "candidates": 60, "particles": 60},
        {"kernel_sigma": 1e-3, "violation_weight": 0.0},  # weights underflow: uniform
        {"jitter": 0.5, "candidates": 73, "particles": 17},
    ],
)
@pytest.mark.parametrize("case", ["turning", "straight"])
def test_compiled_initialisation_is_the_reference(
    problem: RHCProblem, compiled_smc: SMCPSOSolver, changes: dict[str, float], case: str
) -> None:
    options = dataclasses.replace(SMCPSOOptions(), **changes)
    if "kernel_sigma" in changes:  # compiled into the generated kernel weight
        built = solvers.make("smc-pso", problem, options)
        assert isinstance(built, SMCPSOSolver)
        solver = built
    else:  # the rest are arguments of the compiled initialisation
        solver = compiled_smc
    assert solver.library is not None
    compiled = CompiledSMC(solver.library, problem, options)
    # the reference on the same compiled per-candidate function; the driver evaluates
    # the candidates through their lane form (rhc_toolbox.control.simd), whose sin/cos may differ
    # from the C library's in the last bit: the same particles to rounding, and the same
    # resampled candidates (a different choice would differ by far more than 1e-12)
    function = solver.library.function("smc_penultimate")
    same = SMCInitialiser(
        problem,
        options,
        BatchEvaluator(map_particles(function, options.candidates), options.candidates),
        BatchEvaluator(map_particles(function, options.particles), options.particles),
    )
    virtual = SMCInitialiser(problem, options)  # on the CasADi virtual machine
    params = turning_params(problem) if case == "turning" else straight_params(problem)
    p = problem.pack(params)
    for seed in range(4):
        rng = np.random.default_rng(seed)
        randoms = same.draw(rng)
        X_c = compiled.initialise(p, seed, randoms)
        np.testing.assert_allclose(X_c, same(params, p, rng, randoms), rtol=0, atol=1e-12)
        # the VM rollout agrees with the compiled one to rounding (test_codegen)
        np.testing.assert_allclose(X_c, virtual(params, p, rng, randoms), rtol=0, atol=1e-12)


def test_compiled_initialisation_invariants(
    problem: RHCProblem, compiled_smc: SMCPSOSolver
) -> None:
    """The xoshiro path: reproducible per seed, bounds, the Eq. 19 last input, and better
    than uniform (per seed nearer Ω; the best cost over seeds, in the median — the
    uniform particles here share no draws with the SMC candidates)."""
    assert compiled_smc.compiled_smc is not None
    params = turning_params(problem)
    p = problem.pack(params)
    options = compiled_smc.smc_options
    M = problem.horizon
    out_all = problem.batch(penultimate_function(problem, options), options.particles)
    cost = problem.batch("cost", options.particles)
    best_smc, best_uniform = [], []
    for seed in range(15):
        X = compiled_smc.compiled_smc.initialise(p, seed)
        np.testing.assert_array_equal(X, compiled_smc.compiled_smc.initialise(p, seed))
        assert not np.array_equal(X, compiled_smc.compiled_smc.initialise(p, seed + 100))
        assert X.shape == (options.particles, 2 * M)
        assert np.all(problem.lower <= X) and np.all(problem.upper >= X)
        out = out_all(X, p)
        np.testing.assert_allclose(X[:, M - 1], out[:, 3], atol=1e-12)
        np.testing.assert_allclose(X[:, 2 * M - 1], out[:, 4], atol=1e-12)
        X_uni = uniform_particles(
            options.particles, problem.lower, problem.upper, np.random.default_rng(seed)
        )
        assert np.median(residual_norm(problem, X, p)) < 0.5 * np.median(
            residual_norm(problem, X_uni, p)
        )
        best_smc.append(cost(X, p).min())
        best_uniform.append(cost(X_uni, p).min())
    assert np.median(best_smc) < np.median(best_uniform)


def test_resampled_particles_are_jittered_copies(problem: RHCProblem) -> None:
    """One round: every particle is a candidate plus jitter on the free inputs, clipped."""
    options = SMCPSOOptions(smc_iterations=1, jitter=0.01)
    smc = SMCInitialiser(problem, options)
    params = turning_params(problem)
    p = problem.pack(params)
    randoms = smc.draw(np.random.default_rng(0))
    X = smc(params, p, np.random.default_rng(0), randoms)
    lower, upper = problem.lower, problem.upper
    candidates = lower + (upper - lower) * randoms.box
    free = free_inputs(problem.horizon)
    width = options.jitter * (upper - lower)[free]
    for x in X:
        gap = np.abs(candidates[:, free] - x[free]) / width
        assert gap.max(axis=1).min() < 6.0  # a copy of some candidate, within 6σ of jitter


def test_weights_follow_eq26_and_eq27(problem: RHCProblem) -> None:
    options = SMCPSOOptions(kernel_sigma=0.7, violation_weight=0.25)
    params = straight_params(problem)  # some candidates meet Eq. 27, some do not
    p = problem.pack(params)
    s = problem.settings
    X = uniform_particles(200, problem.lower, problem.upper, np.random.default_rng(3))
    out = problem.batch(penultimate_function(problem, options), 200)(X, p)
    centre = kernel_centre(params, s.dt)
    M = problem.horizon
    eta = np.array([problem.trajectory(z, p)[M - 1] for z in X])
    np.testing.assert_allclose(out[:, :3], eta, atol=1e-12)
    kernel = np.exp(-0.5 * np.sum((eta[:, :2] - centre) ** 2, axis=1) / 0.7**2)
    violates = (out[:, 5] >= s.u_max) | (out[:, 6] >= s.omega_max)
    assert violates.any() and not violates.all()
    np.testing.assert_allclose(out[:, 7], kernel * np.where(violates, 0.25, 1.0), rtol=1e-12)
    weights = SMCInitialiser(problem, options).weights(out)
    assert weights.sum() == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(weights, out[:, 7] / out[:, 7].sum(), rtol=1e-12)
    np.testing.assert_array_equal(normalised_weights(np.zeros(4)), np.full(4, 0.25))


@given(n=st.integers(1, 200), data=st.data())
def test_selection_sample_takes_k_sorted_distinct(n: int, data: st.DataObject) -> None:
    k = data.draw(st.integers(0, n))
    seed = data.draw(st.integers(0, 2**32 - 1))
    chosen = selection_sample(np.random.default_rng(seed).random(n), k)
    assert chosen.size == k and np.all(np.diff(chosen) > 0)
    assert chosen.size == 0 or (chosen[0] >= 0 and chosen[-1] < n)
