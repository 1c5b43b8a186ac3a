"""SMC particle initialisation of the paper (Alg. 2, Eq. 26–27).

Candidates are input sequences drawn uniformly within the bounds. Each round rolls them
out to step M−1 with the shared prediction, weights them with a Gaussian kernel
(Eq. 26) around

    η_μ = η_jd(T) − R(ψ_jd)[u_jd δt, 0, 0]ᵀ

(the desired terminal point one desired step back), multiplies the weight of candidates
violating Eq. 27 by ``violation_weight``, resamples (filterpy's systematic resampling)
and jitters. After the last round the final input (u_{M−1}, ω_{M−1}) is set by the
terminal controller of Eq. 19 with the current compensation of Eq. 5, clipped to the
bounds.

Eq. 27 is checked with the current: the step from η^{M−1} to η_jd(T) needs a
water-relative displacement of η_jd(T) − η^{M−1} − δtV̂_c, i.e. a speed |·|/δt below
u_max, and a heading change |ψ_jd(T) − ψ^{M−1}|/δt below ω_max.

filterpy's resampling draws from numpy's legacy global generator. To keep runs
bit-identical per seed and leave no global state changed, it is seeded from the
solver's generator before every resampling inside :func:`legacy_random_from`, which
restores the previous global state afterwards (not thread-safe; the toolbox runs
solvers in one thread per process).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

import casadi as ca
import numpy as np
from filterpy.monte_carlo import systematic_resample

from rhc_toolbox import model
from rhc_toolbox.options import SMCPSOOptions
from rhc_toolbox.problem import BatchEvaluator, ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import FloatArray
from rhc_toolbox.solvers.swarm import uniform_particles


@contextlib.contextmanager
def legacy_random_from(rng: np.random.Generator) -> Iterator[Callable[[], None]]:
    """Seed numpy's legacy global generator from ``rng``; restore it on exit.

    Yields a function that reseeds the legacy generator from ``rng`` again (2 µs),
    so several resamplings share one save/restore of the global state (~120 µs).
    """

    def reseed() -> None:
        np.random.seed(int(rng.integers(2**32)))  # noqa: NPY002

    # the legacy API is the point here: filterpy's resamplers draw from it
    saved = np.random.get_state()  # noqa: NPY002
    reseed()
    try:
        yield reseed
    finally:
        np.random.set_state(saved)  # noqa: NPY002


def penultimate_function(problem: RHCProblem) -> ca.Function:
    """(z, p) → [η^{M−1} (3), Eq. 19 input at M−1 (2, clipped), Eq. 27 speed, turn rate]."""
    sym, s = problem.symbols, problem.settings
    M, dt = s.horizon, s.dt
    eta = sym.etas[M - 1]
    err = model.body_error(eta, sym.eta_d[:, M - 1])
    control = model.terminal_control(
        err, eta[2], sym.u_d[M - 1], sym.omega_d[M - 1], sym.current, s.K_x, s.K_psi
    )
    u = ca.fmin(ca.fmax(control[0], s.u_min), s.u_max)
    w = ca.fmin(ca.fmax(control[1], -s.omega_max), s.omega_max)
    step = sym.eta_d[:2, M] - eta[:2] - dt * sym.current
    need_speed = ca.norm_2(step) / dt
    need_turn = ca.fabs(model.wrap_angle(sym.eta_d[2, M] - eta[2])) / dt
    out = ca.vertcat(eta, u, w, need_speed, need_turn)
    return ca.Function("smc_penultimate", [sym.z, sym.p], [out], ["z", "p"], ["out"], {"cse": True})


def kernel_centre(params: ProblemParameters, dt: float) -> FloatArray:
    """η_μ of Eq. 26 (positions): η_jd(T) − R(ψ_jd)[u_jd δt, 0]ᵀ."""
    x, y, psi = params.eta_d[-1]
    step = params.u_d[-1] * dt
    return np.array([x - step * np.cos(psi), y - step * np.sin(psi)])


class SMCInitialiser:
    """Alg. 2 for one problem structure and swarm size (evaluators built once).

    ``candidates`` and ``swarm`` are evaluators of :func:`penultimate_function` over
    ``options.candidates`` and ``options.particles`` (compiled ones from the backend);
    by default the problem's virtual-machine evaluators.
    """

    def __init__(
        self,
        problem: RHCProblem,
        options: SMCPSOOptions,
        candidates: BatchEvaluator | None = None,
        swarm: BatchEvaluator | None = None,
    ) -> None:
        self.problem = problem
        self.options = options
        function = penultimate_function(problem)
        self._candidates = candidates or problem.batch(function, options.candidates)
        self._swarm = swarm or problem.batch(function, options.particles)

    def weights(self, out: FloatArray, centre: FloatArray) -> FloatArray:
        """Normalised kernel weights (Eq. 26) with the Eq. 27 violation factor."""
        o, s = self.options, self.problem.settings
        dist2 = np.sum((out[:, :2] - centre) ** 2, axis=1)
        weights = np.exp(-0.5 * dist2 / o.kernel_sigma**2)
        weights[(out[:, 5] >= s.u_max) | (out[:, 6] >= s.omega_max)] *= o.violation_weight
        total = weights.sum()
        if not np.isfinite(total) or total <= 0:
            return np.full(len(out), 1.0 / len(out))
        return np.asarray(weights / total, dtype=float)

    def __call__(
        self, params: ProblemParameters, p: FloatArray, rng: np.random.Generator
    ) -> FloatArray:
        """Initial particles (particles × 2M), every one within the bounds.

        ``candidates`` sequences go through ``smc_iterations`` rounds of weighting,
        resampling and jitter; the last round resamples ``particles`` of them.
        """
        problem, o = self.problem, self.options
        M, dt = problem.horizon, problem.settings.dt
        lower, upper = problem.lower, problem.upper
        X = uniform_particles(o.candidates, lower, upper, rng)
        centre = kernel_centre(params, dt)
        free = np.r_[0 : M - 1, M : 2 * M - 1]  # inputs 0..M−2; the last comes from Eq. 19
        scale = o.jitter * (upper - lower)[free]
        with legacy_random_from(rng) as reseed:
            for round_ in range(o.smc_iterations):
                weights = self.weights(self._candidates(X, p), centre)
                if round_:
                    reseed()
                index = systematic_resample(weights)
                if round_ == o.smc_iterations - 1:
                    index = index[np.sort(rng.choice(len(index), o.particles, replace=False))]
                X = X[index]
                X[:, free] += scale * rng.standard_normal((len(X), free.size))
                np.clip(X, lower, upper, out=X)
        X = X[: o.particles]
        out = self._swarm(X, p)
        X[:, M - 1] = out[:, 3]
        X[:, 2 * M - 1] = out[:, 4]
        return X
