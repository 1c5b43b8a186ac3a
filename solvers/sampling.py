"""The frame of the sampling-based backends (MPPI, CEM; issue 23): sequences sampled
around a nominal plan and scored by the swarms' compiled objective, the best sequence
seen returned and reported by the one cost.

A subclass says how one iteration samples and how it moves its search distribution
(:meth:`SamplingBackend.iterate`); this frame owns the rest: the nominal start (the
terminal controller of Eq. 19 held over the horizon, or with ``warm_start`` the shifted
previous plan), the evaluations, the best-so-far history of the diagnostics and the
result. A solve evaluates ``particles × generations`` sampled sequences plus the nominal
before and after, the swarms' budget.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from rhc_toolbox.config.options import PSOOptions
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import FleetJob, FloatArray, SolveDiagnostics, SolveResult
from rhc_toolbox.solvers.swarm import Clock, Mode, SwarmBackend, SwarmFunctions, ranking


class SamplingOptions(Protocol):
    """What the frame reads of a sampling backend's (frozen) options."""

    @property
    def particles(self) -> int: ...
    @property
    def generations(self) -> int: ...
    @property
    def warm_start(self) -> bool: ...
    @property
    def compiled(self) -> bool: ...
    @property
    def objective(self) -> str: ...


class SamplingBackend(SwarmBackend):
    """Common frame of MPPI and CEM (see the module doc)."""

    name = "sampling"

    def __init__(self, problem: RHCProblem, options: SamplingOptions) -> None:
        core = PSOOptions(objective=options.objective)  # what ranking() reads
        functions = SwarmFunctions(Mode.PLAIN, ranking(problem, core, with_count=False))
        super().__init__(problem, options, functions)  # type: ignore[arg-type]
        self.sampling_options = options
        self._one = None if self.driver is not None else self.evaluator(functions.cost, 1)

    def costs(self, Z: FloatArray, p: FloatArray) -> FloatArray:
        """The search objective of sequences ``Z`` (n × n_z), non-finite as +∞: in the
        compiled driver for any n, on the virtual machine for n = 1 or ``particles``."""
        if self._one is not None and Z.shape[0] == 1:
            J = np.asarray(self._one(Z, p), dtype=np.float64).ravel()
        else:
            J = self.particle_costs(Z, p)[0]
        return np.where(np.isfinite(J), J, np.inf)

    def start(self, nominal: FloatArray) -> Any:
        """The search state at the nominal plan (the subclass's distribution)."""
        raise NotImplementedError

    def iterate(
        self, state: Any, p: FloatArray, rng: np.random.Generator
    ) -> tuple[Any, FloatArray, FloatArray]:
        """One iteration: (new state, the sampled sequences, their costs)."""
        raise NotImplementedError

    def mean(self, state: Any) -> FloatArray:
        """The state's nominal plan (evaluated once more at the end)."""
        raise NotImplementedError

    def solve(
        self,
        params: ProblemParameters,
        warm_start: FloatArray | None = None,
        rng: np.random.Generator | None = None,
        *,
        diagnostics: bool = False,
    ) -> SolveResult:
        """``generations`` iterations from the nominal plan; the best sequence seen.

        With ``diagnostics`` the history is the best objective after the nominal's
        evaluation and after each iteration (generations + 1 values).

        Raises
        ------
        ValueError
            If ``params`` has a field of the wrong shape or ``warm_start`` is not (n_z,).
        """
        start = time.perf_counter()
        rng = rng if rng is not None else np.random.default_rng()
        problem, o = self.problem, self.sampling_options
        p = problem.pack(params)
        warm = self._warm(warm_start)
        nominal = warm if warm is not None else problem.terminal_plan(params)
        best, best_cost = nominal.copy(), float(self.costs(nominal[None, :], p)[0])
        history = np.zeros(o.generations + 1) if diagnostics else None
        if history is not None:
            history[0] = best_cost
        state = self.start(nominal)
        for k in range(o.generations):
            state, samples, costs = self.iterate(state, p, rng)
            j = int(np.argmin(costs))
            if costs[j] < best_cost:
                best_cost, best = float(costs[j]), samples[j].copy()
            if history is not None:
                history[k + 1] = best_cost
        final = self.mean(state)
        final_cost = float(self.costs(final[None, :], p)[0])
        if final_cost < best_cost:
            best_cost, best = final_cost, final.copy()
            if history is not None:
                history[-1] = best_cost
        cost = problem.evaluate_cost(best, p)
        wall = time.perf_counter() - start
        found = None if history is None else SolveDiagnostics.of_plan(problem, best, p, history)
        result = self._result(problem.split(best), cost, wall, Clock(), found)
        return dataclasses.replace(result, evaluations=o.particles * o.generations + 2)

    def solve_fleet(self, jobs: Sequence[FleetJob]) -> list[SolveResult]:
        """One :meth:`solve` per vehicle (the compiled fleet call is the swarms')."""
        return [
            self.solve(job.params, job.warm_start, job.rng, diagnostics=job.diagnostics)
            for job in jobs
        ]
