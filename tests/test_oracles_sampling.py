"""Independent oracles for the sampling backends (``solvers/sampling.py``, ``mppi.py``,
``cem.py`` and the C loop ``sampling_driver.c``).

The existing tests compare the C loop with the numpy loop given the same unit normals,
so a bug shared by both (how the normals are scaled, how the weights or the refit are
formed) passed on both sides. Here every expectation is a number worked out by hand
from the documented formulas:

- the noise of each input is ``noise`` × (upper − lower) *of that input* (the surge u
  and the yaw rate ω have different ranges in both problems used here);
- a vehicle whose desired path lies to its left turns left (ω⁰ > 0), to its right
  right, and the mirrored problem with mirrored normals gives the mirrored plan;
- iCEM's coloured noise has a log-log spectral slope of −β;
- MPPI's weights w ∝ exp(−(J − J_min)/λ), λ = temperature × std of the finite costs;
- CEM's refit μ ← α μ + (1 − α) mean(elites), σ likewise, the elites the lowest costs,
  the best previous elites carried into the next samples.

Two problems: the paper's (M = 10, u ∈ [0, 2], ω ∈ [−π/2, π/2]; the session fixture
``problem``) and the tiny M = 1 problem of ``tests/test_oracles_internals.py``
(u ∈ [0, 2], ω ∈ [−0.9, 0.9], its Eq. 10 cost ``hand_cost`` written out by hand). For
PSO_PARAMS that cost is J(u, ω) = 0.85 (10 − u/2)² + 0.02 (u − 2)² + 0.2475 ω² + 15
(γ/2 = 0.85, δt = 0.5, Q_x = 0.3, r_u = 0.04, r_ω = 0.07; the heading error at step 1
is −ω/2): strictly decreasing in u on [0, 2] and increasing in |ω|, which is what the
scenarios below use to know which sequence is the best.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import FloatArray
from rhc_toolbox.solvers.cem import CEMSolver, colored_noise
from rhc_toolbox.solvers.mppi import MPPISolver
from rhc_toolbox.solvers.sampling import SamplingBackend
from tests.test_oracles_internals import PSO_PARAMS, hand_cost, settings

BACKENDS = ("mppi", "cem")
PATHS = (True, False)  # the C loop (compiled) and the numpy loop


@pytest.fixture(scope="module")
def tiny() -> RHCProblem:
    """The M = 1 problem of tests/test_oracles_internals.py (bounds u ∈ [0, 2],
    ω ∈ [−0.9, 0.9]: ranges 2 and 1.8)."""
    return RHCProblem(settings(1))


def sampler(name: str, problem: RHCProblem, **options: object) -> SamplingBackend:
    backend = solvers.make(name, problem, **options)
    assert isinstance(backend, SamplingBackend)
    return backend


def run(
    backend: SamplingBackend, nominal: FloatArray, p: FloatArray, noise: FloatArray
) -> tuple[FloatArray, float, FloatArray]:
    """The C loop (``compiled_search``) or the numpy loop (``search``) from the unit
    normals ``noise`` (generations × particles × n_z), with the history."""
    if backend.compiled:
        best, cost, history = backend.compiled_search(nominal, p, 0, noise, diagnostics=True)
    else:
        draws = iter(noise)
        best, cost, history = backend.search(nominal, p, lambda: next(draws), diagnostics=True)
    assert history is not None
    return best, cost, history


def test_hand_cost_is_the_samplers_objective_on_the_tiny_problem(tiny: RHCProblem) -> None:
    """Oracle self-check: the samplers' search objective ("shared", the one cost) on the
    tiny problem is ``hand_cost`` (so the hand expectations below are about the
    samplers, not about the cost), in the compiled lane code and on the VM, and the
    closed form of the module doc: J(2, 0) = 0.85·81 + 15 = 83.85."""
    p = tiny.pack(PSO_PARAMS)
    Z = np.array([[1.5, 0.6], [1.5, -0.4], [2.0, 0.0], [0.3, -0.9]])
    expected = [hand_cost(z) for z in Z]
    for compiled in PATHS:
        backend = sampler("mppi", tiny, particles=4, generations=1, compiled=compiled)
        np.testing.assert_allclose(backend.costs(Z, p), expected, rtol=1e-13)
    closed = [0.85 * (10 - u / 2) ** 2 + 0.02 * (u - 2) ** 2 + 0.2475 * w**2 + 15 for u, w in Z]
    np.testing.assert_allclose(expected, closed, rtol=1e-13)
    assert hand_cost(np.array([2.0, 0.0])) == pytest.approx(83.85, rel=1e-14)


# -- the noise of each input -----------------------------------------------------------------


@pytest.mark.parametrize("name", BACKENDS)
def test_a_samples_deviation_is_noise_times_its_own_inputs_range(
    problem: RHCProblem, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Oracle (numpy iterate, paper problem): ``noise`` = 0.15, so σ_u = 0.15·(2 − 0) =
    0.3 on u⁰..u⁹ and σ_ω = 0.15·(π/2 − (−π/2)) = 0.15π ≈ 0.4712 on ω⁰..ω⁹. From the
    nominal u = 1, ω = 0 with unit normals |z| ≤ 1.5 nothing is clipped (1 ± 0.45 in
    [0, 2], ±0.707 in ±π/2), so a sample minus the nominal is exactly 0.3·z on the
    u-part and 0.15π·z on the ω-part (the costs are stubbed: none is evaluated)."""
    backend = sampler(name, problem, particles=6, generations=1, noise=0.15)
    monkeypatch.setattr(backend, "costs", lambda Z, p: np.arange(Z.shape[0], dtype=float))
    M = problem.horizon
    nominal = problem.join(np.column_stack([np.ones(M), np.zeros(M)]))
    z = np.clip(np.random.default_rng(3).standard_normal((6, 2 * M)), -1.5, 1.5)
    p = np.zeros(problem.n_p)
    _, samples, _ = backend.iterate(backend.start(nominal), p, z)
    np.testing.assert_allclose(samples[:, :M] - 1.0, 0.3 * z[:, :M], rtol=0, atol=1e-14)
    np.testing.assert_allclose(samples[:, M:], 0.15 * math.pi * z[:, M:], rtol=0, atol=1e-14)
    np.testing.assert_allclose(backend.sigma0(), np.repeat([0.3, 0.15 * math.pi], M), rtol=1e-15)


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize("name", BACKENDS)
def test_the_best_sample_is_the_nominal_moved_by_each_inputs_own_sigma(
    tiny: RHCProblem, name: str, compiled: bool
) -> None:
    """Oracle (C and numpy loops, tiny problem, one iteration of 2 samples): ``noise`` =
    0.15, σ = (0.15·2, 0.15·1.8) = (0.30, 0.27). From the nominal (0.4, 0.5) sample 0
    has the unit normals (0, 0) (it is the nominal) and sample 1 (1, −1):
    (0.4 + 0.30, 0.5 − 0.27) = (0.70, 0.23), with more u and less |ω|, so cheaper than
    the nominal (J decreasing in u, increasing in |ω|; strictly along the segment
    between them). The final mean lies on that segment short of sample 1 (MPPI: weights
    (e^(−2/0.5), 1), the costs' std being half their gap; CEM, one elite, α = 0.4:
    0.4·nominal + 0.6·sample 1), so it is dearer: the best is sample 1, (0.70, 0.23),
    at J = hand_cost, not row 0. A σ of the other input would give (0.67, 0.20)."""
    extra = {"smoothing": 0.4} if name == "cem" else {}
    backend = sampler(
        name, tiny, particles=2, generations=1, noise=0.15, compiled=compiled, **extra
    )
    p = tiny.pack(PSO_PARAMS)
    noise = np.array([[[0.0, 0.0], [1.0, -1.0]]])
    best, cost, history = run(backend, np.array([0.4, 0.5]), p, noise)
    np.testing.assert_allclose(best, [0.70, 0.23], rtol=0, atol=1e-14)
    assert cost == pytest.approx(hand_cost(np.array([0.70, 0.23])), rel=1e-13)
    np.testing.assert_allclose(
        history, [hand_cost(np.array([0.4, 0.5])), hand_cost(np.array([0.70, 0.23]))], rtol=1e-13
    )


