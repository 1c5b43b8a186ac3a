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

Two implementations consume the same random numbers (:class:`SMCRandoms`) in the same
way and give the same particles, bit for bit:

- :class:`SMCInitialiser`, in Python with filterpy's ``systematic_resample``: the
  reference, and what runs on the CasADi virtual machine when there is no compiler;
- ``rhc_smc_initialise`` in ``swarm_driver.c``, compiled with the backend's functions:
  what a compiled smc-pso solve runs, in the same C call as the PSO generations
  (:class:`CompiledSMC`), with the driver's xoshiro256** generator.

The kernel weight (Eq. 26 with the Eq. 27 factor) is an output of the generated
:func:`penultimate_function`, so both evaluate the same ``exp``; the normalising sum is
sequential (as ``np.cumsum``) in both. filterpy's resampling draws its offset from
numpy's legacy global generator: the reference seeds it from :attr:`SMCRandoms.seeds`
inside :func:`legacy_random_state`, which restores the previous global state afterwards
(not thread-safe; the toolbox runs solvers in one thread per process), and
:meth:`SMCRandoms.offsets` gives the offsets so drawn, for the compiled code.
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import casadi as ca
import numpy as np
import numpy.typing as npt
from filterpy.monte_carlo import systematic_resample

from rhc_toolbox.config.options import PSOOptions, SMCPSOOptions
from rhc_toolbox.control.cbuffers import c_array, c_pointer, check_status
from rhc_toolbox.control.codegen import CompiledLibrary
from rhc_toolbox.control.problem import BatchEvaluator, ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import REPAIR_STATS, FloatArray
from rhc_toolbox.solvers.swarm import Repair, SwarmOutcome
from rhc_toolbox.world import model

IntArray = npt.NDArray[np.int64]

PENULTIMATE_OUTPUTS = 8
"""Entries per candidate of :func:`penultimate_function`'s output."""


@contextlib.contextmanager
def legacy_random_state() -> Iterator[Callable[[int], None]]:
    """Yield ``seed(s)``, which seeds numpy's legacy global generator; restore it on exit.

    filterpy's resamplers draw from the legacy generator; several seedings share one
    save/restore of the global state (~120 µs).
    """

    def seed(value: int) -> None:
        np.random.seed(value)  # noqa: NPY002

    # the legacy API is the point here: filterpy's resamplers draw from it
    saved = np.random.get_state()  # noqa: NPY002
    try:
        yield seed
    finally:
        np.random.set_state(saved)  # noqa: NPY002


def penultimate_function(problem: RHCProblem, options: SMCPSOOptions | None = None) -> ca.Function:
    """(z, p) → one candidate's Alg. 2 quantities, 8 entries.

    [η^{M−1} (3), Eq. 19 input at M−1 (2, clipped), Eq. 27 speed and turn rate, kernel
    weight]. The weight is Eq. 26 before normalisation,
    exp(−|p^{M−1} − η_μ|² / (2σ²)) with η_μ = η_jd(T) − R(ψ_jd(T))[u_jd(T)δt, 0]ᵀ (see
    :func:`kernel_centre`), times ``violation_weight`` when Eq. 27 fails (speed ≥ u_max
    or turn rate ≥ ω_max); σ and the factor come from ``options`` (defaults if omitted).
    """
    o = options or SMCPSOOptions()
    sym, s = problem.symbols, problem.settings
    M, dt = s.horizon, s.dt
    eta = sym.etas[M - 1]
    err = model.body_error(eta, sym.eta_d[:, M - 1])
    control = model.terminal_control(
        err, eta[2], sym.u_d[M - 1], sym.omega_d[M - 1], sym.currents[M - 1], s.K_x, s.K_psi
    )
    u = ca.fmin(ca.fmax(control[0], s.u_min), s.u_max)
    w = ca.fmin(ca.fmax(control[1], -s.omega_max), s.omega_max)
    step = sym.eta_d[:2, M] - eta[:2] - dt * sym.currents[M - 1]
    need_speed = ca.norm_2(step) / dt
    need_turn = ca.fabs(model.wrap_angle(sym.eta_d[2, M] - eta[2])) / dt
    psi_d, back = sym.eta_d[2, M], sym.u_d[M] * dt
    centre = sym.eta_d[:2, M] - back * ca.vertcat(ca.cos(psi_d), ca.sin(psi_d))
    dist2 = ca.sumsqr(eta[:2] - centre)
    violates = ca.logic_or(need_speed >= s.u_max, need_turn >= s.omega_max)
    weight = ca.exp(-0.5 * dist2 / o.kernel_sigma**2) * ca.if_else(
        violates, o.violation_weight, 1.0
    )
    out = ca.vertcat(eta, u, w, need_speed, need_turn, weight)
    return ca.Function("smc_penultimate", [sym.z, sym.p], [out], ["z", "p"], ["out"], {"cse": True})


