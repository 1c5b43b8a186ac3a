"""Performance harness behind ``rhc-toolbox bench`` (DESIGN.md §6; never a timed test).

For every backend and horizon M it runs the paper scenario in closed loop and reports
per-vehicle solve times (median, p95) and, where a backend records them, the median of
each component (the paper's Fig. 9). It also reports the wall time of the full paper
run with smc-pso at M = 10, the resident-memory growth over many consecutive solves,
and — when pyswarms is installed — pyswarms' GlobalBestPSO on the same cost and swarm
size as a reference ratio.
"""

from __future__ import annotations

import logging
import os
import platform
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from tqdm import tqdm

from rhc_toolbox import solvers
from rhc_toolbox.codegen import find_compiler
from rhc_toolbox.problem import RHCProblem
from rhc_toolbox.scenario import Scenario
from rhc_toolbox.scenarios import load_scenario
from rhc_toolbox.simulate import initial_snapshot, simulate

DEFAULT_HORIZONS = (10, 15, 20, 25, 30)
DEFAULT_BACKENDS = solvers.available()
"""Every registered backend, the IPOPT reference included."""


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
        "steady_error": result.summary()["steady_error"],
    }


def load_scenario_like(scenario: Scenario, horizon: int) -> Scenario:
    """``scenario`` with another horizon (re-validated)."""
    data = scenario.to_dict()
    data["controller"]["horizon"] = horizon
    from rhc_toolbox.scenario import scenario_from_dict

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
    """pyswarms' GlobalBestPSO on the same shared cost and swarm size as ``pso``.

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
    ours = [pso.solve(params, None, rng).wall_time_s for _ in range(repeats)]
    report: dict[str, Any] = {"pso_median_ms": 1e3 * statistics.median(ours)}
    for label, objective in objectives.items():
        theirs = []
        for _ in range(repeats):
            swarm = GlobalBestPSO(
                n_particles=options.particles,
                dimensions=problem.n_z,
                options={"c1": options.c1, "c2": options.c2, "w": options.w_start},
                bounds=(problem.lower, problem.upper),
            )
            start = time.perf_counter()
            swarm.optimize(objective, iters=options.generations, verbose=False)
            theirs.append(time.perf_counter() - start)
        report[f"pyswarms_{label}_median_ms"] = 1e3 * statistics.median(theirs)
        report[f"speedup_vs_{label}"] = statistics.median(theirs) / statistics.median(ours)
    return report


def run_bench(
    horizons: Sequence[int] = DEFAULT_HORIZONS,
    backends: Sequence[str] = DEFAULT_BACKENDS,
    quick: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """All measurements as one JSON-ready object (see the module docstring).

    ``quick`` runs 10 s of the scenario instead of 160 s, 100 memory solves instead of
    1,000 and 3 pyswarms repeats instead of 20: a smoke test of the harness.
    """
    scenario = load_scenario("paper-square", **({"duration": 10.0} if quick else {}))
    jobs = [(s, m) for s in backends for m in horizons]
    results = [
        bench_closed_loop(scenario, s, m)
        for s, m in tqdm(jobs, desc="bench", disable=not progress, unit="run")
    ]
    full = next(
        (r["run_wall_s"] for r in results if r["solver"] == "smc-pso" and r["horizon"] == 10),
        None,
    )
    if full is None:  # the headline run is not among the jobs: measure it on its own
        full = bench_closed_loop(scenario, "smc-pso", 10)["run_wall_s"]
    out: dict[str, Any] = {
        "machine": machine_info(),
        "quick": quick,
        "scenario_duration_s": scenario.duration,
        "results": results,
        "full_run_s": None if quick else full,
        "run_s": full,
        "memory": bench_memory(scenario, "smc-pso", 100 if quick else 1000),
        "pyswarms": bench_pyswarms(scenario, 3 if quick else 20),
    }
    for row in results:
        if row["horizon"] == 30:
            base = next(r for r in results if r["solver"] == row["solver"] and r["horizon"] == 10)
            row["growth_vs_m10"] = row["median_ms"] / base["median_ms"]
    return out


def format_table(report: dict[str, Any]) -> str:
    """A human-readable summary of :func:`run_bench`'s report."""
    lines = [
        "| solver | M | median (ms) | p95 (ms) | components, median (ms) |",
        "|---|---|---|---|---|",
    ]
    for r in report["results"]:
        comps = ", ".join(f"{k} {v:.2f}" for k, v in r["components_ms"].items())
        cells = [
            r["solver"],
            str(r["horizon"]),
            f"{r['median_ms']:.2f}",
            f"{r['p95_ms']:.2f}",
            comps,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    run = report["full_run_s"] if report["full_run_s"] is not None else report["run_s"]
    duration = report["scenario_duration_s"]
    lines.append(f"smc-pso closed-loop run ({duration:.0f} s scenario): {run:.1f} s wall")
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
