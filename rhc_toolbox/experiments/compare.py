"""Solver-swap comparison on identical states (``rhc-toolbox compare-solvers``).

K snapshots — one vehicle's complete RHC problem at one step (measured pose, desired
horizon, current estimate, the others' broadcast positions) and the warm start it was
given — are recorded from a closed-loop run with a *source* backend. Every chosen
backend then solves every snapshot from exactly the same parameters and warm start,
and each answer is judged by the problem's own CasADi Functions, not by the backend's
internal number:

- ``cost``: the shared cost of Eq. 10, collision penalty included;
- ``tracking_cost``: its smooth part (what IPOPT minimises);
- ``violation_m``: how far the plan comes inside d_safe of a broadcast position
  (max(0, d_safe − min distance), m);
- ``plan_du``, ``plan_domega``: the plan's wobble, Σ_m |u^{m+1} − u^m| and
  Σ_m |ω^{m+1} − ω^m|;
- iterations, cost evaluations, wall time and status.

With budgets (:mod:`rhc_toolbox.experiments.budget`) every backend solves every
snapshot once per budget, its options converted for it; rows carry the budget's label,
the cost gaps are to the best answer of the snapshot under any budget, and
:meth:`Comparison.plot_pareto` draws each backend's median gap against its median solve
time, one point per budget.

A snapshot has *active collision constraints* when a neighbour's broadcast position is
within d_safe (+ ``active_tol``) of the reference solution's (IPOPT's) predicted path,
or IPOPT did not solve it; the headline figure — on how many of the other snapshots
IPOPT's cost is no worse than the best PSO-family backend's — is computed on the
snapshots without.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import types
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from rhc_toolbox import solvers
from rhc_toolbox.config import registry
from rhc_toolbox.config.convert import SeedLike, options_of, seed_value
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.experiments.budget import (
    Budget,
    budget_options,
    check_budget,
    needs_calibration,
    per_iteration_ms,
)
from rhc_toolbox.files import atomic_write_csv
from rhc_toolbox.progress import track
from rhc_toolbox.scenarios import ScenarioLike, as_scenario
from rhc_toolbox.sim.loop import Snapshot, simulate

FloatArray = npt.NDArray[np.float64]
DEFAULT_SOLVERS = registry.names(registry.BACKENDS)
SWARM_FAMILY = frozenset(spec.name for spec in registry.BACKENDS if spec.stochastic)
"""Backends counted as 'PSO' in the headline figure: the registry's stochastic ones."""


@dataclass(frozen=True)
class ComparisonRow:
    """One backend's answer to one snapshot (one CSV row)."""

    snapshot: int
    step: int
    time_s: float
    vehicle: int
    solver: str
    budget: str
    status: str
    cost: float
    tracking_cost: float
    violation_m: float
    min_distance_m: float
    plan_du: float
    plan_domega: float
    iterations: int
    evaluations: int
    solve_ms: float
    collision_active: bool