def kernel_centre(params: ProblemParameters, dt: float) -> FloatArray:
    """η_μ of Eq. 26 (positions): η_jd(T) − R(ψ_jd)[u_jd δt, 0]ᵀ."""
    x, y, psi = params.eta_d[-1]
    step = params.u_d[-1] * dt
    return np.array([x - step * np.cos(psi), y - step * np.sin(psi)])


def free_inputs(horizon: int) -> IntArray:
    """Columns of z that Alg. 2 samples and jitters: u_0..u_{M−2}, ω_0..ω_{M−2}."""
    return np.concatenate(
        [
            np.arange(horizon - 1, dtype=np.int64),
            np.arange(horizon, 2 * horizon - 1, dtype=np.int64),
        ]
    )


def normalised_weights(raw: FloatArray) -> FloatArray:
    """Kernel weights divided by their sequential sum; uniform if that is not positive.

    The sum is taken left to right (``np.cumsum``), as the compiled driver does, so both
    give the same weights bit for bit. No weights at all (no candidates) is a
    ``ValueError``.
    """
    if raw.size == 0:
        raise ValueError("normalised_weights: no candidate weights (an empty array)")
    total = float(np.cumsum(raw)[-1])
    if not np.isfinite(total) or total <= 0:
        return np.full(raw.size, 1.0 / raw.size)
    return np.asarray(raw / total, dtype=float)


def selection_sample(uniforms: FloatArray, k: int) -> IntArray:
    """Sorted ``k`` of ``len(uniforms)`` indices without replacement (Knuth's Algorithm S).

    Index i is taken when u_i·(n − i) < (still needed), i.e. with probability
    needed / remaining; the compiled driver applies the same rule.
    """
    n = uniforms.size
    chosen: list[int] = []
    needed = k
    for i in range(n):
        remaining = n - i
        if needed > 0 and (remaining <= needed or uniforms[i] * remaining < needed):
            chosen.append(i)
            needed -= 1
    return np.asarray(chosen, dtype=np.int64)


@dataclass(frozen=True)
class SMCRandoms:
    """Every random number one run of Alg. 2 consumes.

    Attributes
    ----------
    box
        (candidates × 2M) uniforms in [0, 1): the initial candidates, lower + (upper −
        lower)·box.
    seeds
        (rounds,) seeds of the legacy generator before each ``systematic_resample``.
    select
        (candidates,) uniforms: which resampled candidates of the last round become the
        swarm (:func:`selection_sample`).
    normals
        (rounds × candidates × 2(M−1)) standard normals: the jitter of each round (the
        last round uses the first ``particles`` rows).
    """

    box: FloatArray
    seeds: IntArray
    select: FloatArray
    normals: FloatArray

    @classmethod
    def draw(
        cls, rng: np.random.Generator, candidates: int, horizon: int, rounds: int
    ) -> SMCRandoms:
        """Draw them from ``rng`` (in the order of the attributes)."""
        return cls(
            box=rng.random((candidates, 2 * horizon)),
            seeds=rng.integers(2**32, size=rounds, dtype=np.int64),
            select=rng.random(candidates),
            normals=rng.standard_normal((rounds, candidates, 2 * (horizon - 1))),
        )

    def offsets(self) -> FloatArray:
        """The offset u0 each ``systematic_resample`` draws after its seeding."""
        return np.array(
            [np.random.RandomState(int(s)).random_sample() for s in self.seeds],
            dtype=float,
        )


