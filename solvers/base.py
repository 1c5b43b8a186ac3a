"""The solver protocol, its frozen result and the status enum (DESIGN.md §5)."""

from __future__ import annotations

import enum
import math
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from rhc_toolbox.control.problem import ProblemParameters, RHCProblem

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

DEPTH_EDGES = (0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8)
"""Edges (m) of the intrusion-depth bins of :class:`RepairStats`: [0, 0.01), [0.01, 0.02),
…, [0.4, 0.8), [0.8, ∞)."""
DEPTH_BINS = len(DEPTH_EDGES) + 1
STEP_BINS = 8
"""Bins of the first close step m of :class:`RepairStats`: m = 1, 2, …, 7 and m ≥ 8."""
REPAIR_STATS = 2 + 2 * DEPTH_BINS + 2 * STEP_BINS + 3
"""Length of a solve's repair statistics in the compiled driver's diagnostics buffer
(after the convergence history; ``swarm_driver.c``'s ``rhc_tally`` has the layout)."""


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
class InitialSwarm:
    """Statistics of a swarm's initial particles (before any repair or evaluation; the
    warm start, when given, is particle 0).

    Attributes
    ----------
    terminal_position_std
        Spread of the particles' predicted terminal positions p^M (m): the square root
        of the summed variances of x and y over the particles.
    u0_std, omega0_std
        Standard deviations over the particles of the first inputs u^0 and ω^0.
    close_share
        Share of the particles with a close step (a predicted step m = 1..M closer than
        d_safe to another vehicle's broadcast).
    """

    terminal_position_std: float
    u0_std: float
    omega0_std: float
    close_share: float


