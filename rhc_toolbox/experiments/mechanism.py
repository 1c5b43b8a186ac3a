"""``report.md`` of the ``mechanism`` study: why the paper's method collides.

The study (``scenarios/studies/mechanism.toml``) runs every cell with the solvers'
diagnostics and paired seeds. Its cells are told apart by their labels: the
switch-window audit's six methods (smc-pso, SMC only, repair only, rhpso, pso on the
shared cost, pso on the tracking cost — the paper's conventional PSO), a
``repair_margin`` sweep, a ``kernel_sigma`` sweep of Alg. 2 and a collision-penalty
sweep. From the stored runs this module measures, per run,

- in the **switch window** [t_s − :data:`LEAD_S`, t_s + :data:`TAIL_S`) around the first
  pattern switch t_s: the applied plans (vehicle-steps), those on d_safe (slack within
  :data:`~rhc_toolbox.sim.result.ON_D_SAFE` of the repair's target, d_safe +
  ``repair_margin``), those with a close step, those that came out of a repair, and the
  initial-swarm statistics;
- per **collision event**: whether it starts in the switch window, whether the pair
  swapped sides across the window (the dot product of their relative positions at the
  window's start and end is negative: they passed each other), and how long before it
  either vehicle's applied plan first predicted a close step (within
  :data:`LOOKBACK_S`), or whether one lay on d_safe;
- over the whole run: N_co (each event once, DESIGN.md §3) and Alg. 3's repair counts
  by intrusion depth.

:func:`write_mechanism_report` turns them into ``report.md`` with a figure per part and
a verdict on each finding the study was built to check, by a rule the report states.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.experiments.runs import CellRuns, StudyResult, Traces
from rhc_toolbox.experiments.stats import (
    ALPHA,
    PairedRateContrast,
    Rate,
    compare_paired,
    compare_paired_rates,
    detectable_rates,
    holm,
    holm_adjusted,
    minimum_detectable,
    verdict,
)
from rhc_toolbox.experiments.study_report import QUICK
from rhc_toolbox.experiments.tables import format_value
from rhc_toolbox.files import atomic_write
from rhc_toolbox.plots.mechanism import (
    plot_audit,
    plot_penalty_sweep,
    plot_repair_reach,
    plot_smc_diversity,
)
from rhc_toolbox.plots.style import mark_titles, save_png
from rhc_toolbox.sim.result import ON_D_SAFE
from rhc_toolbox.solvers.base import DEPTH_EDGES

FloatArray = npt.NDArray[np.float64]

LEAD_S = 5.0
"""The switch window starts this long (s) before the first pattern switch."""
TAIL_S = 15.0
"""… and ends this long after it."""
LOOKBACK_S = 10.0
"""How far before a collision (s) the audit looks for a plan that predicted it."""
CONTESTED_M = 1.0
"""A solve in the switch window is *contested* when its applied plan passes within
d_safe + this (m) of another vehicle's broadcast (slack below it): the initial-swarm
statistics are taken over those solves, where a neighbour is in the way."""

DEFAULTS: Mapping[str, Any] = {
    "solver.objective": "shared",
    "solver.smc_iterations": 3,
    "solver.repair": True,
    "solver.kernel_sigma": 0.5,
    "solver.repair_margin": 1e-6,
    "controller.collision_penalty": 50.0,
}
"""The labels of the paper's settings; a cell's label differs from them in what its part
of the study varies."""

AUDIT: Mapping[str, Mapping[str, Any]] = {
    "smc-pso": {"solver.name": "smc-pso"},
    "SMC only": {"solver.name": "smc-pso", "solver.repair": False},
    "repair only": {"solver.name": "smc-pso", "solver.smc_iterations": 0},
    "rhpso": {"solver.name": "rhpso"},
    "pso (shared)": {"solver.name": "pso"},
    "pso (tracking)": {"solver.name": "pso", "solver.objective": "tracking"},
}
"""The switch-window audit's methods: label → what differs from :data:`DEFAULTS`."""


INITIAL_STATS = ("initial_close_share", "initial_spread", "initial_u0_std", "initial_omega0_std")
"""The initial-swarm diagnostics the audit reads (``result.npz`` / the study's traces)."""


@dataclass(frozen=True)
class EventAudit:
    """One collision event of a run, as the audit sees it."""

    start: float
    in_window: bool
    swapped: bool
    lead_s: float | None
    """Time from the first applied plan of either vehicle with a close step (within
    :data:`LOOKBACK_S` before the event) to the event; None when no plan predicted it."""
    on_d_safe_before: bool
    """Whether either vehicle applied a plan on d_safe within :data:`LOOKBACK_S` before."""


@dataclass(frozen=True)
class RunAudit:
    """One run's numbers (see the module docstring)."""

    n_co: int
    plans: int
    on_d_safe: int
    close: int
    repaired: int
    initial: Mapping[str, float]
    events: tuple[EventAudit, ...]
    repaired_du0: FloatArray
    repaired_domega0: FloatArray
    attempted_by_depth: npt.NDArray[np.int64] | None
    applied_by_depth: npt.NDArray[np.int64] | None
    errors: FloatArray


