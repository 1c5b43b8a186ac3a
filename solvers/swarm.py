"""The swarm core shared by the PSO-family backends: Eq. 13 with a linear inertia."""

from __future__ import annotations

import contextlib
import ctypes
import enum
import functools
import time
import types
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from importlib import resources

import casadi as ca
import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.options import PSOOptions
from rhc_toolbox.control.cbuffers import (
    c_array,
    c_pointer,
    check_status,
    status_defines,
)
from rhc_toolbox.control.codegen import CompiledLibrary, compile_library
from rhc_toolbox.control.problem import (
    BatchEvaluator,
    BufferedFunction,
    ProblemParameters,
    RHCProblem,
    map_particles,
)
from rhc_toolbox.control.simd import UnsupportedOperationError, lane_source
from rhc_toolbox.solvers.base import (
    DEPTH_BINS,
    DEPTH_EDGES,
    REPAIR_STATS,
    STEP_BINS,
    FleetJob,
    InitialSwarm,
    RepairStats,
    SolveDiagnostics,
    SolveResult,
    SolveStatus,
)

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


class RepairTally:
    """The repair statistics of one solve on the numpy path, kept as the compiled
    driver's ``rhc_tally`` keeps them (the same counts for the same swarm):
    :meth:`record` after each evaluation's repairs, :meth:`keep` where personal bests
    move, :meth:`best` for the returned one; :meth:`values` in the driver's layout."""

    def __init__(self, n: int) -> None:
        self.out = np.zeros(REPAIR_STATS)
        self.mark = np.zeros(n, dtype=bool)
        self.delta = np.zeros((n, 2))  # change of [u^0, ω^0] by the latest repair
        self.kept_mark = np.zeros(n, dtype=bool)
        self.kept_delta = np.zeros((n, 2))

    def record(
        self, repaired: npt.NDArray[np.bool_], delta: FloatArray, depth: FloatArray,
        step: FloatArray, applied: npt.NDArray[np.bool_],
    ) -> None:  # fmt: skip
        """One evaluation: ``repaired`` (n,) marks the particles sent to Alg. 3, with the
        change of their first inputs ``delta`` (r × 2), their ``depth`` and first close
        ``step`` before the repair and whether it ``applied`` (no close step left)."""
        self.mark[:] = repaired
        self.delta[repaired] = delta
        b, s = DEPTH_BINS, STEP_BINS
        depth_bin = np.searchsorted(np.array(DEPTH_EDGES), depth, side="right")
        step_bin = np.clip(step.astype(np.int64), 1, s) - 1
        for offset, bins, size in ((2, depth_bin, b), (2 + 2 * b, step_bin, s)):
            self.out[offset : offset + size] += np.bincount(bins, minlength=size)
            self.out[offset + size : offset + 2 * size] += np.bincount(
                bins[applied], minlength=size
            )
        self.out[0] += repaired.sum()
        self.out[1] += applied.sum()

    def clear(self) -> None:
        """An evaluation without repairs."""
        self.mark[:] = False

    def keep(self, better: npt.NDArray[np.bool_]) -> None:
        """The personal bests of ``better`` moved to their latest evaluation."""
        self.kept_mark[better] = self.mark[better]
        self.kept_delta[better] = self.delta[better]

    def best(self, g: int) -> None:
        """The returned best is particle ``g``'s personal best."""
        self.out[-3] = float(self.kept_mark[g])
        self.out[-2:] = self.kept_delta[g] if self.kept_mark[g] else np.nan

    def values(self) -> FloatArray:
        """The :data:`~rhc_toolbox.solvers.base.REPAIR_STATS` values."""
        return self.out.copy()


def _finite_or_inf(cost: FloatArray) -> FloatArray:
    """NaN costs count as +∞ (as in the compiled driver)."""
    return np.where(np.isnan(cost), np.inf, cost)