@dataclass(frozen=True)
class Comparison:
    """All rows of one comparison, with the summaries people ask for."""

    scenario: str
    source: str
    seed: int
    solvers: tuple[str, ...]
    rows: tuple[ComparisonRow, ...]
    options: Mapping[str, Mapping[str, Any]] = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({})
    )
    """The options in force of every built backend, as plain data (under the last budget)."""
    histories: Mapping[int, Mapping[str, FloatArray]] = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({})
    )
    """Every backend's convergence history on every snapshot under the last budget,
    ``{snapshot: {solver: history}}`` (:attr:`SolveDiagnostics.history
    <rhc_toolbox.solvers.SolveDiagnostics>`)."""

    budgets: tuple[str, ...] = ("default",)
    """The budgets' labels, in the order given (``default``: the options as they are)."""
    budget_options: Mapping[str, Mapping[str, Mapping[str, Any]]] = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({})
    )
    """``{budget: {solver: options in force}}`` for every budget."""

    @property
    def snapshots(self) -> int:
        """Number of snapshots compared."""
        return len({r.snapshot for r in self.rows})

    def _budget(self, budget: str | None) -> str:
        if budget is None:
            return self.budgets[-1]
        if budget not in self.budgets:
            raise KeyError(f"budget {budget!r} not compared ({', '.join(self.budgets)})")
        return budget

    def by_snapshot(self, budget: str | None = None) -> dict[int, dict[str, ComparisonRow]]:
        """Rows of one budget (the last given by default) as ``{snapshot: {solver: row}}``."""
        label = self._budget(budget)
        grouped: dict[int, dict[str, ComparisonRow]] = {}
        for r in self.rows:
            if r.budget == label:
                grouped.setdefault(r.snapshot, {})[r.solver] = r
        return grouped

    def best_costs(self) -> dict[int, float]:
        """The best cost found on each snapshot, by any backend under any budget."""
        best: dict[int, float] = {}
        for r in self.rows:
            best[r.snapshot] = min(best.get(r.snapshot, math.inf), r.cost)
        return best

    def ipopt_no_worse(self, tol: float = 1e-6, budget: str | None = None) -> tuple[int, int]:
        """(snapshots where IPOPT's cost ≤ best PSO-family cost + ``tol``, snapshots
        without active collision constraints), under one budget (the last by default).
        Needs ``ipopt`` and a PSO backend."""
        wins = total = 0
        for answers in self.by_snapshot(budget).values():
            swarm = [r.cost for name, r in answers.items() if name in SWARM_FAMILY]
            if "ipopt" not in answers or not swarm:
                continue
            if answers["ipopt"].collision_active:
                continue
            total += 1
            wins += answers["ipopt"].cost <= min(swarm) + tol
        return wins, total

    def solver_summary(self, budget: str | None = None) -> list[dict[str, float | str | int]]:
        """Per backend under one budget (the last by default): median relative cost gap
        to the per-snapshot best (:meth:`best_costs`), worst violation, median
        iterations, evaluations, solve time and plan wobble, ok count."""
        label = self._budget(budget)
        best = self.best_costs()
        out: list[dict[str, float | str | int]] = []
        for name in self.solvers:
            rows = [r for r in self.rows if r.solver == name and r.budget == label]
            gaps = [(r.cost - best[r.snapshot]) / max(abs(best[r.snapshot]), 1e-12) for r in rows]
            out.append(
                {
                    "solver": name,
                    "budget": label,
                    "median_cost_gap": statistics.median(gaps),
                    "best_on": sum(r.cost <= best[r.snapshot] + 1e-9 for r in rows),
                    "max_violation_m": max(r.violation_m for r in rows),
                    "median_iterations": statistics.median(r.iterations for r in rows),
                    "median_evaluations": statistics.median(r.evaluations for r in rows),
                    "median_solve_ms": statistics.median(r.solve_ms for r in rows),
                    "median_plan_du": statistics.median(r.plan_du for r in rows),
                    "median_plan_domega": statistics.median(r.plan_domega for r in rows),
                    "ok": sum(solvers.SolveStatus(r.status).ok for r in rows),
                }
            )
        return out

    def table(self) -> str:
        """A short markdown table per budget plus the headline IPOPT figure."""
        lines: list[str] = []
        n = self.snapshots
        for label in self.budgets:
            if len(self.budgets) > 1 or label != "default":
                lines += ["", f"Budget {label}:", ""] if lines else [f"Budget {label}:", ""]
            lines += [
                "| solver | median cost gap to best | best on | max violation (m) "
                "| median iterations | median evaluations | median solve (ms) "
                "| plan Σ|Δu| | plan Σ|Δω| | ok |",
                "|---|---|---|---|---|---|---|---|---|---|",
            ]
            for s in self.solver_summary(label):
                lines.append(
                    f"| {s['solver']} | {100 * float(s['median_cost_gap']):.2f} % "
                    f"| {s['best_on']}/{n} | {float(s['max_violation_m']):.3f} "
                    f"| {s['median_iterations']:g} | {s['median_evaluations']:g} "
                    f"| {float(s['median_solve_ms']):.2f} | {float(s['median_plan_du']):.2f} "
                    f"| {float(s['median_plan_domega']):.2f} | {s['ok']}/{n} |"
                )
        wins, total = self.ipopt_no_worse()
        if total:
            lines.append("")
            lines.append(
                f"IPOPT cost ≤ best PSO-family cost (+1e-6) on {wins}/{total} snapshots "
                f"without active collision constraints ({100 * wins / total:.1f} %)"
                + (f", budget {self.budgets[-1]}" if len(self.budgets) > 1 else "")
            )
        return "\n".join(lines)

    def pareto(self) -> list[dict[str, float | str | int]]:
        """One point per backend and budget: its :meth:`solver_summary` entry."""
        return [s for label in self.budgets for s in self.solver_summary(label)]

    def plot_pareto(self, floor: float = 1e-6) -> Figure:
        """The Pareto figure: median relative cost gap to the best answer (floored at
        ``floor``, log) against median solve time (log), one point per backend and
        budget, a backend's points joined in the order of the budgets given."""
        fig = Figure(figsize=(7.0, 4.8), layout="constrained")
        ax = fig.subplots()
        points = self.pareto()
        markers = "os^vD<>pPX*h"
        for k, name in enumerate(self.solvers):
            mine = [p for p in points if p["solver"] == name]
            x = [float(p["median_solve_ms"]) for p in mine]
            y = [max(float(p["median_cost_gap"]), floor) for p in mine]
            ax.plot(x, y, marker=markers[k % len(markers)], lw=0.8, label=name)
            for p, xi, yi in zip(mine, x, y, strict=True):
                ax.annotate(
                    str(p["budget"]).split("=")[-1], (xi, yi), fontsize=6,
                    xytext=(3, 3), textcoords="offset points",
                )  # fmt: skip
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median solve time per snapshot (ms)")
        ax.set_ylabel(f"median cost gap to the best answer (floored at {floor:g})")
        ax.set_title(f"{self.scenario}: cost against time at {len(self.budgets)} budgets")
        ax.legend(fontsize=7, ncol=2)
        return fig

    def to_csv(self, path: str | Path) -> Path:
        """Write every row to ``path`` atomically."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        columns = [f.name for f in fields(ComparisonRow)]
        atomic_write_csv(target, (asdict(r) for r in self.rows), columns)
        return target

    def plot(self) -> Figure:
        """Cost relative to the per-snapshot best, and solve times, per backend (under the
        last budget given)."""
        fig = Figure(figsize=(10.0, 4.2), layout="constrained")
        ax_cost, ax_time = fig.subplots(1, 2)
        grouped = self.by_snapshot()
        keys = sorted(grouped)
        for name in self.solvers:
            gap, active = [], []
            for k in keys:
                answers = grouped[k]
                best = min(r.cost for r in answers.values())
                gap.append(answers[name].cost - best)
                active.append(answers[name].collision_active)
            x = np.arange(len(keys))
            ax_cost.plot(x, np.maximum(gap, 1e-9), marker="o", ms=3, lw=0.8, label=name)
            hit = np.flatnonzero(active)
            if hit.size and name == self.solvers[0]:
                ax_cost.scatter(
                    hit, np.full(hit.size, 1e-9), marker="|", color="k", label="collision active"
                )
        ax_cost.set_yscale("log")
        ax_cost.set_xlabel("snapshot")
        ax_cost.set_ylabel("shared cost − best cost (floored at 1e-9)")
        ax_cost.set_title("Cost on identical snapshots")
        ax_cost.legend(fontsize=8)
        last = self.budgets[-1]
        times = [
            [r.solve_ms for r in self.rows if r.solver == name and r.budget == last]
            for name in self.solvers
        ]
        ax_time.boxplot(times)
        ax_time.set_xticks(range(1, len(self.solvers) + 1), list(self.solvers))
        ax_time.set_yscale("log")
        ax_time.set_ylabel("solve time (ms)")
        ax_time.set_title("Per-vehicle solve time")
        fig.suptitle(f"{self.scenario}: snapshots from a {self.source} run (seed {self.seed})")
        return fig

    def plot_convergence(self, snapshot: int = 0) -> Figure:
        """Every backend's convergence history on one snapshot: the swarms' best cost
        after each generation (the shared cost, or pso's search objective) and IPOPT's
        objective per iteration (its smooth tracking cost, collisions as constraints),
        against generations or iterations.

        Raises
        ------
        KeyError
            If ``snapshot`` was not compared.
        """
        if snapshot not in self.histories:
            raise KeyError(f"snapshot {snapshot} not compared (0..{self.snapshots - 1})")
        fig = Figure(figsize=(6.4, 4.2), layout="constrained")
        ax = fig.subplots()
        row = self.by_snapshot().get(snapshot, {})
        positive = True
        for name, history in self.histories[snapshot].items():
            x = np.arange(history.size)
            finite = np.isfinite(history)
            positive &= bool((history[finite] > 0).all())
            ax.plot(x[finite], history[finite], lw=1.2, marker=".", ms=3, label=name)
        if positive:
            ax.set_yscale("log")
        ax.set_xlabel("generation / iteration")
        ax.set_ylabel("best cost so far (swarms) · objective (IPOPT)")
        where = next(iter(row.values()), None)
        at = "" if where is None else f" (step {where.step}, vehicle {where.vehicle + 1})"
        ax.set_title(f"{self.scenario}: convergence on snapshot {snapshot}{at}")
        ax.legend(fontsize=8)
        return fig


def snapshot_steps(total_steps: int, count: int) -> list[int]:
    """``count`` control steps spread evenly over a run of ``total_steps`` (step 0
    excluded: nothing has been broadcast yet)."""
    if count < 1:
        raise ScenarioError("snapshots", f"must be ≥ 1 (got {count})")
    if count > total_steps - 1:
        raise ScenarioError(
            "snapshots", f"must be ≤ {total_steps - 1} for this scenario (got {count})"
        )
    return [int(k) for k in np.linspace(1, total_steps - 1, count).round()]


def repeated(items: Sequence[str]) -> str | None:
    """The first item of ``items`` that occurs earlier too, or None."""
    seen: set[str] = set()
    for item in items:
        if item in seen:
            return item
        seen.add(item)
    return None


def check_budgets(
    scenario: Scenario,
    solver_names: Sequence[str],
    budgets: Sequence[Budget],
    field: str = "budget",
) -> None:
    """Refuse, before anything is recorded or built, a budget given twice or one that a
    backend in ``solver_names`` cannot spend (:func:`~rhc_toolbox.experiments.budget.
    check_budget`: an evaluation budget outside its range; a time budget is checked for
    its range when it is made).

    Parameters
    ----------
    scenario
        The validated scenario (its ``[solver]`` table and horizon).
    solver_names
        The backends to compare.
    budgets
        The budgets.
    field
        The field an error names (``--budget`` from the CLI).

    Raises
    ------
    ScenarioError
        For ``field``, naming the budget and, for one out of range, the backend.
    """
    twice = repeated([b.label for b in budgets])
    if twice is not None:
        raise ScenarioError(field, f"{twice} is given twice; give each budget once")
    n_z = 2 * scenario.controller.horizon  # RHCProblem.n_z, without building it
    for budget in budgets:
        for name in solver_names:
            check_budget(name, scenario.solver.options_for(name), budget, n_z, field)


def record_snapshots(
    scenario: ScenarioLike,
    count: int,
    source: str = "smc-pso",
    seed: SeedLike | None = None,
    progress: bool = False,
) -> list[Snapshot]:
    """Run ``scenario`` with ``source`` and keep ``count`` snapshots, cycling over the
    vehicles (snapshot i is vehicle i mod N at the i-th of ``count`` evenly spread steps).

    ``scenario`` may be a bundled name or a file path
    (:func:`~rhc_toolbox.scenarios.as_scenario`)."""
    scenario = as_scenario(scenario)
    steps = snapshot_steps(scenario.steps, count)
    result = simulate(scenario, solver=source, seed=seed, progress=progress, snapshot_steps=steps)
    table = {(s.step, s.vehicle): s for s in result.snapshots}
    N = scenario.vehicles.count
    return [table[(k, i % N)] for i, k in enumerate(steps)]


def plan_wobble(problem: RHCProblem, z: npt.ArrayLike) -> tuple[float, float]:
    """(Σ_m |u^{m+1} − u^m|, Σ_m |ω^{m+1} − ω^m|) of plan ``z`` (2M,)."""
    inputs = problem.split(z)
    total = np.abs(np.diff(inputs, axis=0)).sum(axis=0)
    return float(total[0]), float(total[1])


def _judge(
    problem: RHCProblem, snapshot: Snapshot, z: np.ndarray
) -> tuple[float, float, float, float]:
    """(cost, tracking cost, violation, min distance) of plan ``z`` on ``snapshot``."""
    p = problem.pack(snapshot.params)
    eta = problem.trajectory(z, p)[1:, :2]
    others = snapshot.params.others[:, 1:, :]
    distance = float(np.linalg.norm(others - eta[None], axis=2).min()) if others.size else math.inf
    d_safe = problem.settings.d_safe
    return (
        problem.evaluate_cost(z, p),
        float(problem.tracking_cost(z, p)),
        max(0.0, d_safe - distance),
        distance,
    )


def compare_solvers(
    scenario: ScenarioLike,
    solver_names: str | Sequence[str] = DEFAULT_SOLVERS,
    snapshots: int = 50,
    source: str = "smc-pso",
    seed: SeedLike | None = None,
    active_tol: float = 1e-2,
    progress: bool = False,
    budgets: Sequence[Budget] = (),
) -> Comparison:
    """Solve the same recorded snapshots with every backend in ``solver_names``.

    Parameters
    ----------
    scenario
        The scenario to record from (or a bundled name or a file path:
        :func:`~rhc_toolbox.scenarios.as_scenario`); every backend gets the keys of its
        whole ``[solver]`` table that apply to it (defaults for the others).
    solver_names
        Registered backends to compare (one name as a string is one backend).
    snapshots
        K, the number of snapshots (spread evenly over the run, cycling vehicles).
    source
        The backend that drives the recording run.
    seed
        Seed of the recording run, an integer in 0..2**64 - 1 (the scenario's by default); snapshot
        i is solved by every stochastic backend with ``default_rng([seed, i])``.
    active_tol
        Distance (m) beyond d_safe within which a collision constraint counts as active.
    progress
        Show progress bars.
    budgets
        Budgets to compare every backend at, each converted into its options
        (:mod:`rhc_toolbox.experiments.budget`); none: the options as they are.

    Returns
    -------
    Comparison
        One row per (snapshot, backend).

    Raises
    ------
    ScenarioError
        Before anything is built or recorded: an unknown or repeated backend, an invalid
        scenario, seed or snapshot count, a repeated budget or one a backend cannot
        spend (:func:`check_budgets`).
    """
    if isinstance(solver_names, str):
        solver_names = (solver_names,)
    unknown = [n for n in (*solver_names, source) if n not in solvers.available()]
    if unknown:
        raise ScenarioError(
            "solvers", f"unknown solver {unknown[0]!r}; available: {', '.join(solvers.available())}"
        )
    if not solver_names:
        raise ScenarioError("solvers", "name at least one backend")
    twice = repeated(solver_names)
    if twice is not None:
        raise ScenarioError("solvers", f"{twice!r} is named twice; name each backend once")
    scenario = as_scenario(scenario)
    for name in (source, *solver_names):  # every backend's options, before any is built
        scenario.solver.options_for(name)
    seed = scenario.seed if seed is None else seed_value(seed)
    snapshot_steps(scenario.steps, snapshots)
    check_budgets(scenario, solver_names, budgets)
    recorded = record_snapshots(scenario, snapshots, source, seed, progress)
    problem = RHCProblem.from_scenario(scenario)
    defaults = {name: scenario.solver.options_for(name) for name in solver_names}
    plans: list[tuple[str, dict[str, Any]]] = []
    for budget in budgets:  # every budget's options, before the long work
        per = {
            name: per_iteration_ms(name, problem, defaults[name], recorded, seed)
            if needs_calibration(name, defaults[name], budget)
            else math.nan
            for name in solver_names
        }
        plans.append(
            (
                budget.label,
                {
                    name: budget_options(
                        name, defaults[name], budget, problem, per[name], clamp=True
                    )
                    for name in solver_names
                },
            )
        )
    if not plans:
        plans = [("default", defaults)]
    d_safe = problem.settings.d_safe
    rows: list[ComparisonRow] = []
    histories: dict[int, Mapping[str, FloatArray]] = {}
    options: dict[str, Any] = {}
    for label, chosen in plans:
        backends = {name: solvers.make(name, problem, chosen[name]) for name in solver_names}
        options[label] = {name: options_of(backend) for name, backend in backends.items()}
        histories = {}
        title = f"compare {scenario.name}" + ("" if label == "default" else f" ({label})")
        for i, snap in enumerate(
            track(recorded, len(recorded), title, "snapshot", enabled=progress)
        ):
            answers = {
                name: backend.solve(
                    snap.params, snap.warm_start, np.random.default_rng([seed, i]), diagnostics=True
                )
                for name, backend in backends.items()
            }
            histories[i] = types.MappingProxyType(
                {
                    name: r.diagnostics.history if r.diagnostics is not None else np.zeros(0)
                    for name, r in answers.items()
                }
            )
            judged = {name: _judge(problem, snap, r.z) for name, r in answers.items()}
            if "ipopt" in answers:
                ref = answers["ipopt"]
                active = (not ref.status.ok) or judged["ipopt"][3] <= d_safe + active_tol
            else:
                active = min(j[3] for j in judged.values()) <= d_safe + active_tol
            for name, r in answers.items():
                cost, tracking, violation, distance = judged[name]
                du, domega = plan_wobble(problem, r.z)
                rows.append(
                    ComparisonRow(
                        snapshot=i,
                        step=snap.step,
                        time_s=snap.step * scenario.controller.dt,
                        vehicle=snap.vehicle,
                        solver=name,
                        budget=label,
                        status=r.status.value,
                        cost=cost,
                        tracking_cost=tracking,
                        violation_m=violation,
                        min_distance_m=distance,
                        plan_du=du,
                        plan_domega=domega,
                        iterations=r.iterations,
                        evaluations=r.evaluations,
                        solve_ms=1e3 * r.wall_time_s,
                        collision_active=active,
                    )
                )
    return Comparison(
        scenario.name,
        source,
        seed,
        tuple(solver_names),
        tuple(rows),
        types.MappingProxyType(options[plans[-1][0]]),
        types.MappingProxyType(histories),
        tuple(label for label, _ in plans),
        types.MappingProxyType(options),
    )
