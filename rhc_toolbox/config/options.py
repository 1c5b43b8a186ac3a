"""Typed options of every backend and estimator.

Options are plain frozen dataclasses on the lowest floor, so the scenario loader can
validate a ``[solver]`` or ``[estimator]`` table at load time, before any solver is
built, and the backends (a floor above) consume the same objects. Each class is
registered once, with its factory, in :mod:`rhc_toolbox.config.registry`.

Every count (particles, candidates, generations, SMC rounds, IPOPT iterations) is at
least 1 (a swarm at least 2 particles; ``smc_iterations = 0`` switches the SMC rounds off)
and at most a named limit below, whose docstring gives the measurement behind it. Each
``__post_init__`` checks single values first and relations across fields last, marked
with ``related`` (see :func:`rhc_toolbox.config.scenario.parse_named_table`).
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass

import numpy as np

from rhc_toolbox.config.convert import check

MAX_PARTICLES = 10_000
"""The largest swarm (``particles``; the paper's is 50).

A swarm's memory is ≈ 64 B per particle, vehicle and decision variable (2M): measured
peaks of 95, 146 and 601 MB at 50, 10,000 and 100,000 particles (pso, M = 10, 4
vehicles, ``/usr/bin/time rhc-toolbox run --set solver.particles=...``), so 10⁶ would
need ≈ 5 GB there and far more with more vehicles. At 10,000 (200 times the paper's) the
largest problem the size limit admits (2M·N ≤ 1300,
:data:`rhc_toolbox.config.parse.PROBLEM_SIZE_LIMIT`) needs ≈ 0.8 GB.
"""

MAX_CANDIDATES = 10_000
"""The most SMC candidates (``candidates``; the paper's 100), at least ``particles``.

Measured like :data:`MAX_PARTICLES`: smc-pso peaks at 155, 206 and 689 MB with 100,
10,000 and 100,000 candidates (M = 10, 4 vehicles), ≈ 67 B per candidate, vehicle and
decision variable; 10,000 keeps the worst admitted problem under 1 GB.
"""

MAX_GENERATIONS = 10_000
"""The most PSO generations L_max (``generations``; the paper's 50 and 100).

Generations cost time, not memory (measured: the same 94 MB peak at 5 and at 5,000),
and the compiled driver counts them in a C ``int``. 10,000 is 100 times the paper's
largest, ≈ 200 times the work of a paper solve: a 160 s paper run would take ≈ 10 min.
"""

MAX_SMC_ITERATIONS = 1_000
"""The most SMC rounds (``smc_iterations``; the paper's 3).

Like generations, rounds cost time, not memory (measured: 155 MB at 3 and at 1,000) and
are a C ``int``; each round rolls out every candidate, so 1,000 rounds of 100 candidates
are ≈ 40 times the work of a paper solve.
"""

MAX_IPOPT_ITERATIONS = 10_000
"""The largest ``max_iter`` of IPOPT (its own default is 3000, the toolbox's 100).

IPOPT reads it as a C ``int`` (``max_iter = 3e9`` fails when the solver is built) and a
solve is limited by ``max_cpu_time`` anyway.
"""


SWARM_OBJECTIVES = ("shared", "tracking")
"""What a swarm may rank particles by (:attr:`PSOOptions.objective`)."""


def check_budget(objective: str, particles: int, generations: int) -> None:
    """The checks every swarm and sampling backend makes of its search objective and its
    budget (``particles`` × ``generations``), each a one-line error naming the field."""
    check(
        objective in SWARM_OBJECTIVES,
        "objective",
        f"must be 'shared' or 'tracking' (got {objective!r})",
    )
    check(
        2 <= particles <= MAX_PARTICLES,
        "particles",
        f"must be an integer in 2..{MAX_PARTICLES} (got {particles})",
    )
    check(
        1 <= generations <= MAX_GENERATIONS,
        "generations",
        f"must be an integer in 1..{MAX_GENERATIONS} (got {generations})",
    )


@dataclass(frozen=True)
class PSOOptions:
    """Options of the global-best PSO of Eq. 13 (Kennedy & Eberhart 1995).

    Attributes
    ----------
    particles
        Swarm size (paper: 50).
    generations
        Number of generations L_max (paper: 50 and 100), at least 1.
    c1, c2
        Cognitive and social acceleration coefficients (paper: 2.0, 2.0).
    w_start, w_end
        Linear inertia schedule w_l = w_start − (w_start − w_end)·l/L_max
        (paper: 0.9 − 0.5·l/L_max).
    velocity_clamp
        Per-coordinate velocity limit as a fraction of the input range (0, 1].
    warm_start
        Put the shifted previous plan into the initial swarm as one particle. Off by
        default, as in the paper, whose methods start from random particles (Alg. 2;
        conventional PSO uniform): with it on, every swarm inherits the previous
        solution and the effect of the SMC initialisation (Fig. 8) cannot be seen.
    compiled
        Generate C for the swarm's functions and its generation loop and compile it
        with the system compiler (cached on disk); without a compiler, or with
        ``false``, the CasADi virtual machine and a numpy loop are used.
    objective
        What the swarm ranks its particles by: ``"shared"``, the one cost of Eq. 10
        (``problem.cost``, collision penalty included), or ``"tracking"``, its smooth
        part alone (``problem.tracking_cost``): a search that does not take collisions
        into account, the paper's *conventional PSO* ("collisions occur in all
        results", Section 4). Either way the result's ``cost`` is the shared cost of
        the plan found, so the backends stay judged by one cost; repairs (RHPSO's yaw
        rates, SMC-PSO's Alg. 3) run as before, since they are triggered by the
        collision check, not by the ranking.
    """

    particles: int = 50
    generations: int = 50
    c1: float = 2.0
    c2: float = 2.0
    w_start: float = 0.9
    w_end: float = 0.4
    velocity_clamp: float = 0.5
    warm_start: bool = False
    compiled: bool = True
    objective: str = "shared"

    def __post_init__(self) -> None:
        check_budget(self.objective, self.particles, self.generations)
        check(self.c1 >= 0, "c1", f"must be ≥ 0 (got {self.c1})")
        check(self.c2 >= 0, "c2", f"must be ≥ 0 (got {self.c2})")
        for name in ("w_start", "w_end"):
            value = getattr(self, name)
            check(0 <= value <= 2, name, f"must be in [0, 2] (got {value})")
        check(
            0 < self.velocity_clamp <= 1,
            "velocity_clamp",
            f"must be in (0, 1] (got {self.velocity_clamp})",
        )


@dataclass(frozen=True)
class RHPSOOptions(PSOOptions):
    """Options of RHPSO (Lee & Myung 2015, as the paper describes it).

    Attributes
    ----------
    heading_repair
        Repair each particle's yaw rates so the terminal heading error vanishes.
    """

    heading_repair: bool = True


@dataclass(frozen=True)
class SMCPSOOptions(PSOOptions):
    """Options of the paper's SMC-PSO (Alg. 1–3, Eq. 26–28).

    Attributes
    ----------
    candidates
        Number of SMC candidates sampled and carried through the rounds; the last
        resampling draws the swarm (``particles``) from them. Must be ≥ particles.
    smc_iterations
        Weight–resample–jitter rounds of the SMC initialisation (Alg. 2); 0 gives
        uniform initial particles (with the Eq. 19 last input): the ablation study's
        "SMC off", so 0 is allowed here while every other count is at least 1.
    kernel_sigma
        Standard deviation σ (m) of the Gaussian kernel of Eq. 26.
    jitter
        Standard deviation of the Gaussian jitter after resampling, as a fraction of
        each input's range.
    violation_weight
        Factor applied to the kernel weight of a candidate violating Eq. 27, in [0, 1].
    repair
        Apply the collision repair of Alg. 3 / Eq. 28 at every generation.
    repair_margin
        Extra distance (m) beyond d_safe to which a repaired waypoint is moved, so that
        rounding cannot leave it a hair inside d_safe.
    repair_first_input
        Let Alg. 3 also repair the first waypoint by re-fitting the first speed u⁰ along
        the measured heading (ψ⁰ cannot change), an intervention of the mechanism
        studies; off by default, as in the paper, where a close first step stays close
        and u⁰ never changes (:func:`~rhc_toolbox.solvers.collision.collision_repair_function`).
    rank_repaired
        Rank a particle that Alg. 3 has just repaired by its cost like any other (the
        paper, default). False excludes every particle that had a close step from that
        generation's personal and global bests (its cost counts as +∞), so the plan
        applied never comes out of a repair: an intervention of the mechanism studies.
    """

    candidates: int = 100
    smc_iterations: int = 3
    kernel_sigma: float = 0.5
    jitter: float = 0.05
    violation_weight: float = 1e-3
    repair: bool = True
    repair_margin: float = 1e-6
    repair_first_input: bool = False
    rank_repaired: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        check(
            2 <= self.candidates <= MAX_CANDIDATES,
            "candidates",
            f"must be an integer in 2..{MAX_CANDIDATES} (got {self.candidates})",
        )
        check(
            0 <= self.smc_iterations <= MAX_SMC_ITERATIONS,
            "smc_iterations",
            f"must be an integer in 0..{MAX_SMC_ITERATIONS} (0: no SMC rounds) "
            f"(got {self.smc_iterations})",
        )
        check(self.kernel_sigma > 0, "kernel_sigma", f"must be > 0 m (got {self.kernel_sigma})")
        check(0 <= self.jitter <= 1, "jitter", f"must be in [0, 1] (got {self.jitter})")
        check(
            0 <= self.violation_weight <= 1,
            "violation_weight",
            f"must be in [0, 1] (got {self.violation_weight})",
        )
        check(
            0 <= self.repair_margin < 1,
            "repair_margin",
            f"must be in [0, 1) m (got {self.repair_margin})",
        )
        check(  # across fields: last (see rhc_toolbox.config.scenario.parse_named_table)
            self.candidates >= self.particles,
            "candidates",
            f"must be ≥ particles = {self.particles} (got {self.candidates})",
            related=("particles",),
        )


CLEARANCE_PRIORITY = 1e4
"""The factor that puts safe-pso's deepest intrusion first (``clearance_first``): a
full-margin intrusion then costs 10⁴·M·δt·P, above any tracking-cost difference of the
bundled scenarios (their costs at a pattern switch are of order 10³)."""

MAX_MARGIN_STEPS = 10.0
"""Largest ``margin_steps`` of :class:`SafePSOOptions` (a margin of 10 δt·u_max steps)."""


@dataclass(frozen=True)
class SafePSOOptions(PSOOptions):
    """Options of safe-pso (beyond the paper; ``rhc_toolbox.solvers.safe_pso``).

    Attributes
    ----------
    keep_plan
        The shifted previous plan joins the swarm (as ``warm_start`` does), so the
        avoidance planned at one step is the one flown at the next. safe-pso's own
        switch, on by default, so that a scenario that sets the paper's protocol for its
        methods (``warm_start = false``, as ``paper-square`` does) does not turn it off;
        safe-pso warm-starts when either is true.
    margin_steps
        The search's clearance margin beyond d_safe, in units of δt·u_max (how far a
        neighbour can move off its broadcast in one step): 1 means d_safe + δt·u_max.
    clearance_weight
        Weight of the graded clearance term, relative to the step penalty: a predicted
        step that intrudes the full margin into d_safe + margin costs
        ``clearance_weight``·δt·P on top of the one cost (0: off).
    clearance_first
        Rank by the deepest intrusion first: the plan's largest intrusion into
        d_safe + margin over its steps and neighbours, squared, is weighted by
        :data:`CLEARANCE_PRIORITY`·M, far above any difference of tracking cost, so a
        plan that keeps the margin always ranks above one that does not and, when none
        does, the one whose worst step is shallowest wins — safety is never traded for
        tracking, nor a brief deep intrusion for a long shallow one (false: only the
        graded sum, weighed against the cost).
    starboard_weight
        Weight (relative to δt·P) of the passing preference of COLREG rules 14–15: a
        neighbour predicted on the starboard side within ``starboard_range``·d_safe
        costs up to this per step, so encounters pass port to port (0: off).
    starboard_range
        Range of that preference, in multiples of d_safe.
    """

    keep_plan: bool = True
    margin_steps: float = 1.0
    clearance_weight: float = 1.0
    clearance_first: bool = True
    starboard_weight: float = 0.0
    starboard_range: float = 3.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check(
            0 < self.margin_steps <= MAX_MARGIN_STEPS,
            "margin_steps",
            f"must be in (0, {MAX_MARGIN_STEPS:g}] steps of δt·u_max (got {self.margin_steps})",
        )
        check(
            self.clearance_weight >= 0,
            "clearance_weight",
            f"must be ≥ 0 (got {self.clearance_weight})",
        )
        check(
            self.starboard_weight >= 0,
            "starboard_weight",
            f"must be ≥ 0 (got {self.starboard_weight})",
        )
        check(
            1 <= self.starboard_range <= 10,
            "starboard_range",
            f"must be in [1, 10] multiples of d_safe (got {self.starboard_range})",
        )


@dataclass(frozen=True)
class MPPIOptions:
    """Options of the MPPI backend (model predictive path integral control, Williams et
    al. 2017; beyond the paper, issue 23).

    Attributes
    ----------
    particles
        Input sequences sampled per iteration (the paper's budget: 50). Named as the
        swarms' key, so a scenario's budget (``particles × generations``) is MPPI's too.
    generations
        Sampling iterations per solve (the paper's budget: 50); the solve evaluates
        particles × generations sequences (+ 2: the nominal before and after), as a
        swarm of as many particles and generations.
    temperature
        λ of the weights exp(−(J − J_min)/λ), relative to the standard deviation of the
        iteration's sampled costs (scale-free: the same value serves costs of 10 and of
        10³), > 0.
    noise
        Standard deviation of the Gaussian perturbations, as a fraction of each input's
        range (u_max − u_min, 2 ω_max), in (0, 1].
    warm_start
        Start from the shifted previous plan instead of the terminal controller of
        Eq. 19 held over the horizon.
    compiled
        Run the whole loop in compiled C (``sampling_driver.c``: the samples scored
        by the swarms' lane code, its normals drawn by a Ziggurat from a stream seeded
        by the caller's generator); else the same loop in numpy on the CasADi virtual
        machine.
    objective
        ``"shared"`` (the one cost) or ``"tracking"`` (its tracking part), as for the
        swarms.
    """

    particles: int = 50
    generations: int = 50
    temperature: float = 0.5
    noise: float = 0.2
    warm_start: bool = False
    compiled: bool = True
    objective: str = "shared"

    def __post_init__(self) -> None:
        check_budget(self.objective, self.particles, self.generations)
        check(self.temperature > 0, "temperature", f"must be > 0 (got {self.temperature})")
        check(0 < self.noise <= 1, "noise", f"must be in (0, 1] (got {self.noise})")


@dataclass(frozen=True)
class CEMOptions:
    """Options of the cross-entropy method backend (CEM; with ``colored_noise`` and
    ``keep_elites`` the sample-efficient iCEM of Pinneri et al. 2020; beyond the paper,
    issue 23).

    Attributes
    ----------
    particles, generations
        Samples per iteration and iterations (the swarms' keys and budget, 50 × 50).
    elite_fraction
        Share of each iteration's samples that refit the distribution, in (0, 1].
    noise
        Initial standard deviation of every input, as a fraction of its range, in (0, 1].
    smoothing
        α of the refit: mean ← α·mean + (1 − α)·elite mean (and so the standard
        deviation), in [0, 1).
    colored_noise
        β of the samples' noise over the horizon: 0 is white (CEM); iCEM's coloured
        noise has power spectrum 1/f^β (β ≈ 2–3: smoother input sequences), in [0, 5].
    keep_elites
        Share of the elites carried into the next iteration's samples (iCEM keeps 0.3),
        in [0, 1].
    warm_start, compiled, objective
        As for MPPI.
    """

    particles: int = 50
    generations: int = 50
    elite_fraction: float = 0.1
    noise: float = 0.3
    smoothing: float = 0.1
    colored_noise: float = 0.0
    keep_elites: float = 0.0
    warm_start: bool = False
    compiled: bool = True
    objective: str = "shared"

    def __post_init__(self) -> None:
        check_budget(self.objective, self.particles, self.generations)
        check(
            0 < self.elite_fraction <= 1,
            "elite_fraction",
            f"must be in (0, 1] (got {self.elite_fraction})",
        )
        check(0 < self.noise <= 1, "noise", f"must be in (0, 1] (got {self.noise})")
        check(0 <= self.smoothing < 1, "smoothing", f"must be in [0, 1) (got {self.smoothing})")
        check(
            0 <= self.colored_noise <= 5,
            "colored_noise",
            f"must be in [0, 5] (got {self.colored_noise})",
        )
        check(
            0 <= self.keep_elites <= 1, "keep_elites", f"must be in [0, 1] (got {self.keep_elites})"
        )


LINEAR_SOLVERS = ("mumps", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso")
"""IPOPT's linear solvers; CasADi's wheels ship ``mumps`` (the others need HSL/Pardiso)."""


_SHARED_LIBRARIES = {
    "ma27": ("libhsl.so", "ma27ad_"),
    "ma57": ("libhsl.so", "ma57ad_"),
    "ma77": ("libhsl.so", "ma77_analyse_d"),
    "ma86": ("libhsl.so", "ma86_analyse_d"),
    "ma97": ("libhsl.so", "ma97_analyse_d"),
    "pardiso": ("libpardiso.so", "pardisoinit"),
}
"""Where IPOPT 3.14 finds each linear solver other than MUMPS at run time: the shared
library of its ``hsllib``/``pardisolib`` default and a routine it loads from it."""


@functools.cache
def linear_solver_loads(name: str) -> bool:
    """Whether the IPOPT of the installed CasADi can load linear solver ``name``.

    ``mumps`` is asked of CasADi (:func:`casadi.has_linsol`: its MUMPS plugin, built on
    the MUMPS its IPOPT links). The others IPOPT loads at run time from a shared library
    (:data:`_SHARED_LIBRARIES`), so the same library is opened and the routine looked up.
    Not by a probe solve: IPOPT asked for an HSL solver it cannot load ends
    ``Invalid_Option`` on every solve, and for ``ma97`` crashes the process. Cached: a
    few milliseconds once per name and process.

    Parameters
    ----------
    name
        One of :data:`LINEAR_SOLVERS`.

    Returns
    -------
    bool
        True when IPOPT can load it.
    """
    if name == "mumps":
        import casadi as ca  # only when an IPOPT option is validated

        return bool(ca.has_linsol("mumps"))
    library, routine = _SHARED_LIBRARIES[name]
    try:
        loaded = ctypes.CDLL(library)
    except OSError:
        return False
    return hasattr(loaded, routine)


def available_linear_solvers() -> tuple[str, ...]:
    """The :data:`LINEAR_SOLVERS` the installed IPOPT can load (:func:`linear_solver_loads`)."""
    return tuple(name for name in LINEAR_SOLVERS if linear_solver_loads(name))


@dataclass(frozen=True)
class NLPOptions:
    """The options every gradient backend reads (``ipopt``, ``ipopt-ms``, ``sqp``,
    ``fatrop``, ``uno``; the NLP of :mod:`rhc_toolbox.control.transcription`).

    Attributes
    ----------
    max_iter
        The solver's iteration limit.
    tol
        Its convergence tolerance.
    terminal_region
        The terminal region Ω of Eq. 22: ``off``; ``soft`` (penalty
        ``terminal_weight``·(y_e(T)² + min(0, x_e(T))²)); ``hard`` (y_e(T) = 0,
        x_e(T) ≥ 0 as constraints).
    terminal_weight
        Weight of the soft terminal-region penalty.
    collision_margin
        ε (m): the collision constraints ask for d_safe + ε, so that a solution on the
        boundary stays outside d_safe despite the solver's constraint tolerance.
    """

    max_iter: int = 100
    tol: float = 1e-6
    terminal_region: str = "off"
    terminal_weight: float = 10.0
    collision_margin: float = 1e-3

    def __post_init__(self) -> None:
        check(
            1 <= self.max_iter <= MAX_IPOPT_ITERATIONS,
            "max_iter",
            f"must be an integer in 1..{MAX_IPOPT_ITERATIONS} (got {self.max_iter})",
        )
        check(self.tol > 0, "tol", f"must be > 0 (got {self.tol})")
        limit = getattr(self, "max_cpu_time", 1.0)
        check(limit > 0, "max_cpu_time", f"must be > 0 s (got {limit})")
        check(
            self.terminal_region in ("off", "soft", "hard"),
            "terminal_region",
            f"must be 'off', 'soft' or 'hard' (got {self.terminal_region!r})",
        )
        check(
            0 <= self.collision_margin <= 1,
            "collision_margin",
            f"must be in [0, 1] m (got {self.collision_margin})",
        )
        check(
            self.terminal_weight >= 0,
            "terminal_weight",
            f"must be ≥ 0 (got {self.terminal_weight})",
        )


@dataclass(frozen=True)
class IpoptOptions(NLPOptions):
    """Options of the IPOPT reference backend (``casadi.nlpsol('ipopt')``; ``ipopt`` and
    ``ipopt-ms``), beyond those of :class:`NLPOptions`.

    Attributes
    ----------
    max_cpu_time
        IPOPT's CPU-time limit per solve (s); the paper's budget is δt = 0.2 s.
    print_level
        IPOPT's print level, 0–12 (0: silent).
    linear_solver
        IPOPT's linear solver (``mumps`` ships with CasADi).
    warm_start_duals
        Also warm-start the multipliers from the same vehicle's previous solve (shifted).
        On the paper run it lowers the median IPOPT solve from 3.2 to 2.6 ms.
    """

    max_cpu_time: float = 0.2
    print_level: int = 0
    linear_solver: str = "mumps"
    warm_start_duals: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        check(
            0 <= self.print_level <= 12, "print_level", f"must be in 0..12 (got {self.print_level})"
        )
        check(
            self.linear_solver in LINEAR_SOLVERS,
            "linear_solver",
            f"must be one of {', '.join(LINEAR_SOLVERS)} (got {self.linear_solver!r})",
        )
        check(
            linear_solver_loads(self.linear_solver),
            "linear_solver",
            f"{self.linear_solver!r} cannot be loaded by this CasADi's IPOPT (HSL's need "
            "libhsl.so, pardiso libpardiso.so on the library path); available: "
            f"{', '.join(available_linear_solvers()) or 'none'}",
        )


QP_SOLVERS = ("qpoases", "qrqp")
"""QP solvers of CasADi's wheel that ``sqp`` may use (both ship with casadi 3.8)."""
HESSIANS = ("exact", "limited-memory")


@dataclass(frozen=True)
class SQPOptions(NLPOptions):
    """Options of the ``sqp`` backend: CasADi's ``sqpmethod`` (line-search SQP) on the
    single-shooting NLP of ``ipopt`` (beyond the paper; issue 23).

    Attributes
    ----------
    max_cpu_time
        A time limit per solve (s), enforced between iterations (sqpmethod has none of
        its own; the iteration callback stops it, status ``time_limit``); ``tol`` is
        both its primal and dual tolerance (``tol_pr``, ``tol_du``).
    qpsol
        The QP solver of each iteration: ``qpoases`` (default) or ``qrqp``. Measured on
        20 paper snapshots, qrqp on the exact, indefinite Hessian ends 11 of 20 solves
        with a too-small step and takes a median 144 ms; qpOASES solves all 20 in a
        median 0.4 ms, to IPOPT's optimum.
    hessian
        ``exact`` (the Lagrangian's Hessian) or ``limited-memory`` (BFGS).
    """

    max_cpu_time: float = 0.2
    qpsol: str = "qpoases"
    hessian: str = "exact"

    def __post_init__(self) -> None:
        super().__post_init__()
        check(
            self.qpsol in QP_SOLVERS,
            "qpsol",
            f"must be one of {', '.join(QP_SOLVERS)} (got {self.qpsol!r})",
        )
        check(
            self.hessian in HESSIANS,
            "hessian",
            f"must be one of {', '.join(HESSIANS)} (got {self.hessian!r})",
        )


@dataclass(frozen=True)
class FatropOptions(NLPOptions):
    """Options of the ``fatrop`` backend: the structure-exploiting interior point of
    CasADi's fatrop plugin on the multiple-shooting NLP (beyond the paper; issue 23).

    Those of :class:`NLPOptions` only: fatrop has no time limit, so none is declared (a
    time budget becomes an iteration limit, ``compare-solvers --budget time=MS``).
    """


@dataclass(frozen=True)
class UnoOptions(NLPOptions):
    """Options of the ``uno`` backend: CasADi's Uno plugin (a unified SQP / interior
    point framework; its default preset) on the single-shooting NLP (beyond the paper;
    issue 23).

    Attributes
    ----------
    max_cpu_time
        Uno's ``time_limit`` (s); ``max_iter`` is its ``max_iterations`` and ``tol``
        its primal and dual tolerance.
    """

    max_cpu_time: float = 0.2


@dataclass(frozen=True)
class TruthOptions:
    """The ``truth`` estimator has no options: it returns the true current."""


@dataclass(frozen=True)
class NoCurrentOptions:
    """The ``none`` estimator has no options: it assumes V̂_c = 0."""


def observer_bias(lambda_c: float, K_c: float) -> float:
    """Relative steady-state bias 1 − K_c/(1 − λ + K_c) of the Eq. 16 observer.

    For a constant current V_c and exact inputs, the fixed point of Eq. 16 is
    V̂_c = λV̂_c + (1 − λ)K_c(V_c − V̂_c) + λK_c(V_c − V̂_c), i.e.
    V̂_c = K_c/(1 − λ + K_c)·V_c: the observer underestimates by (1 − λ)/(1 − λ + K_c).
    """
    return (1.0 - lambda_c) / (1.0 - lambda_c + K_c)


@dataclass(frozen=True)
class ObserverOptions:
    """Options of the paper's current observer (Eq. 14–16, DESIGN.md §3).

    Attributes
    ----------
    lambda_c
        λ of Eq. 16, in (0, 1): the weight of the previous estimate.
    K_c
        The observer gain K_c > 0 of Ṽ_c = K_c ṽ.

    Notes
    -----
    The steady-state gain for a constant current is K_c/(1 − λ + K_c)
    (:func:`observer_bias`); the defaults λ = 0.999, K_c = 0.1 give 0.990, a bias of
    0.99 % (under 2 %), with a dominant pole ≈ λ(1 − K_c) ≈ 0.90 per step (time
    constant ≈ 10 steps = 2 s at δt = 0.2 s), which smooths the finite-difference
    velocity without lagging the Gauss–Markov current (correlation time ≈ 100 steps).
    """

    lambda_c: float = 0.999
    K_c: float = 0.1

    def __post_init__(self) -> None:
        check(0 < self.lambda_c < 1, "lambda_c", f"must be in (0, 1) (got {self.lambda_c})")
        check(self.K_c > 0, "K_c", f"must be > 0 (got {self.K_c})")
        a, b = self.lambda_c * (self.K_c - 1.0), (1.0 - self.lambda_c) * self.K_c
        roots = np.roots([1.0, a, b])  # characteristic polynomial of Eq. 16 (2nd order)
        check(  # across fields: last (see rhc_toolbox.config.scenario.parse_named_table)
            bool(np.all(np.abs(roots) < 1.0)),
            "K_c",
            f"with lambda_c = {self.lambda_c} the observer is unstable: the roots of "
            f"z² + λ(K_c − 1)z + (1 − λ)K_c lie outside the unit circle (got K_c = {self.K_c})",
            related=("lambda_c",),
        )


POSITION_STD_FLOOR = 1e-3
"""m: the Kalman filter's R floor when ``measurement.position_std`` is 0 (noise-free)."""


MAX_NOISE_ENTRY = 1e6
"""The largest entry of an explicit Kalman ``Q`` or ``R`` (m², (m/s)²): a variance of
1e6 is a standard deviation of 1 km; with 1e308 the predicted covariance overflows."""


def _symmetric_positive_definite(values: tuple[float, ...], size: int, field: str) -> None:
    """Check that ``values`` (``size`` diagonal or size² row-major entries) are SPD."""
    check(
        len(values) in (0, size, size * size),
        field,
        f"must have {size} (diagonal) or {size * size} (row-major) entries, or be empty "
        f"to derive it from the scenario (got {len(values)})",
    )
    if not values:
        return
    largest = max(abs(v) for v in values)
    check(
        largest <= MAX_NOISE_ENTRY,
        field,
        f"entries must be within ±{MAX_NOISE_ENTRY:g}, a standard deviation of 1 km "
        "(or 1 km/s) per step: the filter's covariance arithmetic loses the measurements "
        f"beyond it (got {largest:g})",
    )
    matrix = np.diag(values) if len(values) == size else np.reshape(values, (size, size))
    check(bool(np.allclose(matrix, matrix.T)), field, "must be symmetric")
    check(
        bool(np.all(np.linalg.eigvalsh(matrix) > 0)),
        field,
        f"must be positive definite (eigenvalues {np.linalg.eigvalsh(matrix).round(12).tolist()})",
    )


@dataclass(frozen=True)
class KalmanOptions:
    """Options of the filterpy Kalman current estimator (state [x, y, V_x, V_y]).

    Attributes
    ----------
    mean_reversion
        Use the Gauss–Markov mean reversion V_{k+1} = F_V V_k + (I − F_V)V̄ with the
        band's centre V̄ (``current.speed`` at ``current.direction_deg``, known to every
        vehicle) as a known input; false: a random walk (F_V = I).
    position_std_floor
        R floor (m) used when ``measurement.position_std`` is 0: R = max(std, floor)² I.
    initial_current_std
        Prior standard deviation (m/s) of each current component around V̄.
    Q
        Explicit process noise (4 diagonal or 16 row-major entries, SPD); empty:
        derived from the scenario's Gauss–Markov σ's.
    R
        Explicit measurement noise (2 diagonal or 4 row-major entries, SPD); empty:
        position_std² I with the floor.
    """

    mean_reversion: bool = True
    position_std_floor: float = POSITION_STD_FLOOR
    initial_current_std: float = 0.3
    Q: tuple[float, ...] = ()
    R: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        check(
            0 < self.position_std_floor <= 1e3,
            "position_std_floor",
            f"must be in (0, 1e3] m (got {self.position_std_floor})",
        )
        check(
            0 < self.initial_current_std <= 10,
            "initial_current_std",
            f"must be in (0, 10] m/s, beyond any ocean current (got {self.initial_current_std})",
        )
        _symmetric_positive_definite(self.Q, 4, "Q")
        _symmetric_positive_definite(self.R, 2, "R")
