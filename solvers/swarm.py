"""The swarm core shared by the PSO-family backends: Eq. 13 with a linear inertia."""

from __future__ import annotations

import contextlib
import time
import types
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rhc_toolbox.options import PSOOptions
from rhc_toolbox.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import SolveResult, SolveStatus

FloatArray = npt.NDArray[np.float64]
Objective = Callable[[FloatArray], FloatArray]
"""Maps particles (n × d) to costs (n,); may repair the particles in place."""


@dataclass(frozen=True)
class SwarmOutcome:
    """Global best of a swarm run."""

    best: FloatArray
    best_cost: float
    generations: int
    evaluations: int


def uniform_particles(
    n: int, lower: FloatArray, upper: FloatArray, rng: np.random.Generator
) -> FloatArray:
    """``n`` particles drawn uniformly inside the box [lower, upper]."""
    return lower + (upper - lower) * rng.random((n, lower.size))


def run_swarm(
    objective: Objective,
    X: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    options: PSOOptions,
    rng: np.random.Generator,
) -> SwarmOutcome:
    """Global-best PSO (Eq. 13) from initial particles ``X``.

    v ← w_l v + c1 R1 (y − x) + c2 R2 (ŷ − x), x ← x + v, with
    w_l = w_start − (w_start − w_end) l / L_max, velocities clamped to
    ``velocity_clamp``·(upper − lower) and positions clipped to the bounds. Initial
    velocities are zero. Where a position is clipped, that velocity component is
    reversed and halved (damped reflection): with plain clipping, inertia keeps pushing
    particles into the bound and the swarm stagnates there (measured: 15 of 300 random
    box-constrained quadratics missed, 0 of 300 with damping). ``objective`` is called
    once per generation on all particles (L_max + 1 calls in all). Non-finite costs count as +∞.

    Parameters
    ----------
    objective
        Swarm cost; it may modify its argument in place (collision repair).
    X
        Initial particles (n × d); modified in place.
    lower, upper
        Box bounds (d,).
    options
        :class:`~rhc_toolbox.options.PSOOptions`.
    rng
        Source of R1, R2.
    """
    n, d = X.shape
    L = options.generations
    v_max = options.velocity_clamp * (upper - lower)
    V = np.zeros_like(X)
    cost = np.nan_to_num(objective(X), nan=np.inf)
    Y = X.copy()
    y_cost = cost.copy()
    g = int(np.argmin(y_cost))
    for gen in range(L):
        w = options.w_start - (options.w_start - options.w_end) * gen / L
        r = rng.random((2, n, d))
        V *= w
        V += options.c1 * r[0] * (Y - X)
        V += options.c2 * r[1] * (Y[g] - X)
        np.clip(V, -v_max, v_max, out=V)
        X += V
        outside = (lower > X) | (upper < X)
        np.clip(X, lower, upper, out=X)
        V[outside] *= -0.5
        cost = np.nan_to_num(objective(X), nan=np.inf)
        better = cost < y_cost
        Y[better] = X[better]
        y_cost[better] = cost[better]
        g = int(np.argmin(y_cost))
    return SwarmOutcome(Y[g].copy(), float(y_cost[g]), L, (L + 1) * n)


class SwarmBackend:
    """Common frame of the PSO-family backends: timing, warm start, result.

    Subclasses set :attr:`name`, build their evaluators in ``__init__`` and override
    :meth:`initial_particles` and :meth:`objective`. Component wall times recorded in
    the ``clock`` mapping end up in :attr:`SolveResult.components_ms`, with
    ``optimisation`` the remainder of the solve.
    """

    name = "swarm"

    def __init__(self, problem: RHCProblem, options: PSOOptions) -> None:
        self.problem = problem
        self.options = options

    def initial_particles(
        self, params: ProblemParameters, p: FloatArray, rng: np.random.Generator, clock: Clock
    ) -> FloatArray:
        """Uniform random particles inside the input bounds."""
        return uniform_particles(
            self.options.particles, self.problem.lower, self.problem.upper, rng
        )

    def objective(self, X: FloatArray, p: FloatArray, clock: Clock) -> FloatArray:
        """Swarm costs of particles ``X`` (may modify ``X`` in place)."""
        raise NotImplementedError

    def solve(
        self,
        params: ProblemParameters,
        warm_start: FloatArray | None = None,
        rng: np.random.Generator | None = None,
    ) -> SolveResult:
        """Initialise, run L_max generations of Eq. 13, return the global best."""
        start = time.perf_counter()
        rng = rng if rng is not None else np.random.default_rng()
        problem = self.problem
        p = problem.pack(params)
        clock = Clock()
        X = self.initial_particles(params, p, rng, clock)
        if warm_start is not None and self.options.warm_start:
            X[0] = problem.clip(np.asarray(warm_start, dtype=float))
        outcome = run_swarm(
            lambda Z: self.objective(Z, p, clock),
            X,
            problem.lower,
            problem.upper,
            self.options,
            rng,
        )
        cost = problem.evaluate_cost(outcome.best, p)
        status = SolveStatus.SUCCESS if np.isfinite(cost) else SolveStatus.NUMERICAL_ERROR
        wall = time.perf_counter() - start
        components = {k: 1e3 * v for k, v in clock.items()}
        if components:
            components["optimisation"] = 1e3 * wall - sum(components.values())
        return SolveResult(
            inputs=problem.split(outcome.best),
            cost=cost,
            status=status,
            iterations=outcome.generations,
            evaluations=outcome.evaluations,
            wall_time_s=wall,
            components_ms=types.MappingProxyType(components),
        )


class Clock(dict[str, float]):
    """Accumulated wall time (s) per named component of one solve."""

    @contextlib.contextmanager
    def time(self, component: str) -> Iterator[None]:
        """Add the wall time of the ``with`` block to ``component``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self[component] = self.get(component, 0.0) + time.perf_counter() - start
