"""The solver protocol, its frozen result and the status enum (DESIGN.md §5)."""

from __future__ import annotations

import enum
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from rhc_toolbox.control.problem import ProblemParameters, RHCProblem

FloatArray = npt.NDArray[np.float64]


class SolveStatus(enum.Enum):
    """Outcome of one solve; only :attr:`ok` statuses are applied by the controller."""

    SUCCESS = "success"
    ACCEPTABLE = "acceptable"
    MAX_ITERATIONS = "max_iterations"
    TIME_LIMIT = "time_limit"
    INFEASIBLE = "infeasible"
    NUMERICAL_ERROR = "numerical_error"
    FAILED = "failed"

    @property
    def ok(self) -> bool:
        """True when the returned plan may be applied."""
        return self in (SolveStatus.SUCCESS, SolveStatus.ACCEPTABLE)


@dataclass(frozen=True)
class SolveResult:
    """What every backend returns.

    Attributes
    ----------
    inputs
        Best input sequence, shape (M, 2), columns [u, ω], within the bounds.
    cost
        The shared CasADi cost of Eq. 10 (collision penalty included), re-evaluated on
        ``inputs`` — never the backend's internal objective.
    status
        :class:`SolveStatus`.
    iterations
        Generations (PSO family) or iterations (gradient methods).
    evaluations
        Cost evaluations (particles × evaluations for the PSO family).
    wall_time_s
        Wall time of the solve.
    components_ms
        Optional per-component wall times (ms), e.g. initialisation, repair.
    """

    inputs: FloatArray
    cost: float
    status: SolveStatus
    iterations: int
    evaluations: int
    wall_time_s: float
    components_ms: Mapping[str, float] = field(default_factory=lambda: types.MappingProxyType({}))

    @property
    def z(self) -> FloatArray:
        """The decision vector of Eq. 17."""
        return RHCProblem.join(self.inputs)


class Solver(Protocol):
    """One RHC backend bound to one :class:`RHCProblem`, built once and reused."""

    name: str
    problem: RHCProblem

    def solve(
        self,
        params: ProblemParameters,
        warm_start: FloatArray | None = None,
        rng: np.random.Generator | None = None,
    ) -> SolveResult:
        """Solve one vehicle's RHC problem at one step.

        Parameters
        ----------
        params
            The problem data at this step.
        warm_start
            Optional decision vector (2M,), typically the shifted previous plan.
        rng
            Random generator for stochastic backends (deterministic given its state).
        """
        ...


@dataclass(frozen=True)
class FleetJob:
    """One vehicle's solve in a fleet-batched step: its problem data, warm start and
    random generator (the arguments of :meth:`Solver.solve`)."""

    params: ProblemParameters
    warm_start: FloatArray | None
    rng: np.random.Generator
    p: FloatArray | None = None
    """``params`` packed (:meth:`RHCProblem.pack`), when the caller has it already."""


def solve_fleet(solver: Solver, jobs: Sequence[FleetJob]) -> list[SolveResult]:
    """Solve every vehicle's problem of one step (Alg. 1: they are independent).

    A backend with a ``solve_fleet(jobs)`` method (the compiled swarms: one C call for
    the whole fleet) does them at once; any other backend one :meth:`Solver.solve` per
    job. Either way job ``v``'s result is what ``solver.solve`` gives for it.
    """
    batched = getattr(solver, "solve_fleet", None)
    if callable(batched):
        results: list[SolveResult] = batched(jobs)
        return results
    return [solver.solve(job.params, job.warm_start, job.rng) for job in jobs]