def switch_time(scenario: Any) -> float:
    """The first pattern switch t_s of a scenario (its end when it has none)."""
    schedule = scenario.formation.schedule
    return float(schedule[1].start) if len(schedule) > 1 else float(scenario.duration)


def audit_run(summary: Mapping[str, Any], traces: Traces, scenario: Any) -> RunAudit:
    """The audit of one stored run with diagnostics (``summary`` and ``traces`` as the
    study stored them, ``scenario`` its cell's)."""
    t_s = switch_time(scenario)
    window = (t_s - LEAD_S, t_s + TAIL_S)
    time = np.asarray(traces["time"], dtype=np.float64)
    steps = time[:-1]  # the time each plan was applied
    inside = (steps >= window[0]) & (steps < window[1])
    slack = np.asarray(traces["plan_slack"], dtype=np.float64)
    close = np.asarray(traces["close_steps"]) > 0
    margin = float(getattr(scenario.solver.options, "repair_margin", 1e-6))
    on = np.abs(slack - margin) < ON_D_SAFE
    repaired = np.asarray(traces["best_repaired"]) == 1
    states = np.asarray(traces["states"], dtype=np.float64)
    first = int(np.searchsorted(time, window[0]))
    last = min(int(np.searchsorted(time, window[1])), time.size - 1)
    events = []
    for event in summary.get("collision_events", []):
        a, b = (int(v) - 1 for v in event["pair"])
        start = float(event["start"])
        before = (steps >= start - LOOKBACK_S) & (steps < start)
        either = close[:, a] | close[:, b]
        hits = np.flatnonzero(before & either)
        lead = float(start - steps[hits[0]]) if hits.size else None
        rel_start = states[first, b, :2] - states[first, a, :2]
        rel_end = states[last, b, :2] - states[last, a, :2]
        events.append(
            EventAudit(
                start=start,
                in_window=window[0] <= start < window[1],
                swapped=bool(float(rel_start @ rel_end) < 0),
                lead_s=lead,
                on_d_safe_before=bool((before & (on[:, a] | on[:, b])).any()),
            )
        )
    contested = inside[:, None] & (slack < CONTESTED_M)
    initial = {
        name: float(np.nanmedian(traces[name][contested]))
        for name in INITIAL_STATS
        if np.isfinite(traces[name][contested]).any()
    }
    repairs = (summary.get("diagnostics") or {}).get("repairs")
    return RunAudit(
        n_co=int(sum(summary.get("collisions_per_window", []))),
        plans=int(inside.sum() * close.shape[1]),
        on_d_safe=int(on[inside].sum()),
        close=int(close[inside].sum()),
        repaired=int(repaired[inside].sum()),
        initial=initial,
        events=tuple(events),
        repaired_du0=np.asarray(traces["best_du0"], dtype=np.float64)[repaired],
        repaired_domega0=np.asarray(traces["best_domega0"], dtype=np.float64)[repaired],
        attempted_by_depth=None if repairs is None else np.array(repairs["attempted_by_depth"]),
        applied_by_depth=None if repairs is None else np.array(repairs["applied_by_depth"]),
        errors=np.asarray(traces["errors"], dtype=np.float64),
    )


@dataclass(frozen=True)
class CellAudit:
    """A cell's runs, audited (in run-index order, so paired cells line up)."""

    cell: CellRuns
    runs: tuple[RunAudit, ...]

    @property
    def n_co(self) -> int:
        return sum(r.n_co for r in self.runs)

    @property
    def colliding_runs(self) -> int:
        return sum(r.n_co > 0 for r in self.runs)

    def share(self, what: Callable[[RunAudit], int]) -> float:
        """Share of the switch window's plans counted by ``what``."""
        plans = sum(r.plans for r in self.runs)
        return sum(what(r) for r in self.runs) / plans if plans else math.nan

    @property
    def events(self) -> list[EventAudit]:
        return [e for r in self.runs for e in r.events]

    def initial(self, name: str) -> float:
        """Median over runs of the run's median initial-swarm statistic in the window."""
        values = [r.initial[name] for r in self.runs if name in r.initial]
        return float(np.median(values)) if values else math.nan

    def depth_counts(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]] | None:
        """Alg. 3's (attempted, applied) by intrusion depth over the cell's runs."""
        pairs = [
            (r.attempted_by_depth, r.applied_by_depth)
            for r in self.runs
            if r.attempted_by_depth is not None and r.applied_by_depth is not None
        ]
        if not pairs:
            return None
        attempted = np.sum([a for a, _ in pairs], axis=0)
        applied = np.sum([b for _, b in pairs], axis=0)
        return attempted, applied


