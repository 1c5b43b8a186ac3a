"""Conventional global-best PSO backend (Kennedy & Eberhart 1995; Eq. 13).

Uniform random initialisation inside the input bounds (plus, with
``warm_start = true``, the shifted previous plan as one particle), positions clipped to
the bounds, and no collision handling: the swarm minimises the tracking cost only
(h ≡ 0, DESIGN.md §5). The reported cost is the shared cost of Eq. 10 with the
collision penalty, re-evaluated on the returned inputs.
"""

from __future__ import annotations

import time

import numpy as np

from rhc_toolbox.options import PSOOptions
from rhc_toolbox.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import FloatArray, SolveResult, SolveStatus
from rhc_toolbox.solvers.swarm import run_swarm, uniform_particles


class PSOSolver:
    """Global-best PSO on the problem's compiled, batched tracking cost."""

    name = "pso"

    def __init__(self, problem: RHCProblem, options: PSOOptions | None = None) -> None:
        self.problem = problem
        self.options = options or PSOOptions()
        self._objective = problem.batch("tracking_cost", self.options.particles)

    def solve(
        self,
        params: ProblemParameters,
        warm_start: FloatArray | None = None,
        rng: np.random.Generator | None = None,
    ) -> SolveResult:
        """Run L_max generations of Eq. 13 and return the global best (see module doc)."""
        start = time.perf_counter()
        rng = rng if rng is not None else np.random.default_rng()
        problem = self.problem
        p = problem.pack(params)
        X = uniform_particles(self.options.particles, problem.lower, problem.upper, rng)
        if warm_start is not None and self.options.warm_start:
            X[0] = problem.clip(np.asarray(warm_start, dtype=float))
        outcome = run_swarm(
            lambda Z: self._objective(Z, p), X, problem.lower, problem.upper, self.options, rng
        )
        cost = problem.evaluate_cost(outcome.best, p)
        status = SolveStatus.SUCCESS if np.isfinite(cost) else SolveStatus.NUMERICAL_ERROR
        return SolveResult(
            inputs=problem.split(outcome.best),
            cost=cost,
            status=status,
            iterations=outcome.generations,
            evaluations=outcome.evaluations,
            wall_time_s=time.perf_counter() - start,
        )
