"""The fairness cells of ``rhc-toolbox study fairness`` (issue 33, item 5): ``report.md``.

Two questions a referee asks of the paper comparison, each answered by tests over paired
seeds (run i of every cell has the same seed: ``paired = true``):

- **The paper's own d_safe.** The paper scenario uses d_safe = 1.4 m (DESIGN.md §4);
  the paper's formula d_safe = 2(ρ + δt·u_max) gives 1.8 m. Every method at both: does
  the larger distance lower its runs colliding or raise its steady error?
- **Warm starts.** safe-pso keeps its shifted plan in the swarm (``keep_plan``); the
  rhpso and smc-pso it is compared with run cold by default. Both also warm
  (``solver.warm_start = true``): does the warm start lower their runs colliding or
  their steady error, and does safe-pso still collide in fewer runs than each warm?

Runs colliding per seed are compared by McNemar's exact test, steady errors by
Wilcoxon's signed-rank test with a paired bootstrap interval
(:mod:`rhc_toolbox.experiments.stats`), Holm-adjusted over each question's contrasts.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from rhc_toolbox.experiments.paper_report import steady_contrast
from rhc_toolbox.experiments.runs import CellRuns, StudyResult
from rhc_toolbox.experiments.stats import (
    PairedRateContrast,
    compare_paired_rates,
    holm_adjusted,
    verdict,
)
from rhc_toolbox.experiments.study_report import QUICK, quick_note
from rhc_toolbox.experiments.studyfile import StudySpec
from rhc_toolbox.experiments.tables import interval
from rhc_toolbox.files import atomic_write

PAPER_D_SAFE = 1.8
"""d_safe = 2(ρ + δt·u_max) = 2(0.5 + 0.2·2) m, the paper's formula."""

CellKey = tuple[str, str, float, bool]
"""A cell by (solver.name, solver.objective, controller.d_safe, solver.warm_start)."""


def method_label(name: str, objective: str) -> str:
    """The method as the reports name it."""
    if name == "pso":
        return "conventional PSO (pso, tracking)" if objective == "tracking" else "pso (shared)"
    return name


def cell_key(cell: CellRuns) -> CellKey:
    """The fairness axes of a cell (defaults where the study does not set them)."""
    label = cell.cell.label
    return (
        cell.cell.scenario.solver.name,
        str(label.get("solver.objective", "shared")),
        float(cell.cell.scenario.controller.d_safe),
        bool(label.get("solver.warm_start", False)),
    )


def colliding_by_seed(cell: CellRuns) -> dict[int, bool]:
    """Whether each run (by its seed) had a collision event."""
    return {int(s["seed"]): bool(s["collision_events"]) for s in cell.summaries}


def paired_colliding(a: CellRuns, b: CellRuns) -> PairedRateContrast | None:
    """McNemar's exact test of two cells' runs colliding on the seeds both ran; None
    when they share fewer than two."""
    x, y = colliding_by_seed(a), colliding_by_seed(b)
    seeds = sorted(x.keys() & y.keys())
    if len(seeds) < 2:
        return None
    return compare_paired_rates([x[k] for k in seeds], [y[k] for k in seeds])


def paired_claims(
    title: str,
    pairs: Sequence[tuple[str, CellRuns, CellRuns]],
    expected: int,
    collide: int = -1,
) -> list[str]:
    """Two claims over ``pairs`` (label, a, b): "a collides in fewer runs" (``collide`` =
    −1) or more (+1), and "a's steady error is lower" (``expected`` = −1) or higher (+1);
    each Holm-adjusted over the pairs, worded by
    :func:`~rhc_toolbox.experiments.stats.verdict`."""
    lines = []
    rates = [paired_colliding(a, b) for _, a, b in pairs]
    if pairs and all(r is not None for r in rates):
        judged = holm_adjusted([r for r in rates if r is not None])
        details = "; ".join(
            f"{label}: {c.describe()}" for (label, _, _), c in zip(pairs, judged, strict=True)
        )
        fewer = "fewer" if collide < 0 else "more"
        lines.append(
            f"- *{title}: {fewer} runs collide* — {verdict(judged, expected=collide)}: {details}."
        )
    steady = [steady_contrast(a, b) for _, a, b in pairs]
    if pairs and all(c is not None for c in steady):
        judged_steady = holm_adjusted([c for c in steady if c is not None])
        details = "; ".join(
            f"{label}: {c.describe()}"
            for (label, _, _), c in zip(pairs, judged_steady, strict=True)
        )
        side = "lower" if expected < 0 else "higher"
        lines.append(
            f"- *{title}: the steady error is {side}* — "
            f"{verdict(judged_steady, expected=expected)}: {details}."
        )
    if pairs and not lines:
        lines.append(f"- *{title}* — **not shown** (a cell has fewer than 2 runs).")
    return lines