# -- a problem that needs a turn ---------------------------------------------------------------


def turn_params(problem: RHCProblem, side: float) -> ProblemParameters:
    """The vehicle at the origin heading +x; the desired path 2 m to its ``side`` (+1:
    left, −1: right) heading ±y at 0.5 m/s: (0, ±(2 + 0.5·δt·m), ±π/2); no current,
    the neighbours 50–70 m behind on the x-axis (mirror-symmetric in y)."""
    M, dt = problem.horizon, problem.settings.dt
    m = np.arange(M + 1)
    eta_d = np.column_stack(
        [np.zeros(M + 1), side * (2.0 + 0.5 * dt * m), np.full(M + 1, side * math.pi / 2)]
    )
    others = np.zeros((problem.settings.n_others, M + 1, 2))
    others[:, :, 0] = -50.0 - 10.0 * np.arange(problem.settings.n_others)[:, None]
    return ProblemParameters(
        eta0=np.zeros(3),
        eta_d=eta_d,
        u_d=np.full(M + 1, 0.5),
        omega_d=np.zeros(M),
        current=np.zeros(2),
        others=others,
    )


def straight_plan(problem: RHCProblem) -> FloatArray:
    M = problem.horizon
    return problem.join(np.column_stack([np.ones(M), np.zeros(M)]))


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize("name", BACKENDS)
def test_a_target_to_the_left_turns_left_and_to_the_right_turns_right(
    problem: RHCProblem, name: str, compiled: bool
) -> None:
    """Oracle: warm-started from a straight plan (u = 1, ω = 0: ω⁰ = 0, so any turn comes
    from the sampling), a vehicle heading +x whose desired path runs 2 m to its left
    heading +y must turn left, ω⁰ > 0 (its heading error is +π/2; turning right makes
    it π/2 + more); mirrored to the right, ω⁰ < 0. Unambiguous here: no neighbour
    near, no current, the target abeam (not behind, where both turns would do). Each
    answer also closes most of the gap the straight plan leaves (cost < ½ of its
    cost)."""
    warm = straight_plan(problem)
    for side in (1.0, -1.0):
        params = turn_params(problem, side)
        start = problem.evaluate_cost(warm, problem.pack(params))
        backend = sampler(
            name, problem, particles=24, generations=8, warm_start=True, compiled=compiled
        )
        for seed in range(3):
            result = backend.solve(params, warm, np.random.default_rng(seed))
            assert side * result.inputs[0, 1] > 0, (side, seed, result.inputs[0])
            assert result.cost < 0.5 * start


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize("name", BACKENDS)
def test_the_mirrored_problem_with_mirrored_normals_gives_the_mirrored_plan(
    problem: RHCProblem, name: str, compiled: bool
) -> None:
    """Oracle: reflecting the world in the x-axis (y → −y, ψ → −ψ) maps the cost of
    (u, ω) on the left problem to that of (u, −ω) on the right one, and the box is
    symmetric in ω (±π/2). Noise is σ·z per input, so normals with the ω-part negated
    give the mirrored samples, equal costs, equal weights / elites: the right answer is
    the left one with ω negated and the same cost (up to rounding), and its ω⁰ > 0 on
    the left. A σ, bound or clip that is not symmetric in ω breaks this."""
    M = problem.horizon
    backend = sampler(name, problem, particles=10, generations=5, compiled=compiled)
    z = np.random.default_rng(8).standard_normal((5, 10, 2 * M))
    mirrored = z.copy()
    mirrored[:, :, M:] *= -1
    warm = straight_plan(problem)
    left = run(backend, warm, problem.pack(turn_params(problem, 1.0)), z)
    right = run(backend, warm, problem.pack(turn_params(problem, -1.0)), mirrored)
    flip = np.concatenate([np.ones(M), -np.ones(M)])
    np.testing.assert_allclose(right[0], flip * left[0], rtol=0, atol=1e-9)
    assert right[1] == pytest.approx(left[1], rel=1e-9)
    np.testing.assert_allclose(right[2], left[2], rtol=1e-9)
    assert left[0][M] > 0


