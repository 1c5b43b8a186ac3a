"""The frame of the sampling-based backends (MPPI, CEM; issue 23): sequences sampled
around a nominal plan and scored by the swarms' compiled objective, the best sequence
seen returned and reported by the one cost.

A subclass says how one iteration moves its search distribution given the iteration's
unit normals (:meth:`SamplingBackend.iterate`); this frame owns the rest: the nominal
start (the terminal controller of Eq. 19 held over the horizon, or with ``warm_start``
the shifted previous plan), the evaluations, the best-so-far history of the diagnostics
and the result. A solve evaluates ``particles × generations`` sampled sequences plus the
nominal before and after, the swarms' budget.

With ``compiled`` (and a working compiler) the whole loop runs in C
(``sampling_driver.c``, appended to the swarm driver whose lane-code objective it
calls), seeded from the caller's generator like the swarms' loop; otherwise the same
loop runs here in numpy on the CasADi virtual machine. Given the same unit normals both
loops give the same plan (:meth:`SamplingBackend.search` and
:meth:`SamplingBackend.compiled_search`, up to the order of floating-point sums).
"""

from __future__ import annotations

import ctypes
import functools
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from rhc_toolbox.config.options import PSOOptions
from rhc_toolbox.control.cbuffers import c_pointer, check_status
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


Search = tuple[FloatArray, float, FloatArray | None]
"""(best plan, its search objective, the history or None)."""