def run_swarm(
    objective: Objective,
    X: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    options: PSOOptions,
    rng: np.random.Generator,
    randoms: FloatArray | None = None,
    history: FloatArray | None = None,
    tally: RepairTally | None = None,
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
        :class:`~rhc_toolbox.config.options.PSOOptions`.
    rng
        Source of R1, R2 (``rng.random((2, n, d))`` once per generation).
    randoms
        Optional pre-drawn R1, R2 for all generations, shape (L, 2, n, d), instead of
        ``rng`` (used to check the compiled driver against this loop).
    history
        Optional output (L + 1,): the best cost after the initial evaluation and after
        each generation (only written).
    tally
        Optional :class:`RepairTally` that ``objective`` records its repairs in; told
        where the personal bests move and which is returned.
    """
    n, d = X.shape
    L = options.generations
    v_max = options.velocity_clamp * (upper - lower)
    V = np.zeros_like(X)
    cost = _finite_or_inf(objective(X))
    Y = X.copy()
    y_cost = cost.copy()
    g = int(np.argmin(y_cost))
    if tally is not None:
        tally.keep(np.ones(n, dtype=bool))
    if history is not None:
        history[0] = y_cost[g]
    for gen in range(L):
        w = options.w_start - (options.w_start - options.w_end) * gen / L
        r = rng.random((2, n, d)) if randoms is None else randoms[gen]
        V *= w
        V += options.c1 * r[0] * (Y - X)
        V += options.c2 * r[1] * (Y[g] - X)
        np.clip(V, -v_max, v_max, out=V)
        X += V
        outside = (lower > X) | (upper < X)
        np.clip(X, lower, upper, out=X)
        V[outside] *= -0.5
        cost = _finite_or_inf(objective(X))
        better = cost < y_cost
        Y[better] = X[better]
        y_cost[better] = cost[better]
        if tally is not None:
            tally.keep(better)
        g = int(np.argmin(y_cost))
        if history is not None:
            history[gen + 1] = y_cost[g]
    if tally is not None:
        tally.best(g)
    return SwarmOutcome(Y[g].copy(), float(y_cost[g]), L, (L + 1) * n)


def ranking(problem: RHCProblem, options: PSOOptions, *, with_count: bool) -> ca.Function:
    """The Function of ``(z, p)`` a swarm ranks particles by (``options.objective``):
    the shared cost of Eq. 10 or the tracking cost alone, with the number of colliding
    steps as a second output when ``with_count`` (the repairing modes' collision
    check)."""
    if options.objective == "tracking":
        return problem.tracking_and_count if with_count else problem.tracking_cost
    return problem.cost_and_count if with_count else problem.cost


class Mode(enum.IntEnum):
    """How a swarm evaluates its particles (the driver's RHC_MODE)."""

    PLAIN = 0  # J = cost(z)
    REPAIR_ALL = 1  # z ← repair(z); J = cost(z)
    REPAIR_COLLIDING = 2  # (J, n) = cost(z); if n > 0: z ← repair(z), J = cost(z)


class Repair(enum.IntEnum):
    """Whether a swarm repairs, and how the repaired particles rank (the driver's
    ``use_repair``): truthy exactly when it repairs."""

    OFF = 0
    RANKED = 1  # a repaired particle ranks by its cost (the paper)
    UNRANKED = 2  # a particle sent to Alg. 3 counts +inf in that generation's ranking


@dataclass(frozen=True)
class SwarmFunctions:
    """The (z, p) Functions one PSO-family backend evaluates per particle.

    In the repairing modes ``cost`` has a second output, the number of colliding
    predicted steps: the collision check, fused with the evaluation. ``initialise``,
    when given, is the per-candidate Function of the SMC initialisation
    (:func:`~rhc_toolbox.solvers.smc.penultimate_function`), compiled into the driver's
    Alg. 2 (``RHC_SMC``). ``extra`` lists further Functions with the particle counts they
    are evaluated at from Python (e.g. the reference SMC initialisation), compiled
    alongside.
    """

    mode: Mode
    cost: ca.Function
    repair: ca.Function | None = None
    extra: tuple[tuple[ca.Function, int], ...] = ()
    initialise: ca.Function | None = None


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


class CompiledSwarm:
    """ctypes front of ``rhc_swarm_run`` and ``rhc_swarm_objective`` (``swarm_driver.c``)
    in a compiled library for particles of ``d`` values and parameters of ``n_p``.

    Its methods pass arrays to C as they are: each must be a C-contiguous float64
    ``ndarray`` of exactly the expected shape (:func:`~rhc_toolbox.control.cbuffers.checked`),
    else a ValueError; the sizes go to C too, which refuses a mismatch with the compiled
    ones.
    """

    def __init__(self, library: CompiledLibrary, d: int, n_p: int) -> None:
        run = library.cdll.rhc_swarm_run
        ptr, c_int, c_double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        run.argtypes = [c_int, c_int, c_int, c_int, ptr, ptr, *[c_double] * 5, c_int, ptr, ptr]
        run.argtypes += [ctypes.c_ulonglong, ptr, ctypes.c_longlong, ptr, ptr, ptr, ptr]
        run.argtypes += [ctypes.c_longlong]
        run.restype = c_int
        self._run = run
        objective = library.cdll.rhc_swarm_objective
        objective.argtypes = [c_int, c_int, c_int, ptr, ptr, ptr, c_int]
        objective.restype = c_int
        self._objective = objective
        self.d, self.n_p = d, n_p
        self._best = np.zeros(d)
        self._best_cost = np.zeros(1)
        self._seconds = np.zeros(2)

    def run(
        self,
        X: FloatArray,
        p: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        options: PSOOptions,
        seed: int,
        use_repair: Repair,
        randoms: FloatArray | None = None,
        history: FloatArray | None = None,
    ) -> tuple[SwarmOutcome, FloatArray]:
        """Run the generation loop in C; returns the outcome and [check, repair] seconds.

        ``X`` (n × d) is modified in place; ``p`` (n_p,), ``lower`` and ``upper`` (d,),
        ``randoms`` None or (L, 2, n, d) as :func:`run_swarm` takes them; ``history``
        None or (L + 1 + REPAIR_STATS,), written with the best cost per generation and
        then the repair statistics (:meth:`RepairStats.from_values
        <rhc_toolbox.solvers.base.RepairStats.from_values>`).

        Raises
        ------
        ValueError
            If an array is not C-contiguous float64 of its exact shape.
        """
        where, d = "CompiledSwarm.run", self.d
        L = options.generations
        X_ptr = c_pointer(where, "X", X, (None, d), writable=True)
        n = X.shape[0]
        if randoms is None:
            r_ptr, r_size = None, 0
        else:
            r_ptr, r_size = c_pointer(where, "randoms", randoms, (L, 2, n, d)), randoms.size
        h_ptr = (
            None
            if history is None
            else c_pointer(where, "history", history, (L + 1 + REPAIR_STATS,), writable=True)
        )
        self._seconds[:] = 0.0
        status = self._run(
            n, d, self.n_p, L,
            c_pointer(where, "lower", lower, (d,)), c_pointer(where, "upper", upper, (d,)),
            options.c1, options.c2, options.w_start, options.w_end, options.velocity_clamp,
            int(use_repair), X_ptr, c_pointer(where, "p", p, (self.n_p,)), seed,
            r_ptr, r_size, self._best.ctypes.data, self._best_cost.ctypes.data,
            self._seconds.ctypes.data, h_ptr, 0 if history is None else L + 1 + REPAIR_STATS,
        )  # fmt: skip
        check_status("rhc_swarm_run", status)
        outcome = SwarmOutcome(self._best.copy(), float(self._best_cost[0]), L, (L + 1) * n)
        return outcome, self._seconds.copy()

    def objective(self, X: FloatArray, p: FloatArray, use_repair: Repair) -> FloatArray:
        """One evaluation of the compiled swarm objective of particles ``X`` (n × d, n ≥ 1),
        repaired in place, at ``p`` (n_p,).

        Raises
        ------
        ValueError
            If ``X`` or ``p`` is not C-contiguous float64 of its exact shape.
        """
        where = "CompiledSwarm.objective"
        X_ptr = c_pointer(where, "X", X, (None, self.d), writable=True)
        p_ptr = c_pointer(where, "p", p, (self.n_p,))
        J = np.zeros(X.shape[0])
        status = self._objective(
            X.shape[0], self.d, self.n_p, X_ptr, p_ptr, J.ctypes.data, int(use_repair)
        )
        check_status("rhc_swarm_objective", status)
        return J


class CompiledFleet:
    """ctypes front of ``rhc_fleet_run``: the solves of every vehicle of one step in one C
    call, each exactly as its own ``rhc_swarm_run`` / ``rhc_smc_pso_run``.

    Like :class:`CompiledSwarm`, it refuses (ValueError) any array that is not
    C-contiguous of its dtype and exact shape, and passes the sizes to C.
    """

    def __init__(self, library: CompiledLibrary, d: int, n_p: int) -> None:
        run = library.cdll.rhc_fleet_run
        ptr, c_int, c_double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        run.argtypes = [c_int, c_int, c_int, c_int, c_int, ptr, ptr, *[c_double] * 5, c_int]
        run.argtypes += [ptr, ptr, ptr, c_int, c_int, c_double, ptr, ptr, ptr, ptr, ptr, ptr]
        run.argtypes += [ptr, ctypes.c_longlong]
        run.restype = c_int
        self._run = run
        self.d, self.n_p = d, n_p

    def run(
        self,
        X: FloatArray,
        P: FloatArray,
        seeds: npt.NDArray[np.uint64],
        lower: FloatArray,
        upper: FloatArray,
        options: PSOOptions,
        use_repair: Repair,
        smc: tuple[int, int, float] = (0, 0, 0.0),
        warms: FloatArray | None = None,
        has_warm: npt.NDArray[np.int32] | None = None,
        history: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Solve k vehicles: particles ``X`` (k × n × d, float64; with SMC the swarm
        buffers), parameters ``P`` (k × n_p), one seed each (``seeds``: k, uint64);
        ``smc`` = (candidates, rounds, jitter) and ``warms`` (k × d, float64) with
        ``has_warm`` (k, int32) for smc-pso; ``history`` None or
        (k × (L + 1 + REPAIR_STATS), float64), written with each vehicle's best cost per
        generation and its repair statistics.

        Returns (best (k × d), best costs (k,), [check, repair, initialisation] seconds
        (k × 3), wall seconds (k,)).

        Raises
        ------
        ValueError
            If an array is not C-contiguous of its dtype and exact shape.
        """
        where, d = "CompiledFleet.run", self.d
        X_ptr = c_pointer(where, "X", X, (None, None, d), writable=True)
        k, n, _ = X.shape
        best, best_cost = np.zeros((k, d)), np.zeros(k)
        seconds, wall = np.zeros((k, 3)), np.zeros(k)
        warms = np.zeros((k, d)) if warms is None else warms
        has_warm = np.zeros(k, dtype=np.int32) if has_warm is None else has_warm
        C, R, jitter = smc
        L = options.generations
        h_ptr = (
            None
            if history is None
            else c_pointer(where, "history", history, (k, L + 1 + REPAIR_STATS), writable=True)
        )
        status = self._run(
            k, self.n_p, n, d, options.generations,
            c_pointer(where, "lower", lower, (d,)), c_pointer(where, "upper", upper, (d,)),
            options.c1, options.c2, options.w_start, options.w_end, options.velocity_clamp,
            int(use_repair), X_ptr, c_pointer(where, "P", P, (k, self.n_p)),
            c_pointer(where, "seeds", seeds, (k,), np.uint64), C, R, jitter,
            c_pointer(where, "warms", warms, (k, d)),
            c_pointer(where, "has_warm", has_warm, (k,), np.int32),
            best.ctypes.data, best_cost.ctypes.data, seconds.ctypes.data, wall.ctypes.data,
            h_ptr, 0 if history is None else k * (L + 1 + REPAIR_STATS),
        )  # fmt: skip
        check_status("rhc_fleet_run", status)
        return best, best_cost, seconds, wall


def _lane_code(functions: SwarmFunctions) -> str:
    """The lane forms (:mod:`rhc_toolbox.control.simd`) of the swarm cost and, for smc-pso, of
    the Alg. 2 candidate function, with the driver's defines; "" for a function with an
    operation that has no lane form (the driver then calls the scalar one)."""
    parts: list[str] = []
    wanted = [(functions.cost, "RHC_LANE_COST")]
    if functions.initialise is not None:
        wanted.append((functions.initialise, "RHC_SMC_LANES"))
    for function, macro in wanted:
        name = f"{function.name()}_lanes"
        try:
            parts.append(lane_source(function, name, header=not parts))
        except UnsupportedOperationError:
            continue
        parts.append(f"#define {macro} {name}")
    return "\n".join(parts)


def function_sizes(function: ca.Function, prefix: str) -> list[str]:
    """``#define`` lines of ``function``'s numbers of inputs and outputs and their
    nonzeros (``prefix_N_IN``, ``prefix_IN0``, …, ``prefix_N_OUT``, ``prefix_OUT0``, …),
    for the C's static assertions on the sizes it relies on."""
    lines = [
        f"#define {prefix}_N_IN {function.n_in()}",
        f"#define {prefix}_N_OUT {function.n_out()}",
    ]
    lines += [f"#define {prefix}_IN{i} {function.nnz_in(i)}" for i in range(function.n_in())]
    lines += [f"#define {prefix}_OUT{i} {function.nnz_out(i)}" for i in range(function.n_out())]
    lines += [f"#define {prefix}_IN{i} 0" for i in range(function.n_in(), 2)]
    lines += [f"#define {prefix}_OUT{i} 0" for i in range(function.n_out(), 2)]
    return lines


def _driver_source(functions: SwarmFunctions, drivers: Sequence[str] = ("swarm_driver.c",)) -> str:
    """The C appended to the generated functions: their sizes and names as defines, then
    the ``drivers`` (C files shipped in :mod:`rhc_toolbox.solvers`), in order."""
    cost = functions.cost
    defines = [
        status_defines(),
        f"#define RHC_MODE {int(functions.mode)}",
        f"#define RHC_COST {cost.name()}",
        f"#define RHC_D {cost.nnz_in(0)}",
        f"#define RHC_NP {cost.nnz_in(1)}",
        f"#define RHC_STATS {REPAIR_STATS}",
        f"#define RHC_DEPTH_BINS {DEPTH_BINS}",
        f"#define RHC_STEP_BINS {STEP_BINS}",
        f"#define RHC_DEPTH_EDGES {', '.join(repr(e) for e in DEPTH_EDGES)}",
        *function_sizes(cost, "RHC_COST_SIZES"),
        _lane_code(functions),
    ]
    if functions.repair is not None:
        defines.append(f"#define RHC_REPAIR {functions.repair.name()}")
        defines += function_sizes(functions.repair, "RHC_REPAIR_SIZES")
    if functions.initialise is not None:
        defines.append(f"#define RHC_SMC {functions.initialise.name()}")
        defines.append(f"#define RHC_SMC_OUT {functions.initialise.nnz_out(0)}")
        defines += function_sizes(functions.initialise, "RHC_SMC_SIZES")
    root = resources.files("rhc_toolbox.solvers")
    return "\n".join([*defines, *(root.joinpath(name).read_text("utf-8") for name in drivers)])


class SwarmBackend:
    """Common frame of the PSO-family backends: evaluation, timing, warm start, result.

    Subclasses pass their :class:`SwarmFunctions` and may override
    :meth:`initial_particles`. With ``options.compiled`` and a working C compiler, the
    functions and the generation loop (``swarm_driver.c``) are compiled into one cached
    library and a solve is one C call after initialisation; otherwise the same loop
    runs in numpy on the CasADi virtual machine. Component wall times recorded in the
    ``clock`` end up in :attr:`SolveResult.components_ms`, with ``optimisation`` the
    remainder of the solve.
    """

    name = "swarm"
    use_repair: Repair = Repair.RANKED
    DRIVERS: tuple[str, ...] = ("swarm_driver.c",)
    """The C loops compiled with the backend's functions (:func:`_driver_source`)."""

    def __init__(self, problem: RHCProblem, options: PSOOptions, functions: SwarmFunctions) -> None:
        self.problem = problem
        self.options = options
        self.functions = functions
        n = options.particles
        own = [f for f in (functions.cost, functions.repair, functions.initialise) if f is not None]
        batches = list(
            {
                (f.name(), k): (f, k) for f, k in [(f, n) for f in own] + list(functions.extra)
            }.values()
        )
        self.library = (
            compile_library(
                [*own, *(map_particles(f, k) for f, k in batches)],
                f"rhc_{self.name.replace('-', '_')}",
                _driver_source(functions, self.DRIVERS),
                what=f"the {self.name} solver (horizon {problem.horizon}, "
                f"{problem.settings.n_others} other vehicles, {n} particles)",
            )
            if options.compiled
            else None
        )
        sizes = (problem.n_z, problem.n_p)
        self.driver = CompiledSwarm(self.library, *sizes) if self.library else None
        self.fleet = CompiledFleet(self.library, *sizes) if self.library else None
        self._fleet_costs: dict[int, BufferedFunction] = {}
        self._initial_X = np.zeros((n, problem.n_z))  # the last diagnosed initial swarm
        self._cost = self.evaluator(functions.cost, n)
        self._repair = self.evaluator(functions.repair, n) if functions.repair else None

    @property
    def compiled(self) -> bool:
        """True when solves run in generated, compiled C."""
        return self.driver is not None

    def evaluator(self, function: ca.Function, n: int) -> BatchEvaluator:
        """Batch evaluator of ``function`` over ``n`` particles: compiled if available."""
        if self.library is not None:
            return BatchEvaluator(self.library.function(f"{function.name()}_x{n}"), n)
        return self.problem.batch(function, n)

    def initial_particles(
        self, params: ProblemParameters, p: FloatArray, rng: np.random.Generator, clock: Clock
    ) -> FloatArray:
        """Uniform random particles inside the input bounds."""
        return uniform_particles(
            self.options.particles, self.problem.lower, self.problem.upper, rng
        )

    def run_compiled(
        self,
        params: ProblemParameters,
        p: FloatArray,
        warm: FloatArray | None,
        rng: np.random.Generator,
        clock: Clock,
        history: FloatArray | None = None,
    ) -> tuple[SwarmOutcome, FloatArray]:
        """One solve in the compiled driver: (outcome, [check, repair, …] seconds).

        Initial particles from :meth:`initial_particles` (``warm``, if given, as
        particle 0), then the generation loop seeded from ``rng``; ``history``
        (L + 1 + REPAIR_STATS,), if given, receives the best cost per generation and the
        repair statistics.
        """
        assert self.driver is not None
        problem = self.problem
        X, seed = self.compiled_start(params, p, warm, rng, clock)
        assert X is not None
        if history is not None:
            self._initial_X = X.copy()
        return self.driver.run(
            X, p, problem.lower, problem.upper, self.options, seed, self.use_repair,
            history=history,
        )  # fmt: skip

    def compiled_start(
        self,
        params: ProblemParameters,
        p: FloatArray,
        warm: FloatArray | None,
        rng: np.random.Generator,
        clock: Clock,
    ) -> tuple[FloatArray | None, int]:
        """What a compiled solve draws from ``rng`` before the C call, in order: the
        initial particles (``warm``, if given, as particle 0) and the driver's seed."""
        X = self.initial_particles(params, p, rng, clock)
        if warm is not None:
            X[0] = warm
        return X, int(rng.integers(2**63))

    @functools.cached_property
    def _initial_function(self) -> BufferedFunction:
        """Per particle, mapped over the swarm: [x^M, y^M, the collision margins]."""
        problem, n = self.problem, self.options.particles
        z, p, M = problem.symbols.z, problem.symbols.p, problem.horizon
        eta = problem.rollout(z, p)
        out = ca.vertcat(eta[0, M], eta[1, M], problem.collision_margins(z, p))
        return BufferedFunction(ca.Function("initial_swarm", [z, p], [out]).map(n))

    def initial_swarm(self, X: FloatArray, p: FloatArray) -> InitialSwarm:
        """Statistics of initial particles ``X`` (n × n_z, n = ``options.particles``) at
        ``p`` (:class:`~rhc_toolbox.solvers.base.InitialSwarm`)."""
        problem, n = self.problem, X.shape[0]
        M, n_o = problem.horizon, problem.settings.n_others
        out = np.asarray(self._initial_function(X.T, np.repeat(p[:, None], n, axis=1))[0])
        terminal, margins = out[:2], out[2:].T.reshape(n, M, n_o)
        close = np.any(margins < 0, axis=(1, 2)) if n_o else np.zeros(n, dtype=bool)
        return InitialSwarm(
            terminal_position_std=float(np.sqrt(terminal.var(axis=1).sum())),
            u0_std=float(X[:, 0].std()),
            omega0_std=float(X[:, M].std()),
            close_share=float(close.mean()),
        )

    def fleet_initial_particles(
        self, X: FloatArray, p: FloatArray, seed: int, warm: FloatArray | None
    ) -> FloatArray:
        """A fleet solve's initial particles, for its diagnostics: ``X`` as given to C
        (smc-pso overrides it: its particles are drawn in C)."""
        return X.copy()

    def _warm(self, warm_start: npt.ArrayLike | None) -> FloatArray | None:
        """The warm start in force: clipped, or None when ``warm_start`` is off.

        Raises
        ------
        ValueError
            If ``warm_start`` is given but not of shape (n_z,) (or not of real numbers).
        """
        if warm_start is None:
            return None
        warm = c_array(
            f"{type(self).__name__}.solve", "warm_start", warm_start, (self.problem.n_z,)
        )
        if not self.options.warm_start:
            return None
        return self.problem.clip(warm)

    def _fleet_run(
        self, X: FloatArray, P: FloatArray, seeds: npt.NDArray[np.uint64], warms: FloatArray,
        has_warm: npt.NDArray[np.int32], history: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:  # fmt: skip
        """The C fleet call for this backend's driver (smc-pso overrides it); ``history``
        (k × (L + 1)), if given, receives each vehicle's best cost per generation."""
        assert self.fleet is not None
        problem = self.problem
        return self.fleet.run(
            X, P, seeds, problem.lower, problem.upper, self.options, self.use_repair,
            history=history,
        )  # fmt: skip

    def _add_driver_times(self, clock: Clock, seconds: FloatArray) -> None:
        """Add the driver's [check, repair(, initialisation)] seconds to ``clock``."""
        if self.functions.mode is Mode.REPAIR_COLLIDING:
            clock["collision_check"] = clock.get("collision_check", 0.0) + seconds[0]
        if self.functions.mode is not Mode.PLAIN and self.use_repair:
            clock["repair"] = clock.get("repair", 0.0) + seconds[1]
        if self.functions.initialise is not None and len(seconds) > 2:
            clock["initialisation"] = clock.get("initialisation", 0.0) + seconds[2]

    def solve_fleet(self, jobs: Sequence[FleetJob]) -> list[SolveResult]:
        """Every vehicle's solve of one step in one compiled call (Alg. 1: the vehicles
        are independent). Job v's result equals ``solve(*job)``: the same draws from its
        generator in the same order, the same C, and its cost re-evaluated on its inputs
        by the shared CasADi cost (one mapped call for the fleet). Each result's
        ``wall_time_s`` is its own C time plus an equal share of the batch's Python
        work, so the wall times add up to the whole call. Jobs asking for diagnostics
        get :class:`~rhc_toolbox.solvers.base.SolveDiagnostics` (the C call then fills
        a history buffer for the fleet; nothing else changes).

        Raises
        ------
        ValueError
            If a job's ``p`` is not of shape (n_p,) or a warm start not of shape (n_z,)
            (either is converted to float64 where that is safe, as by
            :meth:`particle_costs`).
        """
        if self.fleet is None or not jobs:
            return [
                self.solve(job.params, job.warm_start, job.rng, diagnostics=job.diagnostics)
                for job in jobs
            ]
        start = time.perf_counter()
        problem, k, d = self.problem, len(jobs), self.problem.n_z
        where = f"{type(self).__name__}.solve_fleet"
        P = np.stack(
            [
                problem.pack(job.params)
                if job.p is None
                else c_array(where, "p", job.p, (problem.n_p,))
                for job in jobs
            ]
        )
        X = np.zeros((k, self.options.particles, d))
        seeds = np.zeros(k, dtype=np.uint64)
        warms, has_warm = np.zeros((k, d)), np.zeros(k, dtype=np.int32)
        for v, job in enumerate(jobs):
            warm = self._warm(job.warm_start)
            x, seeds[v] = self.compiled_start(job.params, P[v], warm, job.rng, Clock())
            if x is not None:
                X[v] = x
            if warm is not None:
                warms[v], has_warm[v] = warm, 1
        wanted = [job.diagnostics for job in jobs]
        L = self.options.generations
        history = np.zeros((k, L + 1 + REPAIR_STATS)) if any(wanted) else None
        initial = [
            self.fleet_initial_particles(
                X[v], P[v], int(seeds[v]), warms[v] if has_warm[v] else None
            )
            if wanted[v]
            else None
            for v in range(k)
        ]
        best, best_costs, seconds, wall = self._fleet_run(X, P, seeds, warms, has_warm, history)
        if k not in self._fleet_costs:
            self._fleet_costs[k] = BufferedFunction(problem.cost.map(k))
        costs = self._fleet_costs[k](best.T, P.T)[0].ravel()
        inputs = np.ascontiguousarray(best.reshape(k, 2, -1).transpose(0, 2, 1))  # split
        clocks = [Clock() for _ in range(k)]
        for clock, driver_seconds in zip(clocks, seconds, strict=True):
            self._add_driver_times(clock, driver_seconds)
        share = (time.perf_counter() - start - wall.sum()) / k
        diagnostics = [
            self._diagnostics(best[v], P[v], history[v], X0)
            if history is not None and X0 is not None
            else None
            for v, X0 in enumerate(initial)
        ]
        return [
            self._result(
                inputs[v],
                float(costs[v]),
                float(wall[v]) + share,
                clocks[v],
                diagnostics[v],
                ranked=bool(np.isfinite(best_costs[v])),
            )
            for v in range(k)
        ]

    @property
    def repairs_collisions(self) -> bool:
        """True when solves run Alg. 3's collision repair (and so report
        :class:`~rhc_toolbox.solvers.base.RepairStats`)."""
        return self.functions.mode is Mode.REPAIR_COLLIDING and self.use_repair is not Repair.OFF

    def _diagnostics(
        self, z: FloatArray, p: FloatArray, buffer: FloatArray, X0: FloatArray
    ) -> SolveDiagnostics:
        """The diagnostics of a solve that returned ``z`` at ``p``, from its diagnostics
        ``buffer`` (the L + 1 best costs, then the repair statistics) and its initial
        particles ``X0``."""
        L = self.options.generations
        repair = RepairStats.from_values(buffer[L + 1 :]) if self.repairs_collisions else None
        return SolveDiagnostics.of_plan(
            self.problem, z, p, buffer[: L + 1], self.initial_swarm(X0, p), repair
        )

    def particle_costs(self, X: npt.ArrayLike, p: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """What this backend ranks particles by: (costs, the particles as ranked).

        Evaluates the swarm objective exactly as a generation does — in the compiled
        driver when there is one, else in the numpy/VM loop — on a copy of ``X``:
        repair may change a particle, never the objective, so ``costs`` equal the
        shared cost ``problem.cost`` of the returned (repaired) particles (with
        ``options.objective = "tracking"``, their ``problem.tracking_cost``).

        Parameters
        ----------
        X
            Particles, shape (n, n_z): any n in the compiled driver, n =
            ``options.particles`` on the CasADi virtual machine. Always copied, so any
            array-like of a dtype that casts safely to float64 (integers, float32, a
            strided view) is accepted.
        p
            Packed parameters (:meth:`RHCProblem.pack`), shape (n_p,); converted as ``X``.

        Raises
        ------
        ValueError
            For a wrong shape, or values that do not cast safely to float64 (complex,
            object, strings).
        """
        where, problem = f"{type(self).__name__}.particle_costs", self.problem
        Z = c_array(where, "X", X, (None, problem.n_z), copy=True)
        q = c_array(where, "p", p, (problem.n_p,))
        if Z.shape[0] == 0:
            return np.zeros(0), Z
        if self.driver is not None:
            return self.driver.objective(Z, q, self.use_repair), Z
        return _finite_or_inf(self.objective(Z, q, Clock())), Z

    def objective(
        self, X: FloatArray, p: FloatArray, clock: Clock, tally: RepairTally | None = None
    ) -> FloatArray:
        """Swarm costs of particles ``X``, repaired in place as the mode says (Alg. 3's
        repairs recorded in ``tally``, if given)."""
        mode = self.functions.mode
        if mode is Mode.REPAIR_ALL and self.use_repair and self._repair is not None:
            with clock.time("repair"):
                X[:] = self._repair(X, p)
        if mode is not Mode.REPAIR_COLLIDING:
            return self._cost(X, p)
        with clock.time("collision_check"):
            J, count = self._cost.evaluate(X, p)
        colliding = count > 0
        if tally is not None:
            tally.clear()
        if self.use_repair and self._repair is not None and colliding.any():
            with clock.time("repair"):
                repaired, _, depth, step = self._repair.evaluate(X, p)
                first = [0, self.problem.horizon]  # u^0, ω^0
                delta = repaired[colliding][:, first] - X[colliding][:, first]
                X[colliding] = repaired[colliding]
                after, count_after = self._cost.evaluate(X, p)
                J[colliding] = after[colliding]
                if self.use_repair is Repair.UNRANKED:
                    J[colliding] = np.inf
                if tally is not None:
                    applied = ~(count_after[colliding] > 0)
                    tally.record(colliding, delta, depth[colliding], step[colliding], applied)
        return J

    def solve(
        self,
        params: ProblemParameters,
        warm_start: FloatArray | None = None,
        rng: np.random.Generator | None = None,
        *,
        diagnostics: bool = False,
    ) -> SolveResult:
        """Initialise, run L_max generations of Eq. 13, return the global best.

        With ``diagnostics`` the result carries
        :class:`~rhc_toolbox.solvers.base.SolveDiagnostics`: the best cost after each
        generation (filled by the driver or the numpy loop) and the plan's clearance.

        Raises
        ------
        ValueError
            If ``params`` has a field of the wrong shape (:meth:`RHCProblem.pack`) or
            ``warm_start`` is given but not of shape (n_z,) — checked even when the
            options ignore the warm start.
        """
        start = time.perf_counter()
        rng = rng if rng is not None else np.random.default_rng()
        problem = self.problem
        p = problem.pack(params)
        clock = Clock()
        warm = self._warm(warm_start)
        L = self.options.generations
        history = np.zeros(L + 1 + REPAIR_STATS) if diagnostics else None
        if self.driver is not None:
            outcome, seconds = self.run_compiled(params, p, warm, rng, clock, history)
            self._add_driver_times(clock, seconds)
        else:
            X = self.initial_particles(params, p, rng, clock)
            if warm is not None:
                X[0] = warm
            tally = RepairTally(X.shape[0]) if history is not None else None
            if history is not None:
                self._initial_X = X.copy()
            outcome = run_swarm(
                lambda Z: self.objective(Z, p, clock, tally), X, problem.lower, problem.upper,
                self.options, rng, history=None if history is None else history[: L + 1],
                tally=tally,
            )  # fmt: skip
            if history is not None and tally is not None:
                history[L + 1 :] = tally.values()
        cost = problem.evaluate_cost(outcome.best, p)
        inputs = problem.split(outcome.best)
        wall = time.perf_counter() - start
        found = (
            None
            if history is None
            else self._diagnostics(outcome.best, p, history, self._initial_X)
        )
        return self._result(inputs, cost, wall, clock, found, ranked=np.isfinite(outcome.best_cost))

    def _result(
        self,
        inputs: FloatArray,
        cost: float,
        wall: float,
        clock: Clock,
        diagnostics: SolveDiagnostics | None = None,
        evaluations: int | None = None,
        ranked: bool | np.bool_ = True,
    ) -> SolveResult:
        """The result of one solve: ``inputs`` (M × 2) with their shared ``cost``, the
        component times of ``clock`` (ms) and ``optimisation`` as the rest of ``wall``
        (measured before the diagnostics were computed), ``diagnostics`` and the cost
        evaluations (a swarm's (L + 1)·particles unless given). ``ranked`` False (the
        swarm's own best is +inf) with repaired particles unranked
        (:attr:`Repair.UNRANKED`) means no particle free of close steps was found: the
        status is then ``INFEASIBLE`` and the controller falls back."""
        components = {k: 1e3 * v for k, v in clock.items()}
        if components:
            components["optimisation"] = 1e3 * wall - sum(components.values())
        L = self.options.generations
        return SolveResult(
            inputs=inputs,
            cost=cost,
            status=(
                SolveStatus.INFEASIBLE
                if not ranked and self.use_repair is Repair.UNRANKED
                else SolveStatus.SUCCESS
                if np.isfinite(cost)
                else SolveStatus.NUMERICAL_ERROR
            ),
            iterations=L,
            evaluations=(L + 1) * self.options.particles if evaluations is None else evaluations,
            wall_time_s=wall,
            components_ms=types.MappingProxyType(components),
            diagnostics=diagnostics,
        )