def _matches(label: Mapping[str, Any], wanted: Mapping[str, Any]) -> bool:
    expected = {**DEFAULTS, **wanted}
    return all(label.get(k, DEFAULTS.get(k)) == v for k, v in expected.items())


def find(audits: Sequence[CellAudit], wanted: Mapping[str, Any]) -> CellAudit | None:
    """The cell whose label is :data:`DEFAULTS` but for ``wanted``, or None."""
    return next((a for a in audits if _matches(a.cell.cell.label, wanted)), None)


def sweep(
    audits: Sequence[CellAudit], varied: str, wanted: Mapping[str, Any]
) -> dict[Any, CellAudit]:
    """The cells that are ``wanted`` but for any value of ``varied``, by that value (in
    order)."""
    out = {}
    for a in audits:
        label = a.cell.cell.label
        value = label.get(varied, DEFAULTS.get(varied))
        if _matches(label, {**wanted, varied: value}):
            out[value] = a
    return dict(sorted(out.items()))


SMC_PSO: Mapping[str, Any] = AUDIT["smc-pso"]


def audit_cells(result: StudyResult) -> list[CellAudit]:
    """Every cell of the study, its done runs audited."""
    store = result.store
    audits = []
    for cell_runs in result.cells:
        runs = tuple(
            audit_run(summary, store.traces(cell_runs.cell.key, index), cell_runs.cell.scenario)
            for summary, index in zip(cell_runs.summaries, cell_runs.indices, strict=True)
        )
        audits.append(CellAudit(cell_runs, runs))
    return audits


def _pct(x: float) -> str:
    return "–" if math.isnan(x) else f"{100 * x:.1f} %"


def _median(values: Iterable[float | None]) -> str:
    kept = [v for v in values if v is not None]
    return "–" if not kept else f"{float(np.median(kept)):.1f} s"


def _rate(applied: float, attempted: float) -> str:
    return "–" if attempted == 0 else f"{100 * applied / attempted:.0f} % of {int(attempted)}"


def _depth_labels() -> list[str]:
    edges = [0.0, *DEPTH_EDGES]
    labels = [f"[{a:g}, {b:g})" for a, b in itertools.pairwise(edges)]
    return [*labels, f"≥ {DEPTH_EDGES[-1]:g}"]


def repair_section(audits: Sequence[CellAudit], root: Path, quick: bool) -> list[str]:
    """(a) Repair reach: success against intrusion depth, the first inputs of repaired
    plans, and the ``repair_margin`` sweep."""
    lines = ["## (a) Repair reach (Alg. 3)", ""]
    by_margin = {
        float(m): a
        for m, a in sweep(audits, "solver.repair_margin", SMC_PSO).items()
        if a.depth_counts() is not None
    }
    if not by_margin:
        return [*lines, "No cell with Alg. 3 ran.", ""]
    margins = list(by_margin.values())
    figure = plot_repair_reach(
        {f"repair_margin = {m:g} m": a.depth_counts() for m, a in by_margin.items()},  # type: ignore[misc]
        _depth_labels(),
    )
    save_png(mark_titles(figure, QUICK) if quick else figure, root / "repair_reach.png", dpi=120)
    lines += ["![repair reach](repair_reach.png)", ""]
    header = "| intrusion depth (m) | " + " | ".join(f"applied, margin {m:g} m" for m in by_margin)
    lines += [header + " |", "|---|" + "---|" * len(margins)]
    counts = [a.depth_counts() for a in margins]
    for b, label in enumerate(_depth_labels()):
        row = [_rate(c[1][b], c[0][b]) for c in counts if c is not None]
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    lines.append("")
    lines.append("| repair_margin (m) | N_co | runs colliding | plans on the repair boundary |")
    lines.append("|---|---|---|---|")
    for m, a in by_margin.items():
        lines.append(
            f"| {m:g} | {a.n_co} "
            f"| {a.colliding_runs}/{len(a.runs)} | {_pct(a.share(lambda r: r.on_d_safe))} |"
        )
    base = find(audits, SMC_PSO)
    if base is not None:
        du0 = np.concatenate([r.repaired_du0 for r in base.runs] or [np.zeros(0)])
        dw0 = np.concatenate([r.repaired_domega0 for r in base.runs] or [np.zeros(0)])
        plans = sum(r.repaired_du0.size for r in base.runs)
        lines += [
            "",
            f"Applied smc-pso plans that came out of a repair: {plans} over "
            f"{len(base.runs)} runs. The largest change of their first speed u⁰ by the "
            f"repair is {_max_abs(du0)} m/s, of their first yaw rate ω⁰ "
            f"{_max_abs(dw0)} rad/s ({int((dw0 != 0).sum())} of them changed ω⁰ at all).",
        ]
    return [*lines, ""]


def _max_abs(values: FloatArray) -> str:
    return "–" if not values.size else f"{float(np.abs(values).max()):.3g}"


