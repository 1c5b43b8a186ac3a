"""Performance harness behind ``rhc-toolbox bench`` (DESIGN.md §6; never a timed test).

For every backend and horizon M it runs the paper scenario in closed loop and reports
per-vehicle solve times (median, p95) and, where a backend records them, the median of
each component (the paper's Fig. 9). It also reports the wall time of the full paper
run with smc-pso at M = 10 and how its control steps compare with the sum of its solve
times (``run_vs_solves``: the loop's own work), the resident-memory growth over many
consecutive solves, and — when pyswarms is installed — pyswarms' GlobalBestPSO on the
same cost and swarm size as a reference ratio.

**The limit.** For every row it also times a plain scalar C loop (``bench_limit.c``,
shipped beside the swarm driver in :mod:`rhc_toolbox.solvers`), compiled with the
backends' compiler and flags (:mod:`rhc_toolbox.control.codegen`), that does a solve's
work and nothing else: the backend's generated swarm cost function of the same problem
called (L_max + 1)·particles times and, for smc-pso, its generated Alg. 2 candidate
function (:func:`~rhc_toolbox.solvers.smc.penultimate_function`) called
candidates·rounds + particles times (the rounds' candidate rollouts and the Eq. 19 last
input) — no PSO update, no resampling, no collision repair, no Python. Each row reports
``limit_ms`` and ``vs_limit`` = median solve time / limit (ipopt is set against the pso
loop of the same M). :func:`limit_loop` measures one loop, right after the row's
closed-loop run (:func:`with_limit`), so a shared machine's load moves both alike.

**Paired.** Because separate closed-loop runs of a shared machine differ by tens of
percent, ``paired`` (:func:`bench_paired`) also times pso and smc-pso alternately on the
same snapshots of the paper run, interleaved with their limit loops: the steadier
smc-pso/pso and solve/limit ratios.

**Every backend** (:func:`bench_backends`): all backends timed alternately on the same
snapshots, with the rollout steps each samples per second and its time relative to pso
(and, for the gradient backends, to ipopt) in the same run.

**Vehicles** (:func:`bench_vehicles`): safe-pso against smc-pso on the same snapshots
for N = 4, 7 and 16 vehicles of the paper scenario with generated patterns (issue 33's
fairness cell: safe-pso's clearance term grows with the neighbours).

**Forecast** (:func:`bench_forecast`): the per-solve time with a ``[forecast]`` (the
field sampled along the predicted trajectory) against the paper's constant-current
prediction, on the same snapshots, alternately, for smc-pso and ipopt.
"""

from __future__ import annotations

import ctypes
import dataclasses
import logging
import os
import platform
import statistics
import time
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from rhc_toolbox import solvers
from rhc_toolbox.config import registry
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.cbuffers import c_pointer, check_status, status_defines
from rhc_toolbox.control.codegen import compile_library, find_compiler
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.control.simd import UnsupportedOperationError, lane_source, lane_width
from rhc_toolbox.progress import track
from rhc_toolbox.scenarios import load_scenario
from rhc_toolbox.sim.fleet import initial_snapshot
from rhc_toolbox.sim.loop import simulate
from rhc_toolbox.solvers.base import FloatArray
from rhc_toolbox.solvers.swarm import SwarmBackend, function_sizes, uniform_particles

DEFAULT_HORIZONS = (10, 15, 20, 25, 30)
DEFAULT_BACKENDS = solvers.available()
"""Every registered backend, the IPOPT reference included."""
SWARM_BACKENDS = ("pso", "rhpso", "smc-pso")
"""Backends with a limit loop of their own; the others are set against pso's."""


