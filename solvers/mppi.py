"""MPPI: model predictive path integral control (Williams et al. 2017), on the one
problem (beyond the paper; issue 23).

Per solve, from a nominal input sequence U (the terminal controller of Eq. 19 held over
the horizon, or with ``warm_start`` the shifted previous plan), ``generations`` times:
sample ``particles`` Gaussian perturbations ε (standard deviation ``noise`` × each input's
range), clip U + ε to Eq. 12b–c, evaluate the search objective (the one cost, or its
tracking part) of every sample on the swarms' compiled lane code, weigh the samples by
w ∝ exp(−(J − J_min)/λ) with λ = ``temperature`` × the standard deviation of the
iteration's costs (scale-free), and move U to the weighted mean of the clipped samples.
The answer is the best sequence evaluated (the samples and the final nominal); it is
reported by the one cost like every backend's. The solve evaluates particles ×
generations + 2 sequences, the paper's swarm budget by default. The loop runs in Python
around one compiled evaluation per iteration, so a solve costs several times a swarm's
(the issue's ≤ 1.2× needs the loop in C, not done yet).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from rhc_toolbox.config.options import MPPIOptions, PSOOptions
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import FleetJob, FloatArray, SolveDiagnostics, SolveResult
from rhc_toolbox.solvers.swarm import Clock, Mode, SwarmBackend, SwarmFunctions, ranking


class MPPISolver(SwarmBackend):
    """MPPI on the swarms' compiled objective (see the module doc)."""

    name = "mppi"

    def __init__(self, problem: RHCProblem, options: MPPIOptions | None = None) -> None:
        opts = options or MPPIOptions()
        core = PSOOptions(objective=opts.objective)  # what ranking() reads
        functions = SwarmFunctions(Mode.PLAIN, ranking(problem, core, with_count=False))
        super().__init__(problem, opts, functions)  # type: ignore[arg-type]
        self.mppi_options = opts
        self._sigma = opts.noise * (problem.upper - problem.lower)
        self._one = None if self.driver is not None else self.evaluator(functions.cost, 1)

    def _costs(self, Z: FloatArray, p: FloatArray) -> FloatArray:
        """The search objective of sequences ``Z`` (n × n_z): in the compiled driver for
        any n, on the virtual machine for n = 1 or ``particles``."""
        if self._one is not None and Z.shape[0] == 1:
            return np.asarray(self._one(Z, p), dtype=np.float64).ravel()
        return self.particle_costs(Z, p)[0]

    def solve(
        self,
        params: ProblemParameters,
        warm_start: FloatArray | None = None,
        rng: np.random.Generator | None = None,
        *,
        diagnostics: bool = False,
    ) -> SolveResult:
        """``generations`` MPPI updates from the nominal sequence; the best sequence seen.

        With ``diagnostics`` the history is the best objective after the nominal's
        evaluation and after each iteration (generations + 1 values).

        Raises
        ------
        ValueError
            If ``params`` has a field of the wrong shape or ``warm_start`` is not (n_z,).
        """
        start = time.perf_counter()
        rng = rng if rng is not None else np.random.default_rng()
        problem, o = self.problem, self.mppi_options
        p = problem.pack(params)
        warm = self._warm(warm_start)
        nominal = warm if warm is not None else problem.terminal_plan(params)
        lower, upper = problem.lower, problem.upper
        best_cost = float(self._costs(nominal[None, :], p)[0])
        best = nominal.copy()
        history = np.zeros(o.generations + 1) if diagnostics else None
        if history is not None:
            history[0] = best_cost
        for k in range(o.generations):
            samples = np.clip(
                nominal + self._sigma * rng.standard_normal((o.particles, problem.n_z)),
                lower,
                upper,
            )
            costs = self._costs(samples, p)
            costs = np.where(np.isfinite(costs), costs, np.inf)
            j = int(np.argmin(costs))
            if costs[j] < best_cost:
                best_cost, best = float(costs[j]), samples[j].copy()
            finite = np.isfinite(costs)
            if finite.any():
                spread = float(np.std(costs[finite]))
                lam = o.temperature * spread if spread > 0 else 1.0
                weights = np.where(finite, np.exp(-(costs - costs[j]) / lam), 0.0)
                nominal = np.clip(weights @ samples / weights.sum(), lower, upper)
            if history is not None:
                history[k + 1] = best_cost
        final = float(self._costs(nominal[None, :], p)[0])
        if final < best_cost:
            best_cost, best = final, nominal
            if history is not None:
                history[-1] = best_cost
        cost = problem.evaluate_cost(best, p)
        wall = time.perf_counter() - start
        found = None if history is None else SolveDiagnostics.of_plan(problem, best, p, history)
        result = self._result(problem.split(best), cost, wall, Clock(), found)
        evaluations = o.particles * o.generations + 2
        return SolveResult(
            inputs=result.inputs,
            cost=result.cost,
            status=result.status,
            iterations=o.generations,
            evaluations=evaluations,
            wall_time_s=result.wall_time_s,
            components_ms=result.components_ms,
            diagnostics=result.diagnostics,
        )

    def solve_fleet(self, jobs: Sequence[FleetJob]) -> list[SolveResult]:
        """One :meth:`solve` per vehicle (the compiled fleet call is the swarms')."""
        return [
            self.solve(job.params, job.warm_start, job.rng, diagnostics=job.diagnostics)
            for job in jobs
        ]