def audit_section(audits: Sequence[CellAudit], root: Path, quick: bool) -> list[str]:
    """(b) The switch-window audit of the applied plans, per method."""
    lines = [
        f"## (b) Switch-window audit (t_s − {LEAD_S:g} s to t_s + {TAIL_S:g} s)",
        "",
    ]
    rows = {name: find(audits, wanted) for name, wanted in AUDIT.items()}
    present = {name: a for name, a in rows.items() if a is not None}
    if not present:
        return [*lines, "No audit cell ran.", ""]
    figure = plot_audit(
        {
            name: (
                a.share(lambda r: r.on_d_safe),
                a.share(lambda r: r.close),
                a.n_co,
            )
            for name, a in present.items()
        }
    )
    save_png(mark_titles(figure, QUICK) if quick else figure, root / "audit.png", dpi=120)
    lines += ["![audit](audit.png)", ""]
    lines.append(
        "| method | runs | N_co | runs colliding | plans on d_safe | plans with a close step "
        "| repaired plans | events in the window | pairs that swapped sides "
        "| predicted (close plan before) | lead time (median) | on d_safe before |"
    )
    lines.append("|---|" + "---|" * 11)
    for name, a in present.items():
        events = a.events
        predicted = [e.lead_s for e in events if e.lead_s is not None]
        lines.append(
            f"| {name} | {len(a.runs)} | {a.n_co} | {a.colliding_runs}/{len(a.runs)} "
            f"| {_pct(a.share(lambda r: r.on_d_safe))} | {_pct(a.share(lambda r: r.close))} "
            f"| {_pct(a.share(lambda r: r.repaired))} "
            f"| {sum(e.in_window for e in events)}/{len(events)} "
            f"| {sum(e.swapped for e in events)}/{len(events)} "
            f"| {len(predicted)}/{len(events)} | {_median(predicted)} "
            f"| {sum(e.on_d_safe_before for e in events)}/{len(events)} |"
        )
    return [*lines, ""]


def smc_section(audits: Sequence[CellAudit], root: Path, quick: bool) -> list[str]:
    """(c) Diversity of Alg. 2's initial swarm against σ, and without SMC rounds."""
    lines = ["## (c) SMC diversity: kernel σ and no SMC rounds", ""]
    cells = {
        f"σ = {float(sigma):g} m": a
        for sigma, a in sweep(audits, "solver.kernel_sigma", SMC_PSO).items()
    }
    uniform = find(audits, AUDIT["repair only"])
    if uniform is not None:
        cells["no SMC rounds"] = uniform
    if not cells:
        return [*lines, "No SMC cell ran.", ""]
    names = INITIAL_STATS
    figure = plot_smc_diversity(
        {label: ([a.initial(n) for n in names], a.n_co) for label, a in cells.items()}
    )
    save_png(mark_titles(figure, QUICK) if quick else figure, root / "smc_diversity.png", dpi=120)
    lines += ["![SMC diversity](smc_diversity.png)", ""]
    lines.append(
        "| initialisation | particles with a close step | terminal spread (m) | std u⁰ (m/s) "
        "| std ω⁰ (rad/s) | N_co | runs colliding |"
    )
    lines.append("|---|---|---|---|---|---|---|")
    for label, a in cells.items():
        close, spread, u0, w0 = (a.initial(n) for n in names)
        lines.append(
            f"| {label} | {_pct(close)} | {format_value(spread, 2)} | {format_value(u0, 2)} "
            f"| {format_value(w0, 2)} | {a.n_co} | {a.colliding_runs}/{len(a.runs)} |"
        )
    lines += [
        "",
        "Initial-swarm statistics: the median over runs of each run's median over the "
        "switch window's contested solves (the applied plan passes within d_safe + "
        f"{CONTESTED_M:g} m of a neighbour's broadcast): the swarm as Alg. 2 leaves it, "
        "before any repair.",
        "",
    ]
    return lines


PENALTY_METHODS = ("smc-pso", "rhpso", "pso (shared)")


def penalty_section(audits: Sequence[CellAudit], root: Path, quick: bool) -> list[str]:
    """The collision penalty's scale: N_co against δt·P, and paired runs compared."""
    lines = ["## (d) The collision penalty's scale", ""]
    table = {m: penalty_sweep(audits, m) for m in PENALTY_METHODS}
    penalties = sorted({P for cells in table.values() for P in cells})
    if not any(len(v) > 1 for v in table.values()):
        return [*lines, "No penalty sweep ran.", ""]
    dt = float(audits[0].cell.cell.scenario.controller.dt)
    figure = plot_penalty_sweep(
        {m: {dt * P: a.n_co for P, a in cells.items()} for m, cells in table.items()}
    )
    save_png(mark_titles(figure, QUICK) if quick else figure, root / "penalty.png", dpi=120)
    lines += ["![penalty](penalty.png)", ""]
    lines.append("| method | " + " | ".join(f"δt·P = {dt * P:g}" for P in penalties) + " |")
    lines.append("|---|" + "---|" * len(penalties))
    for method, cells in table.items():
        row = [
            f"N_co {cells[P].n_co}, {cells[P].colliding_runs}/{len(cells[P].runs)} runs"
            if P in cells
            else "–"
            for P in penalties
        ]
        lines.append(f"| {method} | " + " | ".join(row) + " |")
    lines.append("")
    for method, cells in table.items():
        ordered = sorted(cells)
        for low, high in itertools.pairwise(ordered[1:]):  # the raised penalties
            same = identical_runs(cells[low], cells[high])
            lines.append(
                f"- {method}: of the paired runs at δt·P = {dt * low:g} and {dt * high:g}, "
                f"{same[0]} of {same[1]} are identical (the same e(t) to the last bit)."
            )
    return [*lines, ""]