@dataclass(frozen=True)
class RepairStats:
    """What the collision repair of Alg. 3 / Eq. 28 did in one solve (SMC-PSO's; the
    backends without it report ``None``), over every evaluation of every generation.

    A repair is *attempted* for each evaluated particle with a close step (a predicted
    step m = 1..M closer than d_safe to another vehicle's broadcast) and *applied* when
    the repaired particle has no close step left (a repair that leaves one, e.g. because
    a refitted input would break Eq. 12b–c, is attempted but not applied).

    Attributes
    ----------
    attempted, applied
        Totals over the solve.
    attempted_by_depth, applied_by_depth
        The same by the particle's intrusion depth before the repair, max over m, i of
        d_safe − |p^m − o_i^m| (m), in the bins of :data:`DEPTH_EDGES`, (DEPTH_BINS,).
    attempted_by_step, applied_by_step
        The same by the particle's first close step m (bins m = 1..7, ≥ 8), (STEP_BINS,).
    best_repaired
        Whether the returned best came out of a repair (its personal best was a repaired
        particle).
    best_du0, best_domega0
        Then the change of its first inputs u^0 (m/s) and ω^0 (rad/s) by that repair;
        NaN otherwise.
    """

    attempted: int
    applied: int
    attempted_by_depth: IntArray
    applied_by_depth: IntArray
    attempted_by_step: IntArray
    applied_by_step: IntArray
    best_repaired: bool
    best_du0: float
    best_domega0: float

    @classmethod
    def from_values(cls, values: npt.ArrayLike) -> RepairStats:
        """From the driver's :data:`REPAIR_STATS` values (the layout of ``rhc_tally``)."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (REPAIR_STATS,):
            raise ValueError(f"repair statistics: expected {REPAIR_STATS} values, got {v.shape}")
        b, s = DEPTH_BINS, STEP_BINS
        counts = v[: REPAIR_STATS - 3].astype(np.int64)
        return cls(
            attempted=int(counts[0]),
            applied=int(counts[1]),
            attempted_by_depth=counts[2 : 2 + b],
            applied_by_depth=counts[2 + b : 2 + 2 * b],
            attempted_by_step=counts[2 + 2 * b : 2 + 2 * b + s],
            applied_by_step=counts[2 + 2 * b + s : 2 + 2 * b + 2 * s],
            best_repaired=bool(v[-3]),
            best_du0=float(v[-2]),
            best_domega0=float(v[-1]),
        )


@dataclass(frozen=True)
class SolveDiagnostics:
    """What one solve did, beyond its result (DESIGN.md §5: uniform diagnostics).

    Recorded only when asked for (``solve(..., diagnostics=True)``); a result carries
    ``None`` otherwise, and asking never changes the solve (no random numbers, the same
    arithmetic).

    Attributes
    ----------
    history
        Convergence history: for the swarms the best-so-far swarm objective after the
        initial evaluation and after each generation (L + 1 values, non-increasing; the
        last is the best cost found); for IPOPT the objective it minimises (the smooth
        tracking cost, collisions being constraints) at iterations 0..n (n + 1 values).
    close_steps
        Number of predicted steps m = 1..M of the chosen plan closer than d_safe to some
        other vehicle's broadcast position (from ``problem.collision_margins``).
    slack
        Smallest predicted distance of the chosen plan to another vehicle's broadcast,
        minus d_safe (negative: inside d_safe); +inf without other vehicles.
    initial
        The swarms' :class:`InitialSwarm` (``None`` for IPOPT).
    repair
        SMC-PSO's :class:`RepairStats` (``None`` for backends without Alg. 3, or with
        ``repair = false``).
    """

    history: FloatArray
    close_steps: int
    slack: float
    initial: InitialSwarm | None = None
    repair: RepairStats | None = None

    @classmethod
    def of_plan(cls, problem: RHCProblem, z: FloatArray, p: FloatArray, history: FloatArray,
                initial: InitialSwarm | None = None,
                repair: RepairStats | None = None) -> SolveDiagnostics:  # fmt: skip
        """The diagnostics of plan ``z`` (2M,) at ``p`` with the convergence ``history``
        (and the ``initial`` swarm's statistics and the ``repair`` statistics)."""
        close_steps, slack = plan_clearance(problem, z, p)
        return cls(np.asarray(history, dtype=np.float64), close_steps, slack, initial, repair)


def plan_clearance(problem: RHCProblem, z: FloatArray, p: FloatArray) -> tuple[int, float]:
    """(close steps, slack) of plan ``z`` at ``p``: see :class:`SolveDiagnostics`.

    ``problem.collision_margins`` gives |p^m − o_i^m|² − d_safe² for m = 1..M and each
    other vehicle i (m-major); a step is close when any margin is negative.
    """
    settings = problem.settings
    n_o, M = settings.n_others, problem.horizon
    if n_o == 0:
        return 0, math.inf
    margins = np.asarray(problem.collision_margins(z, p), dtype=np.float64).reshape(M, n_o)
    close = int((margins < 0).any(axis=1).sum())
    d_safe = float(settings.d_safe)
    distance = math.sqrt(max(float(margins.min()) + d_safe**2, 0.0))
    return close, distance - d_safe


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
    diagnostics
        :class:`SolveDiagnostics` when the solve was asked for them, else ``None``.
    """

    inputs: FloatArray
    cost: float
    status: SolveStatus
    iterations: int
    evaluations: int
    wall_time_s: float
    components_ms: Mapping[str, float] = field(default_factory=lambda: types.MappingProxyType({}))
    diagnostics: SolveDiagnostics | None = None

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
        *,
        diagnostics: bool = False,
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
        diagnostics
            Record :class:`SolveDiagnostics` in the result (never changes the solve). A
            custom backend may leave this keyword out: it is only passed when true.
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
    diagnostics: bool = False
    """Whether the result should carry :class:`SolveDiagnostics`."""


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
    return [
        solver.solve(job.params, job.warm_start, job.rng, diagnostics=True)
        if job.diagnostics
        else solver.solve(job.params, job.warm_start, job.rng)
        for job in jobs
    ]