class SMCInitialiser:
    """Alg. 2 for one problem structure and swarm size (evaluators built once).

    The reference implementation (see the module docstring). ``candidates`` and
    ``swarm`` are evaluators of :func:`penultimate_function` over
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
        function = penultimate_function(problem, options)
        self._candidates = candidates or problem.batch(function, options.candidates)
        self._swarm = swarm or problem.batch(function, options.particles)

    def weights(self, out: FloatArray) -> FloatArray:
        """Normalised kernel weights (Eq. 26 with the Eq. 27 factor) of candidates ``out``.

        ``out`` holds :func:`penultimate_function`'s rows; its last column is the
        unnormalised weight.
        """
        return normalised_weights(np.ascontiguousarray(out[:, PENULTIMATE_OUTPUTS - 1]))

    def draw(self, rng: np.random.Generator) -> SMCRandoms:
        """The random numbers of one initialisation, from ``rng``."""
        o = self.options
        return SMCRandoms.draw(rng, o.candidates, self.problem.horizon, o.smc_iterations)

    def __call__(
        self,
        params: ProblemParameters,
        p: FloatArray,
        rng: np.random.Generator,
        randoms: SMCRandoms | None = None,
    ) -> FloatArray:
        """Initial particles (particles × 2M), every one within the bounds.

        ``candidates`` sequences go through ``smc_iterations`` rounds of weighting
        (Eq. 26–27), systematic resampling and Gaussian jitter of the free inputs,
        clipped to the bounds; the last round keeps ``particles`` of the resampled
        candidates. Finally the last input is the clipped Eq. 19 controller.

        Parameters
        ----------
        params, p
            The problem data (``params`` is kept for the interface; ``p`` is used).
        rng
            Source of :class:`SMCRandoms` when ``randoms`` is not given.
        randoms
            Pre-drawn random numbers (to check the compiled initialisation against this
            one).
        """
        problem, o = self.problem, self.options
        M = problem.horizon
        lower, upper = problem.lower, problem.upper
        draws = randoms if randoms is not None else self.draw(rng)
        X = lower + (upper - lower) * draws.box
        free = free_inputs(M)
        scale = o.jitter * (upper - lower)[free]
        with legacy_random_state() as seed:
            for round_ in range(o.smc_iterations):
                weights = self.weights(self._candidates(X, p))
                seed(int(draws.seeds[round_]))
                index = systematic_resample(weights)
                if round_ == o.smc_iterations - 1:
                    index = index[selection_sample(draws.select, o.particles)]
                X = X[index]
                X[:, free] += scale * draws.normals[round_, : len(X)]
                np.clip(X, lower, upper, out=X)
        X = np.ascontiguousarray(X[: o.particles])
        out = self._swarm(X, p)
        X[:, M - 1] = out[:, 3]
        X[:, 2 * M - 1] = out[:, 4]
        return X


class CompiledSMC:
    """ctypes front of the compiled Alg. 2 (``rhc_smc_initialise``) and of one smc-pso
    solve, Alg. 2 and the generation loop in one call (``rhc_smc_pso_run``).

    :meth:`systematic_resample` and :meth:`initialise` convert their array arguments to
    C-contiguous float64 where the dtype casts safely
    (:func:`~rhc_toolbox.control.cbuffers.c_array`); :meth:`run`, the solve's hot path,
    refuses anything else (:func:`~rhc_toolbox.control.cbuffers.checked`). A wrong shape
    is a ValueError everywhere, and the sizes go to C, which refuses a mismatch with the
    compiled ones.

    Parameters
    ----------
    library
        A swarm library built with ``RHC_SMC`` (the smc-pso backend's).
    problem
        The problem it was generated for.
    options
        Swarm size, candidates, rounds and jitter are read from here at each call; σ and
        ``violation_weight`` are compiled into the library's kernel weight.
    """

    def __init__(
        self, library: CompiledLibrary, problem: RHCProblem, options: SMCPSOOptions
    ) -> None:
        ptr, c_int, c_double, c_ull, c_ll = (
            ctypes.c_void_p,
            ctypes.c_int,
            ctypes.c_double,
            ctypes.c_ulonglong,
            ctypes.c_longlong,
        )
        self.problem = problem
        self.options = options
        init = library.cdll.rhc_smc_initialise
        init.argtypes = [c_int, c_int, c_int, c_int, ptr, ptr, c_double, ptr, c_int, c_ull]
        init.argtypes += [ptr, c_ll, ptr, c_ll, ptr, c_ll, ptr, c_ll, ptr]
        init.restype = c_int
        self._init = init
        run = library.cdll.rhc_smc_pso_run
        run.argtypes = [c_int, c_int, c_int, c_int, c_int, ptr, ptr, c_double, ptr, c_int]
        run.argtypes += [*[c_double] * 5, c_int, c_ull, ptr, ptr, ptr, ptr, ptr, ptr, c_ll]
        run.restype = c_int
        self._run = run
        resample = library.cdll.rhc_systematic_resample
        resample.argtypes = [c_int, ptr, c_double, ptr]
        resample.restype = None
        self._resample = resample
        self._best = np.zeros(problem.n_z)
        self._best_cost = np.zeros(1)
        self._seconds = np.zeros(3)
        self._X = np.zeros((options.particles, problem.n_z))  # the swarm, C's workspace

    def systematic_resample(self, weights: npt.ArrayLike, u0: float) -> npt.NDArray[np.int32]:
        """The driver's systematic resampling with offset ``u0`` (what filterpy's
        ``systematic_resample`` returns when its ``random()`` gives ``u0``).

        ``weights`` is any one-dimensional sequence of real numbers (converted to
        float64); another shape is a ValueError.
        """
        w = c_array("CompiledSMC.systematic_resample", "weights", weights, (None,))
        out = np.zeros(w.size, dtype=np.int32)
        self._resample(w.size, w.ctypes.data, u0, out.ctypes.data)
        return out

    def initialise(
        self, p: npt.ArrayLike, seed: int, randoms: SMCRandoms | None = None
    ) -> FloatArray:
        """Alg. 2 in C: initial particles (particles × 2M).

        With ``randoms`` the C code consumes those numbers (the offsets of
        :meth:`SMCRandoms.offsets`) and gives what :class:`SMCInitialiser` gives with
        them; otherwise xoshiro256** seeded with ``seed``. ``p`` (n_p,) and the arrays of
        ``randoms`` (the shapes :meth:`SMCRandoms.draw` gives) are converted to float64
        where that is safe; a wrong shape is a ValueError.
        """
        o, problem = self.options, self.problem
        where, M, C, R = "CompiledSMC.initialise", problem.horizon, o.candidates, o.smc_iterations
        q = c_array(where, "p", p, (problem.n_p,))
        X = np.zeros((o.particles, problem.n_z))
        arrays: list[FloatArray | None] = [None] * 4
        if randoms is not None:
            arrays = [
                c_array(where, "randoms.box", randoms.box, (C, 2 * M)),
                c_array(where, "randoms.offsets()", randoms.offsets(), (R,)),
                c_array(where, "randoms.select", randoms.select, (C,)),
                c_array(where, "randoms.normals", randoms.normals, (R, C, 2 * (M - 1))),
            ]
        buffers: list[int | None] = []
        for a in arrays:
            buffers += [None, 0] if a is None else [a.ctypes.data, a.size]
        status = self._init(
            o.particles, C, M, R,
            c_pointer(where, "lower", problem.lower, (problem.n_z,)),
            c_pointer(where, "upper", problem.upper, (problem.n_z,)), o.jitter, q.ctypes.data,
            problem.n_p, seed, *buffers, X.ctypes.data,
        )  # fmt: skip
        check_status("rhc_smc_initialise", status)
        return X

    def run(
        self,
        p: FloatArray,
        warm: FloatArray | None,
        options: PSOOptions,
        seed: int,
        use_repair: Repair,
        history: FloatArray | None = None,
    ) -> tuple[SwarmOutcome, FloatArray]:
        """One smc-pso solve in C: Alg. 2 (``warm``, if given, replaces particle 0), then
        L_max generations of Eq. 13 with collision repair, from one xoshiro256** stream.

        ``p`` (n_p,) and ``warm`` (n_z,) must be C-contiguous float64 arrays; ``history``
        None or (L + 1 + REPAIR_STATS,), written with the best cost per generation and
        the repair statistics.

        Returns the outcome and [collision check, repair, initialisation] seconds.

        Raises
        ------
        ValueError
            If ``p`` or ``warm`` is not a C-contiguous float64 array of its exact shape.
        """
        o, problem = self.options, self.problem
        where, n, L = "CompiledSMC.run", o.particles, options.generations
        d = problem.n_z
        X_ptr = c_pointer(where, "X (the swarm buffer)", self._X, (n, d), writable=True)
        warm_ptr = None if warm is None else c_pointer(where, "warm", warm, (d,))
        h_ptr = (
            None
            if history is None
            else c_pointer(where, "history", history, (L + 1 + REPAIR_STATS,), writable=True)
        )
        self._seconds[:] = 0.0
        status = self._run(
            n, o.candidates, problem.horizon, o.smc_iterations, L,
            c_pointer(where, "lower", problem.lower, (d,)),
            c_pointer(where, "upper", problem.upper, (d,)), o.jitter,
            c_pointer(where, "p", p, (problem.n_p,)), problem.n_p,
            options.c1, options.c2, options.w_start, options.w_end, options.velocity_clamp,
            int(use_repair), seed, warm_ptr, X_ptr, self._best.ctypes.data,
            self._best_cost.ctypes.data, self._seconds.ctypes.data, h_ptr,
            0 if history is None else L + 1 + REPAIR_STATS,
        )  # fmt: skip
        check_status("rhc_smc_pso_run", status)
        outcome = SwarmOutcome(self._best.copy(), float(self._best_cost[0]), L, (L + 1) * n)
        return outcome, self._seconds.copy()