def penalty_sweep(audits: Sequence[CellAudit], method: str) -> dict[float, CellAudit]:
    """The cells of ``method`` (an :data:`AUDIT` label) by collision penalty P."""
    found = sweep(audits, "controller.collision_penalty", AUDIT[method])
    return {float(P): a for P, a in found.items()}


def identical_runs(a: CellAudit, b: CellAudit) -> tuple[int, int]:
    """(runs whose e(t) is bit for bit the same, pairs compared) of two paired cells."""
    pairs = list(zip(a.runs, b.runs, strict=False))
    return sum(np.array_equal(x.errors, y.errors) for x, y in pairs), len(pairs)


def _verdict(holds: bool) -> str:
    """The verdict on a universal claim checked against every case (one counterexample
    refutes it); a comparison of cells is judged by
    :func:`~rhc_toolbox.experiments.stats.verdict` instead."""
    return "**reproduced**" if holds else "**refuted**"


def colliding(a: CellAudit) -> list[bool]:
    """Whether each run of the cell collides (N_co > 0), in run-index (seed) order."""
    return [r.n_co > 0 for r in a.runs]


def paired_contrast(a: CellAudit, b: CellAudit) -> PairedRateContrast:
    """Colliding runs of two cells on their paired seeds (McNemar's exact test)."""
    n = min(len(a.runs), len(b.runs))
    return compare_paired_rates(colliding(a)[:n], colliding(b)[:n])


def _rate_verdict(rate: Rate, above: float) -> str:
    """The verdict on "the rate exceeds ``above``" by its exact 95 % interval."""
    low, high = rate.interval()
    if low > above:
        return "**reproduced**"
    if high < above:
        return "**contradicted**"
    return "**not shown**"


def run_shares(a: CellAudit) -> list[float]:
    """Each run's share of its switch-window plans on d_safe (0 for a run with none)."""
    return [r.on_d_safe / r.plans if r.plans else 0.0 for r in a.runs]


def _share_verdict(smc: CellAudit, others: Sequence[CellAudit]) -> str:
    """ "smc-pso's plans lie on d_safe far more often": the pooled ratio ≥ 4 and the
    per-run shares higher by Wilcoxon's signed-rank test (paired seeds, Holm)."""
    tests = []
    for other in others:
        n = min(len(smc.runs), len(other.runs))
        if n < 2:
            return "**not shown**"
        tests.append(compare_paired(run_shares(smc)[:n], run_shares(other)[:n]))
    adjusted = holm([t.p_value for t in tests])
    ratio = min(
        _ratio(smc.share(lambda r: r.on_d_safe), o.share(lambda r: r.on_d_safe)) for o in others
    )
    higher = all(p < ALPHA and t.mean_difference > 0 for t, p in zip(tests, adjusted, strict=True))
    if higher and ratio >= 4:
        return "**reproduced**"
    if any(p < ALPHA and t.mean_difference < 0 for t, p in zip(tests, adjusted, strict=True)):
        return "**contradicted**"
    return "**not shown**"


def chance_of_a_plan_on_d_safe(share: float, plans: int) -> float:
    """The chance that ``plans`` applied plans, each on d_safe with probability
    ``share`` independently, hold at least one: 1 − (1 − share)^plans."""
    return 1.0 - (1.0 - share) ** plans if share == share else math.nan


def _concat(values: Iterable[FloatArray]) -> FloatArray:
    kept = list(values)
    return np.concatenate(kept) if kept else np.zeros(0)


def _shallow(counts: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]) -> Rate | None:
    """Alg. 3's applied repairs of the intrusions under ``DEPTH_EDGES[1]`` (2 cm) as a
    rate (None without any)."""
    attempted, applied = counts
    n = int(attempted[:2].sum())
    return Rate(int(applied[:2].sum()), n) if n else None


def _shallow_text(counts: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]) -> str:
    rate = _shallow(counts)
    return "no intrusion" if rate is None else rate.describe(digits=1)