class SamplingBackend(SwarmBackend):
    """Common frame of MPPI and CEM (see the module doc)."""

    name = "sampling"
    DRIVERS = ("swarm_driver.c", "sampling_driver.c")
    METHOD = -1
    """The method's code in ``rhc_sample_run`` (0: MPPI, 1: CEM)."""

    def __init__(self, problem: RHCProblem, options: SamplingOptions) -> None:
        core = PSOOptions(objective=options.objective)  # what ranking() reads
        functions = SwarmFunctions(Mode.PLAIN, ranking(problem, core, with_count=False))
        super().__init__(problem, options, functions)  # type: ignore[arg-type]
        self.sampling_options = options
        self._one = None if self.driver is not None else self.evaluator(functions.cost, 1)
        self._sample_run: Any = None
        if self.library is not None:
            run = self.library.cdll.rhc_sample_run
            ptr, c_int, c_double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
            run.argtypes = [c_int, c_int, c_int, c_int, c_int, ptr, ptr, ptr, ptr]
            run.argtypes += [ctypes.c_ulonglong, ptr, ctypes.c_longlong, ptr, c_double, c_int]
            run.argtypes += [c_double, c_int, ptr, ptr, ptr, ctypes.c_longlong]
            run.restype = c_int
            self._sample_run = run

    def compiled_normals(self, seed: int, count: int) -> FloatArray:
        """``count`` unit normals as the compiled loop draws them from ``seed``.

        Raises
        ------
        RuntimeError
            Without a compiled library.
        """
        if self.library is None:
            raise RuntimeError(
                f"{self.name}: no compiled library (compiled = false or no compiler)"
            )
        run = self.library.cdll.rhc_sample_normals
        run.argtypes = [ctypes.c_ulonglong, ctypes.c_longlong, ctypes.c_void_p]
        run.restype = ctypes.c_int
        out = np.zeros(max(count, 0))
        check_status("rhc_sample_normals", run(seed, count, out.ctypes.data))
        return out

    # -- what a method says ------------------------------------------------------------
    def sigma0(self) -> FloatArray:
        """The noise's standard deviation per input at the start (d,)."""
        raise NotImplementedError

    def c_parameters(self) -> tuple[float, int, float, int]:
        """(temperature, elites, smoothing, kept elites) as ``rhc_sample_run`` reads them."""
        raise NotImplementedError

    def unit_noise(self, rng: np.random.Generator) -> FloatArray:
        """One iteration's unit normals (particles × n_z)."""
        return rng.standard_normal((self.sampling_options.particles, self.problem.n_z))

    def drawn_in_c(self) -> bool:
        """Whether the compiled loop draws its normals itself (else they are drawn here)."""
        return True

    def start(self, nominal: FloatArray) -> Any:
        """The search state at the nominal plan (the subclass's distribution)."""
        raise NotImplementedError

    def iterate(
        self, state: Any, p: FloatArray, noise: FloatArray
    ) -> tuple[Any, FloatArray, FloatArray]:
        """One iteration from unit normals ``noise``: (new state, samples, their costs)."""
        raise NotImplementedError

    def mean(self, state: Any) -> FloatArray:
        """The state's nominal plan (evaluated once more at the end)."""
        raise NotImplementedError

    # -- the loops -----------------------------------------------------------------------
    def costs(self, Z: FloatArray, p: FloatArray) -> FloatArray:
        """The search objective of sequences ``Z`` (n × n_z), non-finite as +∞: in the
        compiled driver for any n, on the virtual machine for n = 1 or ``particles``."""
        if self._one is not None and Z.shape[0] == 1:
            J = np.asarray(self._one(Z, p), dtype=np.float64).ravel()
        else:
            J = self.particle_costs(Z, p)[0]
        return np.where(np.isfinite(J), J, np.inf)

    def search(
        self,
        nominal: FloatArray,
        p: FloatArray,
        draw: Callable[[], FloatArray],
        diagnostics: bool = False,
    ) -> Search:
        """The loop in numpy: ``generations`` iterations from ``nominal``, each from the
        unit normals ``draw()`` returns."""
        o = self.sampling_options
        best, best_cost = nominal.copy(), float(self.costs(nominal[None, :], p)[0])
        history = np.zeros(o.generations + 1) if diagnostics else None
        if history is not None:
            history[0] = best_cost
        state = self.start(nominal)
        for k in range(o.generations):
            state, samples, costs = self.iterate(state, p, draw())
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
        return best, best_cost, history

    def compiled_search(
        self,
        nominal: FloatArray,
        p: FloatArray,
        seed: int,
        noise: FloatArray | None = None,
        diagnostics: bool = False,
    ) -> Search:
        """The loop in C (``rhc_sample_run``): from the normals ``noise`` (generations ×
        particles × n_z) or, without them, from its own stream seeded with ``seed``.

        Raises
        ------
        ValueError
            If an array is not C-contiguous float64 of its exact shape.
        RuntimeError
            Without a compiled library.
        """
        if self._sample_run is None:
            raise RuntimeError(
                f"{self.name}: no compiled library (compiled = false or no compiler)"
            )
        problem, o = self.problem, self.sampling_options
        where, d, n, L = f"{self.name}.compiled_search", problem.n_z, o.particles, o.generations
        nominal = np.ascontiguousarray(nominal, dtype=np.float64)
        c_pointer(where, "p", p, (problem.n_p,))
        c_pointer(where, "nominal", nominal, (d,))
        if noise is not None:
            c_pointer(where, "noise", noise, (L, n, d))
        return self._c_search(nominal, p, seed, noise, diagnostics)

    def _c_search(
        self,
        nominal: FloatArray,
        p: FloatArray,
        seed: int,
        noise: FloatArray | None,
        diagnostics: bool,
    ) -> Search:
        """:meth:`compiled_search` on arrays already known to be C-contiguous float64 of
        their shapes (the solve's own, or checked there)."""
        problem, o = self.problem, self.sampling_options
        L = o.generations
        best, best_cost = np.zeros(problem.n_z), np.zeros(1)
        history = np.zeros(L + 1) if diagnostics else None
        temperature, elites, smoothing, keep = self._c_parameters
        lower, upper, sigma0 = self._c_constants
        status = self._sample_run(
            self.METHOD, o.particles, problem.n_z, problem.n_p, L,
            lower.ctypes.data, upper.ctypes.data, sigma0.ctypes.data, p.ctypes.data, seed,
            None if noise is None else noise.ctypes.data, 0 if noise is None else noise.size,
            nominal.ctypes.data, temperature, elites, smoothing, keep, best.ctypes.data,
            best_cost.ctypes.data, None if history is None else history.ctypes.data,
            0 if history is None else L + 1,
        )  # fmt: skip
        check_status("rhc_sample_run", status)
        return best, float(best_cost[0]), history

    @functools.cached_property
    def _c_parameters(self) -> tuple[float, int, float, int]:
        """:meth:`c_parameters`, once."""
        return self.c_parameters()

    @functools.cached_property
    def _c_constants(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The bounds and σ₀, C-contiguous float64 (d,), held for every call."""
        problem, where = self.problem, f"{self.name}.compiled_search"
        lower, upper, sigma0 = (
            np.ascontiguousarray(a, dtype=np.float64)
            for a in (problem.lower, problem.upper, self.sigma0())
        )
        for name, a in (("lower", lower), ("upper", upper), ("sigma0", sigma0)):
            c_pointer(where, name, a, (problem.n_z,))
        return lower, upper, sigma0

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
        if self._sample_run is not None:
            seed = int(rng.integers(2**63))
            noise = None
            if not self.drawn_in_c():
                noise = np.stack([self.unit_noise(rng) for _ in range(o.generations)])
            best, _, history = self._c_search(nominal, p, seed, noise, diagnostics)
        else:
            best, _, history = self.search(nominal, p, lambda: self.unit_noise(rng), diagnostics)
        cost = problem.evaluate_cost(best, p)
        wall = time.perf_counter() - start
        found = None if history is None else SolveDiagnostics.of_plan(problem, best, p, history)
        evaluations = o.particles * o.generations + 2
        return self._result(problem.split(best), cost, wall, Clock(), found, evaluations)

    def solve_fleet(self, jobs: Sequence[FleetJob]) -> list[SolveResult]:
        """One :meth:`solve` per vehicle (the compiled fleet call is the swarms')."""
        return [
            self.solve(job.params, job.warm_start, job.rng, diagnostics=job.diagnostics)
            for job in jobs
        ]