# -- iCEM's coloured noise ------------------------------------------------------------------


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0, 2.5, 4.0])
def test_colored_noise_has_a_log_log_spectral_slope_of_minus_beta(beta: float) -> None:
    """Oracle: 1/f^β noise has power ∝ f^(−β), so log P_k = −β log f_k + const.

    n = 2000 rows of T = 65 (odd: every non-zero bin k = 1..32 a full complex
    coefficient, no Nyquist bin whose imaginary part irfft drops). The row's scaling to
    unit standard deviation is one positive factor per row, the same at every
    frequency: in the mean over rows of log P_kr it adds the same constant to every k,
    which the regression slope removes exactly. So the fitted slope of the mean
    log-periodogram against log f_k is −β plus the noise of mean(log |g|²), g a complex
    normal: log of an exponential variable, variance ψ'(1) = π²/6, independent across
    k. With Sxx = Σ (log f_k − mean)² = 22.71 for k = 1..32, the slope's standard error
    is sqrt(π²/6 / (n Sxx)) = 0.0060; the tolerance is 5 of those, 0.030. (The log of the
    *arithmetic* mean periodogram is biased by the row scaling, by ~0.1 at β = 2.)
    A power f^(−2β) (scaling the amplitude by f^(−β)) gives −2β, f^(+β/2) gives +β.
    β = 0 is white N(0, 1) noise (not scaled row by row)."""
    n, T = 2000, 65
    noise = colored_noise(beta, (n, T), np.random.default_rng(7))
    assert noise.shape == (n, T)
    if beta:  # every row scaled to standard deviation 1
        np.testing.assert_allclose(noise.std(axis=1), 1.0, rtol=1e-12)
    else:  # white N(0, 1), not scaled: std of 130,000 draws, standard error 0.002
        assert noise.std() == pytest.approx(1.0, abs=0.01)
    k = np.arange(1, (T - 1) // 2 + 1)
    x = np.log(k / T)
    sxx = float(((x - x.mean()) ** 2).sum())
    assert sxx == pytest.approx(22.707, abs=1e-3)
    tolerance = 5 * math.sqrt(math.pi**2 / 6 / (n * sxx))
    assert tolerance == pytest.approx(0.0301, abs=1e-4)
    periodogram = np.abs(np.fft.rfft(noise, axis=1)[:, 1:]) ** 2
    slope = np.polyfit(x, np.log(periodogram).mean(axis=0), 1)[0]
    assert slope == pytest.approx(-beta, abs=tolerance)


def test_icem_colours_each_input_over_its_own_steps(problem: RHCProblem) -> None:
    """Oracle (the unit_noise comment: [u_0..u_{M−1}, ω_0..ω_{M−1}], each input coloured
    over its own steps): with β = 2 each row's u-part and ω-part are two coloured
    sequences of length M = 10, each scaled to standard deviation exactly 1 (a
    sequence coloured over all 2M steps would not have std 1 on each half), and the
    two parts are different draws."""
    backend = sampler("cem", problem, particles=7, colored_noise=2.0)
    assert isinstance(backend, CEMSolver) and not backend.drawn_in_c()
    M = problem.horizon
    noise = backend.unit_noise(np.random.default_rng(0))
    assert noise.shape == (7, 2 * M)
    np.testing.assert_allclose(noise[:, :M].std(axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(noise[:, M:].std(axis=1), 1.0, rtol=1e-12)
    assert not np.allclose(noise[:, :M], noise[:, M:])


# -- MPPI's weights ---------------------------------------------------------------------------


def hand_mppi_mean(samples: FloatArray, costs: list[float], temperature: float) -> FloatArray:
    """w_i = exp(−(J_i − J_min)/λ) (0 for an infinite J_i), λ = temperature × the
    population standard deviation of the finite costs; the w-weighted mean."""
    finite = [J for J in costs if math.isfinite(J)]
    mean = sum(finite) / len(finite)
    spread = math.sqrt(sum((J - mean) ** 2 for J in finite) / len(finite))
    lam = temperature * spread
    w = np.array([math.exp(-(J - min(finite)) / lam) if math.isfinite(J) else 0.0 for J in costs])
    return np.asarray(w @ samples / w.sum())


@pytest.mark.parametrize(
    ("temperature", "expected"),
    [(0.8, [0.8435297749, 0.2151122389]), (2.0, [0.9309599811, 0.0835230422])],
)
def test_mppi_moves_to_the_weighted_mean_for_known_costs(
    tiny: RHCProblem,
    temperature: float,
    expected: list[float],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Oracle (numpy iterate, costs stubbed): ``noise`` = 0.25, σ = (0.5, 0.45); from the
    nominal (1, 0) the normals (0.4, −0.2), (1, 1), (−0.6, 0.8), (0.2, −1) give the
    samples (1.2, −0.09), (1.5, 0.45), (0.7, 0.36), (1.1, −0.45), none clipped. Costs
    [2, ∞, 1, 4]: the finite ones {2, 1, 4} have mean 7/3 and population std
    √14/3 = 1.2472, so λ = 0.8·1.2472 = 0.99778 (temperature 2: 2.4944); the weights
    exp(−(J − 1)/λ) = [0.36706, 0, 1, 0.04946] (temperature 2: [0.66972, 0, 1,
    0.30039]), the infinite sample's 0. The new nominal is their weighted mean
    Σ wᵢsᵢ / Σ wᵢ: u = 0.84353, ω = 0.21511 (temperature 2: 0.93096, 0.08352). The
    temperature's default is 0.5: neither value here is it or 1."""
    backend = sampler("mppi", tiny, particles=4, generations=1, noise=0.25,
                      temperature=temperature)  # fmt: skip
    assert isinstance(backend, MPPISolver)
    costs = [2.0, math.inf, 1.0, 4.0]
    monkeypatch.setattr(backend, "costs", lambda Z, p: np.array(costs))
    z = np.array([[0.4, -0.2], [1.0, 1.0], [-0.6, 0.8], [0.2, -1.0]])
    samples = np.array([[1.2, -0.09], [1.5, 0.45], [0.7, 0.36], [1.1, -0.45]])
    state, drawn, _ = backend.iterate(np.array([1.0, 0.0]), np.zeros(tiny.n_p), z)
    np.testing.assert_allclose(drawn, samples, rtol=0, atol=1e-15)
    np.testing.assert_allclose(hand_mppi_mean(samples, costs, temperature), expected, atol=1e-9)
    np.testing.assert_allclose(state, expected, rtol=0, atol=1e-9)


def mppi_normals(sigma: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The samples (1.5, 0.6), (1.5, −0.4), (1.5, 0.2) from the nominal (1, 0), and the
    unit normals that give them: z = (sample − nominal)/σ."""
    samples = np.array([[1.5, 0.6], [1.5, -0.4], [1.5, 0.2]])
    return samples, ((samples - np.array([1.0, 0.0])) / sigma)[None]


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize(("temperature", "omega"), [(0.3, 0.1724849), (3.0, 0.0787408)])
def test_mppi_loops_return_the_hand_weighted_mean_of_real_costs(
    tiny: RHCProblem, compiled: bool, temperature: float, omega: float
) -> None:
    """Oracle (C and numpy loops, tiny problem, real costs): three samples at u = 1.5 with
    ω = 0.6, −0.4, 0.2 from the nominal (1, 0). Their costs differ only by 0.2475 ω²:
    J − J_min = (0.0792, 0.0297, 0), population std 0.032668, so at temperature 0.3
    λ = 0.0098005 and w = (3.09e−4, 0.04829, 1): the mean ω = 0.17248; at temperature
    3, λ = 0.098005, w = (0.44569, 0.73857, 1): ω = 0.07874 (λ = std alone would give
    0.06167).
    Either mean (u = 1.5, |ω| < 0.2) is cheaper than every sample and than the nominal
    (u = 1 costs ≈ 4 more), so it is the loop's answer, and the history (generations
    + 1 values, the final mean counted in the last) is [J(1, 0), J(mean)]."""
    backend = sampler("mppi", tiny, particles=3, generations=1, noise=0.25,
                      temperature=temperature, compiled=compiled)  # fmt: skip
    p = tiny.pack(PSO_PARAMS)
    samples, noise = mppi_normals(backend.sigma0())
    costs = [hand_cost(s) for s in samples]
    mean = hand_mppi_mean(samples, costs, temperature)
    np.testing.assert_allclose(mean, [1.5, omega], rtol=0, atol=1e-7)
    best, cost, history = run(backend, np.array([1.0, 0.0]), p, noise)
    np.testing.assert_allclose(best, mean, rtol=0, atol=1e-9)
    assert cost == pytest.approx(hand_cost(mean), rel=1e-12)
    expected = [hand_cost(np.array([1.0, 0.0])), hand_cost(mean)]
    assert hand_cost(mean) < min(costs)
    np.testing.assert_allclose(history, expected, rtol=1e-12)


# -- CEM's refit ----------------------------------------------------------------------------


def test_cem_refits_to_the_lowest_cost_elites_with_smoothing_and_keeps_the_best(
    tiny: RHCProblem, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Oracle (numpy iterate, costs stubbed), 5 particles, elite_fraction 0.4 → 2 elites,
    keep_elites 0.5 → round(0.5·2) = 1 kept, α = ``smoothing`` = 0.3 (default 0.1),
    ``noise`` 0.25: σ⁰ = (0.5, 0.45), μ⁰ = (1, 0).

    Iteration 1, normals rows (0.2, 0.4), (−0.6, 1.2), (1.0, −1.0), (0.8, −0.4),
    (−1.0, 0.2): samples s = μ⁰ + σ⁰z = (1.1, 0.18), (0.7, 0.54), (1.5, −0.45),
    (1.4, −0.18), (0.5, 0.09). Costs [3, 1, 5, 2, 4]: elites s₁, s₃ in that order (not
    the first two, not the two dearest). Their mean (1.05, 0.18), population std
    (0.35, 0.36), so μ¹ = 0.3μ⁰ + 0.7·mean = (1.035, 0.126) and
    σ¹ = 0.3σ⁰ + 0.7·std = (0.395, 0.387).

    Iteration 2, normals all (1, −1): samples μ¹ + σ¹(1, −1) = (1.43, −0.261), but the
    first is the best elite carried over, s₁ = (0.7, 0.54). Costs [2, 6, 0.5, 9, 7]:
    elites rows 2 and 0, so μ² = 0.3μ¹ + 0.7·mean((1.43, −0.261), (0.7, 0.54)) =
    0.3(1.035, 0.126) + 0.7(1.065, 0.1395) = (1.056, 0.13545) and
    σ² = 0.3σ¹ + 0.7·(0.365, 0.4005) = (0.374, 0.39645)."""
    backend = sampler("cem", tiny, particles=5, generations=2, noise=0.25, elite_fraction=0.4,
                      keep_elites=0.5, smoothing=0.3)  # fmt: skip
    assert isinstance(backend, CEMSolver)
    assert backend.c_parameters() == (0.0, 2, 0.3, 1)
    script = iter([[3.0, 1.0, 5.0, 2.0, 4.0], [2.0, 6.0, 0.5, 9.0, 7.0]])
    monkeypatch.setattr(backend, "costs", lambda Z, p: np.array(next(script)))
    p = np.zeros(tiny.n_p)
    z1 = np.array([[0.2, 0.4], [-0.6, 1.2], [1.0, -1.0], [0.8, -0.4], [-1.0, 0.2]])
    state = backend.start(np.array([1.0, 0.0]))
    state, s1, _ = backend.iterate(state, p, z1)
    np.testing.assert_allclose(
        s1, [[1.1, 0.18], [0.7, 0.54], [1.5, -0.45], [1.4, -0.18], [0.5, 0.09]], atol=1e-15
    )
    mu, sigma, elites = state
    np.testing.assert_allclose(elites, [[0.7, 0.54], [1.4, -0.18]], atol=1e-15)
    np.testing.assert_allclose(mu, [1.035, 0.126], rtol=0, atol=1e-14)
    np.testing.assert_allclose(sigma, [0.395, 0.387], rtol=0, atol=1e-14)
    state, s2, _ = backend.iterate(state, p, np.tile([1.0, -1.0], (5, 1)))
    np.testing.assert_allclose(s2[0], [0.7, 0.54], atol=1e-15)
    np.testing.assert_allclose(s2[1:], np.tile([1.43, -0.261], (4, 1)), atol=1e-14)
    mu, sigma, elites = state
    np.testing.assert_allclose(mu, [1.056, 0.13545], rtol=0, atol=1e-14)
    np.testing.assert_allclose(sigma, [0.374, 0.39645], rtol=0, atol=1e-14)
    np.testing.assert_allclose(backend.mean(state), mu)


CEM_OMEGA_1 = [0.7, 0.1, 0.8, 0.25]
"""The iteration-1 samples' ω of the loop oracle (every u at 2)."""
CEM_OMEGA_2 = [0.9, 0.5, -0.6, -0.2]
"""The iteration-2 ω drawn (row 0's then replaced by the kept elite)."""


def cem_normals(sigma0: FloatArray) -> FloatArray:
    """Unit normals (2 × 4 × 2) that put the samples at the ω above from μ⁰_ω = 0.5 (σ⁰)
    and from the hand refit μ¹_ω = 0.2725, σ¹_ω = 0.1875; the u-normals +1 push u above
    u_max = 2, where it is clipped."""
    noise = np.ones((2, 4, 2))
    noise[0, :, 1] = (np.array(CEM_OMEGA_1) - 0.5) / sigma0[1]
    noise[1, :, 1] = (np.array(CEM_OMEGA_2) - 0.2725) / 0.1875
    return noise


@pytest.mark.parametrize("compiled", PATHS)
def test_cem_loops_refit_keep_the_best_elite_and_end_at_the_hand_mean(
    tiny: RHCProblem, compiled: bool
) -> None:
    """Oracle (C and numpy loops, tiny problem, real costs): 4 particles, elite_fraction
    0.5 → 2 elites, keep_elites 0.5 → 1 kept, α = ``smoothing`` = 0.3, ``noise`` 0.25 →
    σ⁰ = (0.5, 0.45), μ⁰ = (2, 0.5). Every u is clipped to u_max = 2 (and μ_u stays 2),
    so the costs rank by |ω| alone (J increasing in |ω|).

    Iteration 1: ω = 0.7, 0.1, 0.8, 0.25 → elites 0.1 (row 1), 0.25 (row 3), mean
    0.175, population std 0.075: μ¹_ω = 0.3·0.5 + 0.7·0.175 = 0.2725,
    σ¹_ω = 0.3·0.45 + 0.7·0.075 = 0.1875, σ¹_u = 0.3·0.5 + 0.7·0 = 0.15. Best so far
    (2, 0.1).

    Iteration 2: drawn ω = 0.9, 0.5, −0.6, −0.2 around μ¹ with σ¹; row 0 becomes the
    best elite kept, (2, 0.1). Elites 0.1 (row 0) and −0.2 (row 3), mean −0.05:
    μ²_ω = 0.3·0.2725 + 0.7·(−0.05) = 0.04675, cheaper than any sample, so the answer
    is (2, 0.04675) and the history [J(2, 0.5), J(2, 0.1), J(2, 0.04675)].

    Without the kept elite the elites would be −0.2 and 0.5 (μ²_ω = 0.18675, answer
    (2, 0.1)); keeping the worse elite (0.25) gives 0.09925; α and 1 − α swapped,
    μ¹_ω = 0.4025; σ not refit, other iteration-2 samples; the two dearest as elites,
    μ¹_ω = 0.675."""
    backend = sampler("cem", tiny, particles=4, generations=2, noise=0.25, elite_fraction=0.5,
                      keep_elites=0.5, smoothing=0.3, compiled=compiled)  # fmt: skip
    assert backend.c_parameters() == (0.0, 2, 0.3, 1)
    np.testing.assert_allclose(backend.sigma0(), [0.5, 0.45], rtol=1e-15)
    best, cost, history = run(backend, np.array([2.0, 0.5]), tiny.pack(PSO_PARAMS),
                              cem_normals(backend.sigma0()))  # fmt: skip
    np.testing.assert_allclose(best, [2.0, 0.04675], rtol=0, atol=1e-12)
    answer = hand_cost(np.array([2.0, 0.04675]))
    assert cost == pytest.approx(answer, rel=1e-12)
    J = [hand_cost(np.array([2.0, w])) for w in (0.5, 0.1)]
    np.testing.assert_allclose(history, [*J, answer], rtol=1e-12)