def _band_verdict(rate: Rate | None, low: float, high: float, also: bool) -> str:
    """A claimed rate in [low, high] (and ``also``), judged by the rate's exact interval:
    reproduced inside, refuted when the interval lies outside the band or ``also`` fails,
    not shown when it straddles an edge."""
    if not also:
        return "**refuted**"
    if rate is None:
        return "**not shown**"
    a, b = rate.interval()
    if low <= a and b <= high:
        return "**reproduced**"
    if b < low or a > high:
        return "**refuted**"
    return "**not shown**"


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else math.inf


def findings(audits: Sequence[CellAudit]) -> list[str]:
    """A verdict on each finding the study was built to check (issue 21's "measured
    while investigating"), by the rule stated with it; each claim of a finding that
    carries several is judged on its own."""
    out = ["## Findings checked", ""]
    get = {name: find(audits, wanted) for name, wanted in AUDIT.items()}
    smc, rh, shared = get["smc-pso"], get["rhpso"], get["pso (shared)"]
    aware = [a for a in audits if not _matches(a.cell.cell.label, AUDIT["pso (tracking)"])]
    every = [e for a in aware for e in a.events]
    if every:
        inside = sum(e.in_window for e in every)
        swapped = sum(e.swapped for e in every if e.in_window)
        out.append(
            f"1. *Every collision is a failed pass at the P1→P2 switch* — "
            f"{_verdict(inside == len(every) and swapped == inside)} (rule: every event of "
            "every cell whose search sees collisions, all but pso (tracking), starts in the "
            f"switch window and its pair swapped sides across it): {inside} of "
            f"{len(every)} events start there; in {swapped} of those {inside} the pair "
            "passed each other."
        )
    sweeps = {m: penalty_sweep(audits, m) for m in PENALTY_METHODS}
    smc_sweep = sweeps["smc-pso"]
    if len(smc_sweep) > 2 and all(set(v) == set(smc_sweep) for v in sweeps.values()):
        dt = float(audits[0].cell.cell.scenario.controller.dt)
        keys = [(P, m) for P in smc_sweep for m in PENALTY_METHODS[1:]]
        contrasts = holm_adjusted([paired_contrast(smc_sweep[P], sweeps[m][P]) for P, m in keys])
        counts = "; ".join(
            f"δt·P = {dt * P:g}, smc-pso against {m}: {c.describe()}"
            for (P, m), c in zip(keys, contrasts, strict=True)
        )
        base, *raised = list(smc_sweep)
        kept = [
            sum(x.n_co > 0 and y.n_co > 0 for x, y in zip(smc_sweep[base].runs,
                                                         smc_sweep[P].runs, strict=False))
            for P in raised
        ]  # fmt: skip
        same = identical_runs(smc_sweep[raised[0]], smc_sweep[raised[1]])
        out.append(
            f"2. *The penalty scale is not the cause* — {verdict(contrasts)} (rule: at every "
            "penalty tested smc-pso's runs collide more often than rhpso's and pso "
            f"(shared)'s, McNemar's exact test on the paired seeds, Holm-adjusted over the "
            f"{len(contrasts)} contrasts): {counts}. "
            f"Of the {smc_sweep[base].colliding_runs} smc-pso runs that collide at "
            f"δt·P = {dt * base:g}, "
            + " and ".join(
                f"{k} collide at δt·P = {dt * P:g}" for k, P in zip(kept, raised, strict=True)
            )
            + f" (paired seeds); {same[0]} of {same[1]} runs are bit-identical at "
            f"δt·P = {dt * raised[0]:g} and {dt * raised[1]:g}."
        )
    if smc is not None and (counts_smc := smc.depth_counts()) is not None:
        du0 = _concat(r.repaired_du0 for r in smc.runs)
        dw0 = _concat(r.repaired_domega0 for r in smc.runs)
        applied = counts_smc[1]
        deep = int(applied[6:].sum())
        out.append(
            "3. *Alg. 3's repair as built* (each claim judged on its own):\n"
            f"   - *never changes u⁰* — {_verdict(du0.size > 0 and bool((du0 == 0).all()))} "
            f"(rule: every applied plan that came out of a repair has Δu⁰ = 0): "
            f"{du0.size} such plans, largest |Δu⁰| {_max_abs(du0)} m/s;\n"
            f"   - *changes ω⁰ by ≤ 0.002 rad/s* — "
            f"{_verdict(dw0.size > 0 and float(np.abs(dw0).max()) <= 0.002)} "
            f"(rule: the largest |Δω⁰| of those plans ≤ 0.002 rad/s): {int((dw0 != 0).sum())} "
            f"of them changed ω⁰, by up to {_max_abs(dw0)} rad/s;\n"
            f"   - *succeeds for 65 % of intrusions under 2 cm and for none beyond 0.4 m* — "
            f"{_band_verdict(_shallow(counts_smc), 0.55, 0.75, deep == 0)} (rule: the exact 95 % "
            "interval of the success rate under 2 cm, the intrusions taken as independent, "
            "lies within 10 points of 65 %, and no repair is applied at a depth ≥ 0.4 m; "
            "refuted when the interval lies outside that band or one is applied there): "
            f"{_shallow_text(counts_smc)} under 2 cm, applied {deep} times at ≥ 0.4 m;\n"
            f"   - *turns intruders into plans exactly on d_safe, far more often than the "
            f"baselines* — "
            + (
                _share_verdict(smc, [rh, shared])
                if rh is not None and shared is not None
                else "not checked"
            )
            + " (rule: smc-pso's share of the window's plans on d_safe is at least 4 times "
            "rhpso's and pso (shared)'s, and its per-run shares exceed theirs by Wilcoxon's "
            "signed-rank test on the paired seeds, Holm over the two): "
            f"{_pct(smc.share(lambda r: r.on_d_safe))} vs "
            + ", ".join(
                f"{_pct(o.share(lambda r: r.on_d_safe))}" for o in (rh, shared) if o is not None
            )
            + f"; {sum(e.on_d_safe_before for e in smc.events)} of {len(smc.events)} smc-pso "
            f"collisions follow a plan on d_safe within {LOOKBACK_S:g} s."
        )
        uniform = get["repair only"]
        if uniform is not None:
            narrower = smc.initial("initial_spread") < uniform.initial("initial_spread") / 2
            out.append(
                "4. *Alg. 2's swarm at the switch is narrow: the kernel pulls it onto the "
                f"drive to the target* — {_verdict(narrower)} (rule: the terminal spread of "
                "its initial swarm is under half the uniform swarm's in the contested "
                "solves): spread "
                f"{format_value(smc.initial('initial_spread'), 2)} vs "
                f"{format_value(uniform.initial('initial_spread'), 2)} m, std u⁰ "
                f"{format_value(smc.initial('initial_u0_std'), 2)} vs "
                f"{format_value(uniform.initial('initial_u0_std'), 2)}, std ω⁰ "
                f"{format_value(smc.initial('initial_omega0_std'), 2)} vs "
                f"{format_value(uniform.initial('initial_omega0_std'), 2)}, particles with a "
                f"close step {_pct(smc.initial('initial_close_share'))} vs "
                f"{_pct(uniform.initial('initial_close_share'))}."
            )
        by_sigma = sweep(audits, "solver.kernel_sigma", SMC_PSO)
        if len(by_sigma) > 2:
            sigmas = list(by_sigma)
            narrow, wide = by_sigma[sigmas[0]], by_sigma[sigmas[-1]]
            contrast = paired_contrast(narrow, wide)
            out.append(
                "   - *and that narrowness is what collides* — "
                f"{verdict([contrast])} (rule: the runs at the narrowest kernel, σ = "
                f"{float(sigmas[0]):g} m, collide more often than at the widest, σ = "
                f"{float(sigmas[-1]):g} m, McNemar's exact test on the paired seeds): "
                f"{contrast.describe()}; N_co "
                + ", ".join(
                    f"{a.n_co} ({a.colliding_runs}/{len(a.runs)} runs) at σ = {float(sg):g} m"
                    for sg, a in by_sigma.items()
                )
                + (f", {uniform.n_co} without SMC rounds" if uniform is not None else "")
                + "."
            )
    tracking = get["pso (tracking)"]
    if tracking is not None and tracking.runs:
        rate = Rate(tracking.colliding_runs, len(tracking.runs))
        out.append(
            "5. *The paper's conventional PSO (collisions left out of its search) collides "
            f"in most runs* — {_rate_verdict(rate, 0.5)} (rule: the exact 95 % interval of "
            f"its colliding runs lies above one half): {rate.describe()}, N_co "
            f"{tracking.n_co}."
        )
    out.append(
        "6. *An event spanning a window edge was counted twice* — **fixed**: every N_co "
        "here and in Table 1 counts each event once, in the first window holding any of "
        "its samples (DESIGN.md §3; `sim/metrics.collisions_per_window`)."
    )
    return [*out, ""]