class LimitLoop:
    """The compiled limit loop of one swarm backend's solve, built once, timed on demand.

    The loop calls the backend's own generated swarm cost Function (``cost`` or
    ``cost_and_count``) (L_max + 1)·particles times and, for smc-pso, the Alg. 2
    candidate Function candidates·smc_iterations + particles times, on random particles
    within the bounds at the scenario's initial snapshot (module docstring). Use
    :meth:`build`, which returns ``None`` for a backend that is not a swarm or when no
    compiler works.
    """

    def __init__(
        self,
        run: Any,
        problem: RHCProblem,
        particles: int,
        cost_calls: int,
        init_calls: int,
        seed: int,
        has_lanes: bool = False,
        lane_init_calls: int = 0,
    ) -> None:
        self._run = run
        self.has_lanes = has_lanes
        self.cost_calls = cost_calls
        self.initialisation_calls = init_calls
        self.lane_calls = (cost_calls // particles) * -(-particles // lane_width())
        self.lane_initialisation_calls = lane_init_calls
        self._Z = uniform_particles(
            particles, problem.lower, problem.upper, np.random.default_rng(seed)
        )
        self._d, self._n_p = problem.n_z, problem.n_p
        self._p = np.zeros(problem.n_p)
        self._sink = np.zeros(1)

    @classmethod
    def build(cls, scenario: Scenario, solver: str, seed: int = 0) -> LimitLoop | None:
        """The limit loop of backend ``solver`` on ``scenario``'s problem."""
        problem = RHCProblem.from_scenario(scenario)
        options = scenario.solver.options_for(solver)
        backend = solvers.make(solver, problem, options)
        if not isinstance(backend, SwarmBackend):
            return None
        functions = backend.functions
        n, L = backend.options.particles, backend.options.generations
        init = functions.initialise
        init_calls = 0 if init is None else options.candidates * options.smc_iterations + n
        defines = [
            status_defines(),
            f"#define LIMIT_COST {functions.cost.name()}",
            f"#define LIMIT_COST_WORK {functions.cost.name()}_work",
            f"#define LIMIT_D {problem.n_z}",
            f"#define LIMIT_NP {problem.n_p}",
            *function_sizes(functions.cost, "LIMIT_COST_SIZES"),
        ]
        if init is not None:
            defines += [
                f"#define LIMIT_INIT {init.name()}",
                f"#define LIMIT_INIT_WORK {init.name()}_work",
                *function_sizes(init, "LIMIT_INIT_SIZES"),
            ]
        lane_init_calls = 0
        try:  # the lane forms the driver uses (rhc_toolbox.control.simd)
            lanes = lane_source(functions.cost, "limit_lane_cost")
            defines += [
                lanes,
                "#define LIMIT_LANE_COST limit_lane_cost",
                f"#define LIMIT_LANE_OUTS {functions.cost.n_out()}",
            ]
        except UnsupportedOperationError:
            lanes = ""
        if lanes and init is not None:
            try:
                defines += [
                    lane_source(init, "limit_lane_init", header=False),
                    "#define LIMIT_LANE_INIT limit_lane_init",
                ]
                W = lane_width()
                lane_init_calls = options.smc_iterations * -(-options.candidates // W)
                lane_init_calls += -(-n // W)
            except UnsupportedOperationError:
                lane_init_calls = init_calls  # the scalar function, in the lane loop too
        limit = resources.files("rhc_toolbox.solvers").joinpath("bench_limit.c").read_text("utf-8")
        library = compile_library(
            [functions.cost, *([init] if init is not None else [])],
            f"rhc_limit_{solver.replace('-', '_')}",
            "\n".join([*defines, limit]),
        )
        if library is None:
            return None
        ptr, c_int = ctypes.c_void_p, ctypes.c_int
        run = library.cdll.rhc_limit_run
        run.argtypes = [c_int, c_int, c_int, c_int, c_int, ptr, ptr, c_int, c_int, ptr, ptr]
        run.restype = c_int
        loop = cls(run, problem, n, (L + 1) * n, init_calls, seed, bool(lanes), lane_init_calls)
        loop._p[:] = problem.pack(initial_snapshot(scenario))
        return loop

    def time(self, reps: int, lanes: bool = False) -> FloatArray:
        """Wall time (s) of each of ``reps`` repetitions of the loop: the scalar limit,
        or with ``lanes`` the lane limit (:attr:`lane_calls` calls of the lane cost
        instead of :attr:`cost_calls` scalar ones)."""
        if lanes and not self.has_lanes:
            raise ValueError("this backend's cost has no lane form")
        if reps < 0:
            raise ValueError(f"LimitLoop.time: reps must be ≥ 0 (got {reps})")
        seconds = np.zeros(reps)
        if lanes:
            calls, init = self.lane_calls, self.lane_initialisation_calls
        else:
            calls, init = self.cost_calls, self.initialisation_calls
        where, d = "LimitLoop.time", self._d
        status = self._run(
            int(lanes), calls, init, len(self._Z), d,
            c_pointer(where, "Z", self._Z, (None, d)),
            c_pointer(where, "p", self._p, (self._n_p,)), self._n_p, reps,
            c_pointer(where, "seconds", seconds, (reps,), writable=True),
            c_pointer(where, "sink", self._sink, (1,), writable=True),
        )  # fmt: skip
        check_status("rhc_limit_run", status)
        return seconds


def limit_loop(scenario: Scenario, solver: str, reps: int, seed: int = 0) -> dict[str, Any] | None:
    """Time the plain C loop of one solve's work for swarm backend ``solver``
    (:class:`LimitLoop`).

    Returns
    -------
    dict or None
        ``ms`` (median of ``reps`` repetitions), ``min_ms``, ``cost_calls``,
        ``initialisation_calls`` and ``reps``; ``None`` for a backend that is not a
        swarm or when no compiler works.
    """
    loop = LimitLoop.build(scenario, solver, seed)
    if loop is None:
        return None
    seconds = loop.time(reps)
    lane = loop.time(reps, lanes=True) if loop.has_lanes else None
    return {
        "ms": 1e3 * float(np.median(seconds)),
        "min_ms": 1e3 * float(seconds.min()),
        "cost_calls": loop.cost_calls,
        "initialisation_calls": loop.initialisation_calls,
        "reps": reps,
        "lane_ms": None if lane is None else 1e3 * float(np.median(lane)),
        "lane_calls": loop.lane_calls if loop.has_lanes else None,
        "lane_initialisation_calls": loop.lane_initialisation_calls if loop.has_lanes else None,
    }


PAIRED = ("pso", "smc-pso")


def bench_paired(scenario: Scenario, snapshots: int, rounds: int) -> dict[str, Any] | None:
    """pso and smc-pso timed alternately on the same snapshots, with their limit loops.

    ``snapshots`` problems are recorded from one closed-loop smc-pso run
    (:func:`~rhc_toolbox.experiments.compare.record_snapshots`); each of ``rounds`` rounds solves
    all of them with each backend in turn (the order alternating between rounds) and
    times a few repetitions of each backend's limit loop, so that the load of a shared
    machine falls on all four alike. Reports the median solve and limit times, each
    backend's ``vs_limit`` and ``smc_pso_vs_pso``; ``None`` without a compiler.
    """
    from rhc_toolbox.experiments.compare import record_snapshots

    snaps = record_snapshots(scenario, snapshots, source="smc-pso", seed=scenario.seed)
    problem = RHCProblem.from_scenario(scenario)
    backends = {
        name: solvers.make(name, problem, scenario.solver.options_for(name)) for name in PAIRED
    }
    loops = {name: LimitLoop.build(scenario, name) for name in PAIRED}
    built = {name: loop for name, loop in loops.items() if loop is not None}
    if len(built) != len(PAIRED):
        return None
    solve_s: dict[str, list[float]] = {name: [] for name in PAIRED}
    limit_s: dict[str, list[float]] = {name: [] for name in PAIRED}
    rng = np.random.default_rng(0)
    reps = max(1, len(snaps) // 5)
    for round_ in range(rounds):
        for name in PAIRED if round_ % 2 == 0 else PAIRED[::-1]:
            for snap in snaps:
                solve_s[name].append(backends[name].solve(snap.params, None, rng).wall_time_s)
            limit_s[name].extend(built[name].time(reps))
    median = {name: 1e3 * statistics.median(solve_s[name]) for name in PAIRED}
    limit = {name: 1e3 * statistics.median(limit_s[name]) for name in PAIRED}
    return {
        "snapshots": len(snaps),
        "rounds": rounds,
        "median_ms": median,
        "limit_ms": limit,
        "vs_limit": {name: median[name] / limit[name] for name in PAIRED},
        "smc_pso_vs_pso": median["smc-pso"] / median["pso"],
    }


def bench_backends(
    scenario: Scenario, snapshots: int, rounds: int, backends: Sequence[str] = DEFAULT_BACKENDS
) -> dict[str, Any]:
    """Every backend timed on the same snapshots, interleaved (issue 23).

    ``snapshots`` problems are recorded from one closed-loop smc-pso run; each of
    ``rounds`` rounds solves all of them with each backend in turn (the order reversed
    every other round), so a shared machine's load falls on all alike. Per backend: the
    median solve time, the median cost evaluations per solve and the sampled rollout
    steps per second (evaluations × M / solve time: every evaluation rolls the model out
    over the horizon; for a gradient backend its objective evaluations, which also carry
    derivatives), and the solve time relative to pso's and, for the gradient backends,
    to ipopt's, both measured in this run.
    """
    from rhc_toolbox.experiments.compare import record_snapshots

    snaps = record_snapshots(scenario, snapshots, source="smc-pso", seed=scenario.seed)
    problem = RHCProblem.from_scenario(scenario)
    built = {
        name: solvers.make(name, problem, scenario.solver.options_for(name)) for name in backends
    }
    seconds: dict[str, list[float]] = {name: [] for name in backends}
    evaluations: dict[str, list[int]] = {name: [] for name in backends}
    for round_ in range(rounds):
        order = list(backends) if round_ % 2 == 0 else list(backends)[::-1]
        for name in order:
            for i, snap in enumerate(snaps):
                rng = np.random.default_rng([round_, i])
                result = built[name].solve(snap.params, snap.warm_start, rng)
                seconds[name].append(result.wall_time_s)
                evaluations[name].append(result.evaluations)
    M = problem.horizon
    rows: list[dict[str, Any]] = []
    for name in backends:
        median_s = statistics.median(seconds[name])
        evals = statistics.median(evaluations[name])
        rows.append(
            {
                "solver": name,
                "median_ms": 1e3 * median_s,
                "evaluations": evals,
                "rollout_steps_per_s": evals * M / median_s,
            }
        )
    base = {r["solver"]: r["median_ms"] for r in rows}
    for r in rows:
        r["vs_pso"] = r["median_ms"] / base["pso"] if "pso" in base else None
        gradient = not registry.backend(r["solver"]).stochastic
        r["vs_ipopt"] = r["median_ms"] / base["ipopt"] if gradient and "ipopt" in base else None
    return {"snapshots": len(snaps), "rounds": rounds, "horizon": M, "rows": rows}


VEHICLE_COUNTS = (4, 7, 16)
"""The swarm sizes of :func:`bench_vehicles`."""
VEHICLE_BACKENDS = ("smc-pso", "safe-pso")
"""The backends :func:`bench_vehicles` compares (the second's time over the first's)."""


def generated_paper_square(count: int, **overrides: Any) -> Scenario:
    """The paper scenario with ``count`` vehicles in generated patterns: single file
    (P1), line abreast (P2) and a grid (P3), 3 m apart, a chain graph with every vehicle
    seeing the reference, starting 4 m behind P1 (:mod:`rhc_toolbox.config.layout`)."""
    spacing = 3.0
    return load_scenario(
        "paper-square",
        **{
            "vehicles.count": count,
            "formation.patterns.P1": {"shape": "column", "spacing": spacing},
            "formation.patterns.P2": {"shape": "line", "spacing": spacing},
            "formation.patterns.P3": {"shape": "grid", "spacing": spacing},
            "vehicles.initial": {"pattern": "P1", "behind": 4.0},
            "formation.graph": {"kind": "chain", "reference": "all"},
            **overrides,
        },
    )


def bench_vehicles(
    snapshots: int,
    rounds: int,
    counts: Sequence[int] = VEHICLE_COUNTS,
    duration: float | None = None,
) -> list[dict[str, Any]]:
    """safe-pso's solve time against smc-pso's as the swarm grows, on identical problems.

    For each N of ``counts``, :func:`bench_backends` times both on the same
    ``snapshots`` problems of one closed-loop smc-pso run of
    :func:`generated_paper_square` (``duration`` shortens it: quick mode), ``rounds``
    times, interleaved. Both run as configured: safe-pso keeps its plan
    (``keep_plan``), smc-pso runs cold, as in the paper scenario.

    Returns
    -------
    list of dict
        Per N: ``vehicles``, ``others`` (the other vehicles in each vehicle's problem),
        ``smc_pso_ms``, ``safe_pso_ms`` (median per-vehicle solve) and ``ratio`` =
        safe-pso / smc-pso, measured in the same run.
    """
    out = []
    for count in counts:
        scenario = generated_paper_square(
            count, **({"duration": duration} if duration is not None else {})
        )
        timed = bench_backends(scenario, snapshots, rounds, VEHICLE_BACKENDS)
        median = {r["solver"]: r["median_ms"] for r in timed["rows"]}
        first, second = VEHICLE_BACKENDS
        out.append(
            {
                "vehicles": count,
                "others": RHCProblem.from_scenario(scenario).settings.n_others,
                "smc_pso_ms": median[first],
                "safe_pso_ms": median[second],
                "ratio": median[second] / median[first],
            }
        )
    return out


FORECAST_CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "vortex, perfect": ("forecast-vortex", {"forecast.kind": "truth"}),
    "gyre, perfect": ("forecast-gyre", {"forecast.kind": "truth"}),
    "gyre, with error": (
        "forecast-gyre",
        {"forecast.kind": "truth", "forecast.amplitude": 0.7, "forecast.error_speed": 0.05},
    ),
}
"""The forecast bench's cases: a bundled forecast study (its base scenario and fixed
overrides: the field) and the overrides that add the forecast."""


def bench_forecast(
    snapshots: int,
    rounds: int,
    solvers_: Sequence[str] = ("smc-pso", "ipopt"),
    cases: Sequence[str] = tuple(FORECAST_CASES),
    duration: float | None = None,
) -> list[dict[str, Any]]:
    """Per case and backend: the median solve time with the forecast and without it (the
    same snapshots, each solved by both problems alternately; without, V̂_c is the
    forecast plus its correction at the vehicle, held over the horizon), and their ratio.
    ``duration`` shortens the run the snapshots come from (quick mode).
    """
    from rhc_toolbox.experiments.compare import record_snapshots
    from rhc_toolbox.experiments.studyfile import read_study

    rows: list[dict[str, Any]] = []
    for case in cases:
        study_name, overrides = FORECAST_CASES[case]
        study = read_study(study_name)
        shorter = {"duration": duration} if duration else {}
        scenario = load_scenario(study.base, **study.fixed, **overrides, **shorter)
        snaps = record_snapshots(scenario, snapshots, source="smc-pso", seed=scenario.seed)
        with_forecast = RHCProblem.from_scenario(scenario)
        without = RHCProblem(dataclasses.replace(with_forecast.settings, forecast=None))
        held_params = [  # the forecast's value at the vehicle, held over the horizon
            dataclasses.replace(
                snap.params,
                current=with_forecast.current_now(snap.params),
                time=None,
                forecast=None,
            )
            for snap in snaps
        ]
        for name in solvers_:
            options = scenario.solver.options_for(name)
            pair = (
                solvers.make(name, with_forecast, options),
                solvers.make(name, without, options),
            )
            seconds: tuple[list[float], list[float]] = ([], [])
            for round_ in range(rounds):
                for i, (snap, held) in enumerate(zip(snaps, held_params, strict=True)):
                    jobs = ((0, snap.params), (1, held))
                    for which, params in jobs if (round_ + i) % 2 == 0 else jobs[::-1]:
                        rng = np.random.default_rng([round_, i])
                        result = pair[which].solve(params, snap.warm_start, rng)
                        seconds[which].append(result.wall_time_s)
            on, off = (1e3 * statistics.median(t) for t in seconds)
            rows.append(
                {
                    "case": case,
                    "solver": name,
                    "forecast_ms": on,
                    "constant_ms": off,
                    "ratio": on / off,
                    "solves": len(seconds[0]),
                }
            )
    return rows


def machine_info() -> dict[str, Any]:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "casadi": ca.CasadiMeta.version(),
        "numpy": np.__version__,
        "compiler": find_compiler(),
    }


def rss_mb() -> float:
    """Resident set size of this process (MB), from /proc (Linux) or ru_maxrss."""
    statm = Path("/proc/self/statm")
    if statm.exists():
        pages = int(statm.read_text().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def bench_closed_loop(scenario: Scenario, solver: str, horizon: int) -> dict[str, Any]:
    """Per-vehicle solve-time statistics of one closed-loop run at horizon M."""
    run = load_scenario_like(scenario, horizon)
    result = simulate(run, solver=solver, seed=run.seed)
    ms = 1e3 * result.solve_times.ravel()
    return {
        "solver": solver,
        "horizon": horizon,
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "max_ms": float(ms.max()),
        "solves": int(ms.size),
        "components_ms": {k: float(np.median(v)) for k, v in result.components.items()},
        "run_wall_s": result.wall_time_s,
        "run_loop_s": result.loop_time_s,
        "solve_sum_s": float(result.solve_times.sum()),
        "steady_error": result.summary()["steady_error"],
    }


def with_limit(row: dict[str, Any], scenario: Scenario, reps: int) -> dict[str, Any]:
    """``row`` of :func:`bench_closed_loop` with its limit loop, timed right after the run.

    Timed in the same window as the run it is compared with, so that a shared machine's
    changing load moves both alike. Backends other than the swarms are set against the
    pso loop of the same M.
    """
    name = row["solver"] if row["solver"] in SWARM_BACKENDS else "pso"
    limit = limit_loop(load_scenario_like(scenario, row["horizon"]), name, reps)
    return {
        **row,
        "limit": None if limit is None else {"of": name, **limit},
        "limit_ms": None if limit is None else limit["ms"],
        "vs_limit": None if limit is None else row["median_ms"] / limit["ms"],
        "vs_lane_limit": None
        if limit is None or limit["lane_ms"] is None
        else row["median_ms"] / limit["lane_ms"],
    }


def load_scenario_like(scenario: Scenario, horizon: int) -> Scenario:
    """``scenario`` with another horizon (re-validated)."""
    data = scenario.to_dict()
    data["controller"]["horizon"] = horizon
    from rhc_toolbox.scenarios import scenario_from_dict

    return scenario_from_dict(data)


def bench_memory(scenario: Scenario, solver: str, solves: int) -> dict[str, Any]:
    """Resident-memory growth over ``solves`` consecutive solves of one built solver."""
    problem = RHCProblem.from_scenario(scenario)
    backend = solvers.make(solver, problem, scenario.solver.options_for(solver))
    params = initial_snapshot(scenario)
    rng = np.random.default_rng(0)
    for _ in range(50):
        backend.solve(params, None, rng)
    before = rss_mb()
    for _ in range(solves):
        backend.solve(params, None, rng)
    return {
        "solver": solver,
        "solves": solves,
        "rss_before_mb": before,
        "growth_mb": rss_mb() - before,
    }


def bench_pyswarms(scenario: Scenario, repeats: int) -> dict[str, Any] | None:
    """pyswarms' GlobalBestPSO on the same shared cost and swarm size as ``pso``, timed
    alternately with ``pso`` (one solve of each per repeat).

    Two ways of giving pyswarms the cost: ``casadi`` — the problem's CasADi Function
    mapped over the swarm and called with numpy arrays, the ordinary way to use it;
    ``compiled`` — the toolbox's own zero-copy compiled evaluator, which isolates
    pyswarms' optimiser overhead.
    """
    try:
        from pyswarms.single import GlobalBestPSO
    except ImportError:
        return None
    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    problem = RHCProblem.from_scenario(scenario)
    options = scenario.solver.options
    pso = solvers.make("pso", problem, particles=options.particles, generations=options.generations)
    params = initial_snapshot(scenario)
    p = problem.pack(params)
    compiled = pso.evaluator(problem.cost, options.particles)  # type: ignore[attr-defined]
    mapped = problem.cost.map(options.particles)
    objectives = {
        "casadi": lambda X: np.asarray(mapped(X.T, p)).ravel(),
        "compiled": lambda X: compiled(np.ascontiguousarray(X), p),
    }
    rng = np.random.default_rng(0)
    ours: list[float] = []
    theirs: dict[str, list[float]] = {label: [] for label in objectives}
    for _ in range(repeats):  # interleaved, so a shared machine's load falls on all alike
        ours.append(pso.solve(params, None, rng).wall_time_s)
        for label, objective in objectives.items():
            swarm = GlobalBestPSO(
                n_particles=options.particles,
                dimensions=problem.n_z,
                options={"c1": options.c1, "c2": options.c2, "w": options.w_start},
                bounds=(problem.lower, problem.upper),
            )
            start = time.perf_counter()
            swarm.optimize(objective, iters=options.generations, verbose=False)
            theirs[label].append(time.perf_counter() - start)
    report: dict[str, Any] = {"pso_median_ms": 1e3 * statistics.median(ours)}
    for label, times in theirs.items():
        report[f"pyswarms_{label}_median_ms"] = 1e3 * statistics.median(times)
        report[f"speedup_vs_{label}"] = statistics.median(times) / statistics.median(ours)
    return report


def run_bench(
    horizons: Sequence[int] = DEFAULT_HORIZONS,
    backends: Sequence[str] = DEFAULT_BACKENDS,
    quick: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """All measurements as one JSON-ready object (see the module docstring).

    ``quick`` runs 10 s of the scenario instead of 160 s, 100 memory solves instead of
    10,000, 20 limit-loop repetitions instead of 1,000 and 3 pyswarms repeats instead of
    20: a smoke test of the harness.
    """
    scenario = load_scenario("paper-square", **({"duration": 10.0} if quick else {}))
    jobs = [(s, m) for s in backends for m in horizons]
    reps = 20 if quick else 1000  # full: a window of seconds, like the run's
    results = [
        with_limit(bench_closed_loop(scenario, s, m), scenario, reps)
        for s, m in track(jobs, len(jobs), "bench", "run", enabled=progress)
    ]
    headline = next(
        (r for r in results if r["solver"] == "smc-pso" and r["horizon"] == 10),
        None,
    )
    if headline is None:  # the headline run is not among the jobs: measure it on its own
        headline = bench_closed_loop(scenario, "smc-pso", 10)
    full = headline["run_wall_s"]
    out: dict[str, Any] = {
        "machine": machine_info(),
        "quick": quick,
        "scenario_duration_s": scenario.duration,
        "results": results,
        "full_run_s": None if quick else full,
        "run_s": full,
        "run_vs_solves": headline["run_loop_s"] / headline["solve_sum_s"],
        "memory": bench_memory(scenario, "smc-pso", 100 if quick else 10_000),
        "pyswarms": bench_pyswarms(scenario, 3 if quick else 20),
        "paired": bench_paired(scenario, 10 if quick else 50, 2 if quick else 20),
        "backends": bench_backends(scenario, 5 if quick else 50, 1 if quick else 10, backends),
        "vehicles": bench_vehicles(2, 1, counts=(4, 7), duration=2.0)
        if quick
        else bench_vehicles(20, 5),
        "forecast": bench_forecast(3, 1, cases=("vortex, perfect",), duration=4.0)
        if quick
        else bench_forecast(20, 5),
    }
    for row in results:
        if row["horizon"] == 30:
            base = next(r for r in results if r["solver"] == row["solver"] and r["horizon"] == 10)
            row["growth_vs_m10"] = row["median_ms"] / base["median_ms"]
    return out


def format_table(report: dict[str, Any]) -> str:
    """A human-readable summary of :func:`run_bench`'s report."""
    lines = [
        "| solver | M | median (ms) | p95 (ms) | C limit (ms) | × limit "
        "| lane limit (ms) | × lane limit | components, median (ms) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["results"]:
        comps = ", ".join(f"{k} {v:.2f}" for k, v in r["components_ms"].items())
        cells = [
            r["solver"],
            str(r["horizon"]),
            f"{r['median_ms']:.2f}",
            f"{r['p95_ms']:.2f}",
            "—" if r.get("limit_ms") is None else f"{r['limit_ms']:.3f}",
            "—"
            if r.get("vs_limit") is None
            else f"{r['vs_limit']:.2f}" + ("" if r["limit"]["of"] == r["solver"] else " (pso's)"),
            "—" if r.get("vs_lane_limit") is None else f"{r['limit']['lane_ms']:.3f}",
            "—" if r.get("vs_lane_limit") is None else f"{r['vs_lane_limit']:.2f}",
            comps,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        "C limit: the backend's generated cost (and, for smc-pso, Alg. 2 candidate) "
        "function called in a plain scalar C loop as often as in one solve; lane limit: "
        f"the same with the cost's lane form ({lane_width()} particles a call), which the "
        "compiled swarms rank particles with"
    )
    run = report["full_run_s"] if report["full_run_s"] is not None else report["run_s"]
    duration = report["scenario_duration_s"]
    lines.append(
        f"smc-pso closed-loop run ({duration:.0f} s scenario): {run:.1f} s wall; its control "
        f"steps take {report['run_vs_solves']:.2f}x the sum of its solve times"
    )
    paired = report.get("paired")
    if paired:
        parts = ", ".join(
            f"{name} {paired['median_ms'][name]:.2f} ms ({paired['vs_limit'][name]:.2f}x its limit)"
            for name in PAIRED
        )
        lines.append(
            f"paired on {paired['snapshots']} snapshots x {paired['rounds']} rounds: {parts}; "
            f"smc-pso/pso {paired['smc_pso_vs_pso']:.2f}"
        )
    family = report.get("backends")
    if family:
        lines += [
            "",
            f"every backend on the same {family['snapshots']} snapshots x {family['rounds']} "
            f"rounds (M = {family['horizon']}):",
            "",
            "| solver | median solve (ms) | evaluations | rollout steps/s | × pso | × ipopt |",
            "|---|---|---|---|---|---|",
        ]
        for r in family["rows"]:
            lines.append(
                f"| {r['solver']} | {r['median_ms']:.2f} | {r['evaluations']:g} "
                f"| {r['rollout_steps_per_s'] / 1e6:.2f} M "
                f"| {'—' if r['vs_pso'] is None else format(r['vs_pso'], '.2f')} "
                f"| {'—' if r['vs_ipopt'] is None else format(r['vs_ipopt'], '.2f')} |"
            )
        lines.append("")
    vehicles = report.get("vehicles")
    if vehicles:
        lines += [
            "",
            "safe-pso against smc-pso on the same snapshots as the swarm grows "
            "(generated patterns):",
            "",
            "| N | others per problem | smc-pso (ms) | safe-pso (ms) | safe-pso / smc-pso |",
            "|---|---|---|---|---|",
        ]
        for r in vehicles:
            lines.append(
                f"| {r['vehicles']} | {r['others']} | {r['smc_pso_ms']:.2f} "
                f"| {r['safe_pso_ms']:.2f} | {r['ratio']:.2f} |"
            )
        lines.append("")
    forecast = report.get("forecast")
    if forecast:
        lines += [
            "",
            "with a forecast sampled along the prediction vs the held current (same snapshots):",
            "",
            "| case | solver | forecast (ms) | held current (ms) | ratio |",
            "|---|---|---|---|---|",
        ]
        for r in forecast:
            lines.append(
                f"| {r['case']} | {r['solver']} | {r['forecast_ms']:.2f} "
                f"| {r['constant_ms']:.2f} | {r['ratio']:.2f} |"
            )
        lines.append("")
    mem = report["memory"]
    lines.append(f"memory growth over {mem['solves']} smc-pso solves: {mem['growth_mb']:.1f} MB")
    if report["pyswarms"]:
        ps = report["pyswarms"]
        for label in ("casadi", "compiled"):
            lines.append(
                f"pyswarms GlobalBestPSO with the {label} cost "
                f"{ps[f'pyswarms_{label}_median_ms']:.1f} ms vs pso {ps['pso_median_ms']:.2f} ms: "
                f"{ps[f'speedup_vs_{label}']:.1f}x"
            )
    else:
        lines.append("pyswarms not installed: no reference ratio")
    return "\n".join(lines)