def d_safe_findings(cells: Mapping[CellKey, CellRuns], base: float) -> list[str]:
    """Every method cold at the paper's d_safe against the same method at ``base``."""
    pairs = []
    for name, objective, d_safe, warm in cells:
        own = (name, objective, base, False)
        if d_safe == PAPER_D_SAFE and not warm and own in cells:
            paper = cells[name, objective, d_safe, warm]
            pairs.append((method_label(name, objective), paper, cells[own]))
    return paired_claims(f"d_safe = {PAPER_D_SAFE:g} m against {base:g} m", pairs, expected=1)


def warm_start_findings(cells: Mapping[CellKey, CellRuns], base: float) -> list[str]:
    """rhpso and smc-pso warm against cold; safe-pso against each warm."""
    warm = [
        (name, cells[(name, "shared", base, True)], cells[(name, "shared", base, False)])
        for name in ("rhpso", "smc-pso")
        if (name, "shared", base, True) in cells and (name, "shared", base, False) in cells
    ]
    lines = paired_claims("warm start against cold", warm, expected=-1)
    safe = cells.get(("safe-pso", "shared", base, False))
    if safe is not None and warm:
        against = [(f"safe-pso against {name} warm", safe, w) for name, w, _ in warm]
        lines += paired_claims("safe-pso against the warm baselines", against, expected=-1)
    return lines


def runs_table(
    headers: Sequence[str],
    labelled: Iterable[tuple[Sequence[str], CellRuns]],
    rows: Mapping[str, Mapping[str, Any]],
) -> list[str]:
    """A markdown table of cells: the ``headers`` columns with each cell's labels, then
    runs, runs colliding, N_co / N_total and the steady error with its interval
    (``rows``: the study table's rows by cell key)."""
    columns = [*headers, "runs", "runs colliding", "N_co / N_total", "steady_error [95 % CI]"]
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for labels, cell in labelled:
        row = rows[cell.cell.key]
        k = sum(colliding_by_seed(cell).values())
        steady = interval(row["steady_error"], row["steady_low"], row["steady_high"])
        values = [*labels, str(row["runs"]), str(k), f"{row['N_co']} / {row['N_total']}", steady]
        lines.append("| " + " | ".join(values) + " |")
    return lines


def table(cells: Mapping[CellKey, CellRuns], rows: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """One row per cell: method, d_safe, warm start, runs colliding, N_co, steady error."""
    labelled = [
        ((method_label(name, objective), f"{d_safe:g}", "on" if warm else "off"), cell)
        for (name, objective, d_safe, warm), cell in cells.items()
    ]
    return runs_table(("method", "d_safe (m)", "warm start"), labelled, rows)


def write_fairness_report(
    result: StudyResult, study: StudySpec, outputs: Mapping[str, Any]
) -> None:
    """``report.md`` beside the study's tables (``outputs``: what
    :func:`~rhc_toolbox.experiments.study_report.write_study_outputs` wrote)."""
    rows = {r["cell"]: r for r in outputs["rows"]}
    cells = {cell_key(c): c for c in outputs["cells"]}
    cold = sorted({d for (_, _, d, _) in cells if d != PAPER_D_SAFE})
    base = cold[0] if cold else PAPER_D_SAFE
    title = f"# {study.name}{QUICK if result.quick else ''}: the paper's d_safe and warm starts"
    lines = [title, ""]
    if result.quick:
        lines += [quick_note(study), ""]
    lines += [
        f"{sum(len(c.summaries) for c in cells.values())} runs in {len(cells)} cells, "
        f"{'paired seeds' if study.paired else 'independent seeds'}; d_safe {base:g} m is "
        f"the scenario's, {PAPER_D_SAFE:g} m the paper's formula 2(ρ + δt·u_max). "
        "Runs colliding: runs with a collision event. Tests: McNemar's exact test on the "
        "runs colliding per seed, Wilcoxon's signed-rank test on the steady error (a "
        "paired bootstrap interval of the mean difference), Holm-adjusted over the "
        "contrasts of each line (`rhc_toolbox.experiments.stats`).",
        "",
        *table(cells, rows),
        "",
        "## The paper's d_safe",
        "",
        *d_safe_findings(cells, base),
        "",
        "## Warm starts",
        "",
        *warm_start_findings(cells, base),
        "",
    ]
    if result.quick:
        lines = [f"{line}{QUICK}" if line.startswith("## ") else line for line in lines]
    text = "\n".join(lines)
    atomic_write(result.root / "report.md", lambda f: f.write(text.encode()))