def mechanism_summary(audits: Sequence[CellAudit]) -> list[str]:
    """The mechanism in a few sentences; each claim is made only when the audits'
    numbers support it, and otherwise the sentence says what was measured instead."""
    get = {name: find(audits, wanted) for name, wanted in AUDIT.items()}
    smc, rh, shared = get["smc-pso"], get["rhpso"], get["pso (shared)"]
    if smc is None or rh is None or shared is None:
        return []
    smc_only, repair_only = get["SMC only"], get["repair only"]
    lines = ["## The mechanism, as measured", ""]
    events = smc.events
    after_repair = sum(e.on_d_safe_before for e in events)
    aware = [a for a in audits if not _matches(a.cell.cell.label, AUDIT["pso (tracking)"])]
    every = [e for a in aware for e in a.events]
    at_switch = bool(every) and all(e.in_window and e.swapped for e in every)
    baselines = holm_adjusted([paired_contrast(smc, rh), paired_contrast(smc, shared)])
    lines.append(
        (
            "Every collision here is a pass that fails at the P1 → P2 switch, for every "
            "method whose search sees collisions. "
            if at_switch
            else f"{sum(e.in_window for e in every)} of {len(every)} collisions start in the "
            "switch window. "
        )
        + f"smc-pso collides in {smc.colliding_runs} of {len(smc.runs)} runs (N_co "
        f"{smc.n_co}), rhpso in {rh.colliding_runs} and pso (shared) in "
        f"{shared.colliding_runs}, with the same seeds. smc-pso against rhpso: "
        f"{baselines[0].describe()}; against pso (shared): {baselines[1].describe()} "
        "(McNemar's exact test on the paired seeds, Holm-adjusted over the two)."
    )
    dt = float(smc.cell.cell.scenario.controller.dt)
    plans = round(2 * LOOKBACK_S / dt)  # both vehicles of the pair, one plan a step
    share = smc.share(lambda r: r.on_d_safe)
    chance = chance_of_a_plan_on_d_safe(share, plans)
    lines.append(
        f"{after_repair} of smc-pso's {len(events)} collisions follow, within "
        f"{LOOKBACK_S:g} s, a plan of one of the pair that lies on d_safe. That does not "
        f"tie them to the repair: {_pct(share)} of smc-pso's plans in the switch window lie "
        f"on d_safe ({_pct(rh.share(lambda r: r.on_d_safe))} of rhpso's), the pair applies "
        f"about {plans} plans in {LOOKBACK_S:g} s, so a look-back holds one by chance alone "
        f"with probability 1 − (1 − {share:.3f})^{plans} = {_pct(chance)}, whether or not "
        "the pass collides; only a comparison with the passes that did not collide (a "
        "case-control audit) or a replay with the repair changed can tell."
    )
    if smc_only is not None and repair_only is not None:
        components = holm_adjusted(
            [paired_contrast(smc_only, shared), paired_contrast(repair_only, shared)]
        )
        lines.append(
            f"Each component against pso (shared) ({shared.colliding_runs} of "
            f"{len(shared.runs)} runs colliding): Alg. 2 without the repair: "
            f"{components[0].describe()}; the repair without Alg. 2: "
            f"{components[1].describe()} (McNemar, Holm over the two); "
            f"N_co {smc_only.n_co}, {repair_only.n_co} and, with both, {smc.n_co}. "
            f"smc-pso against smc-pso without the repair: "
            f"{paired_contrast(smc, smc_only).describe()}."
        )
        lines.append(
            f"Without the repair the collisions follow a plan on d_safe in "
            f"{sum(e.on_d_safe_before for e in smc_only.events)} of {len(smc_only.events)} "
            "cases. Alg. 2's swarm is narrower than a uniform one (terminal spread "
            f"{format_value(smc.initial('initial_spread'), 2)} m vs "
            f"{format_value(repair_only.initial('initial_spread'), 2)} m); the σ sweep "
            "below tests whether that narrowness changes how often runs collide."
        )
    runs = len(smc.runs)
    reach = detectable_rates(minimum_detectable(smc.colliding_runs / runs, runs, runs))
    lines += [
        "",
        "What this does not show: the audit counts plans and events. It does not replay a "
        "solve with another first input, and it does not compare collisions with the "
        "passes that did not collide, so it shows no cause: `rhc-toolbox study passes` "
        "does both (case-control odds ratios of each exposure per pass, and counterfactual "
        "replays of every switch-window collision under single interventions). With "
        f"{len(smc.runs)} runs per cell, smc-pso's rate of colliding runs "
        f"({_pct(smc.colliding_runs / len(smc.runs))}) is told apart (80 % power, "
        f"Fisher's exact test) only from rates {reach or 'that no cell of this size reaches'}: "
        "a smaller difference between two cells goes undetected. Every number is of this "
        "scenario (four vehicles, one switch that reverses their order on a line), not of "
        "formations in general.",
        "",
    ]
    return lines


def write_mechanism_report(result: StudyResult) -> None:
    """``report.md`` and the figures of a mechanism study, in its folder."""
    root = result.root
    audits = audit_cells(result)
    quick = result.quick
    title = (
        f"# {result.spec.name}{QUICK}: a smoke test of the report, not its findings"
        if quick
        else f"# {result.spec.name}: why the paper's method collides"
    )
    runs = sum(len(a.runs) for a in audits)
    lines = [
        title,
        "",
        f"{runs} runs in {len(audits)} cells, paired seeds (run i of every cell has the "
        "same seed), every solve's diagnostics recorded.",
        "",
        *mechanism_summary(audits),
        *findings(audits),
        *repair_section(audits, root, quick),
        *audit_section(audits, root, quick),
        *smc_section(audits, root, quick),
        *penalty_section(audits, root, quick),
    ]
    if quick:
        lines = [line if not line.startswith("## ") else f"{line} (quick)" for line in lines]
    text = "\n".join(lines) + "\n"
    atomic_write(root / "report.md", lambda f: f.write(text.encode()))
