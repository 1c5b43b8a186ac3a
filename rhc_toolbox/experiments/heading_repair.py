"""rhpso's heading repair at a yaw-rate bound the hull can follow:
``rhc-toolbox study heading-repair`` (issue 33, item 7).

rhpso repairs every particle's yaw rates by Δψ/(M·δt) so that its terminal heading
error vanishes, clipped to ±ω_max (:func:`rhc_toolbox.solvers.rhpso.heading_repair_function`).
At the paper's ω_max = π/2 the shift at a 90° corner, (π/2)/(M·δt) = 0.785 rad/s for
M = 10, δt = 0.2 s, fits inside the bound; at the 0.3 rad/s the Otter hull can turn
(``hull-matched``) it does not, and every repaired particle turns at the bound for the
whole horizon. The study runs rhpso with the repair on and off under both plants on
paired seeds; ``report.md`` judges "off lowers the steady error" and "off changes the
runs colliding" per plant by Wilcoxon's signed-rank and McNemar's exact tests, Holm
over the plants (:func:`~rhc_toolbox.experiments.fairness.paired_claims`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rhc_toolbox.experiments.fairness import paired_claims, runs_table
from rhc_toolbox.experiments.runs import CellRuns, StudyResult
from rhc_toolbox.experiments.study_report import QUICK, quick_note
from rhc_toolbox.experiments.studyfile import StudySpec
from rhc_toolbox.files import atomic_write


def repair_shift(heading_error: float, horizon: int, dt: float) -> float:
    """The yaw-rate shift (rad/s) the repair adds for a terminal ``heading_error`` (rad)."""
    return heading_error / (horizon * dt)


def cell_key(cell: CellRuns) -> tuple[str, bool]:
    """(plant.model, solver.heading_repair) of a cell."""
    scenario = cell.cell.scenario
    return scenario.plant.model, bool(scenario.solver.options.heading_repair)


def findings(cells: Mapping[tuple[str, bool], CellRuns]) -> list[str]:
    """Repair off against on, one pair per plant that has both."""
    pairs = [
        (plant, cells[plant, False], cells[plant, True])
        for plant in dict.fromkeys(p for p, _ in cells)
        if (plant, False) in cells and (plant, True) in cells
    ]
    return paired_claims("heading repair off against on", pairs, expected=-1)


def write_heading_repair_report(
    result: StudyResult, study: StudySpec, outputs: Mapping[str, Any]
) -> None:
    """``report.md`` beside the study's tables (``outputs``: what
    :func:`~rhc_toolbox.experiments.study_report.write_study_outputs` wrote)."""
    rows = {r["cell"]: r for r in outputs["rows"]}
    cells = {cell_key(c): c for c in outputs["cells"]}
    any_cell = next(iter(cells.values()), None)
    lines = [f"# {study.name}{QUICK if result.quick else ''}: rhpso's heading repair", ""]
    if result.quick:
        lines += [quick_note(study), ""]
    if any_cell is not None:
        s = any_cell.cell.scenario
        shift = repair_shift(1.5707963267948966, s.controller.horizon, s.controller.dt)
        lines += [
            f"{sum(len(c.summaries) for c in cells.values())} runs in {len(cells)} cells, "
            f"{'paired seeds' if study.paired else 'independent seeds'}; ω_max = "
            f"{s.vehicles.omega_max:g} rad/s. At a 90° corner the repair shifts every yaw "
            f"rate by (π/2)/(M·δt) = {shift:.3f} rad/s (M = {s.controller.horizon}, δt = "
            f"{s.controller.dt:g} s), {'beyond' if shift > s.vehicles.omega_max else 'within'} "
            "the bound. Tests: McNemar's exact test on the runs colliding per seed, "
            "Wilcoxon's signed-rank test on the steady error, Holm over the plants.",
            "",
        ]
    labelled = [((plant, "on" if repair else "off"), c) for (plant, repair), c in cells.items()]
    lines += runs_table(("plant", "heading repair"), labelled, rows)
    lines += ["", "## Repair off against on", "", *findings(cells), ""]
    if result.quick:
        lines = [f"{line}{QUICK}" if line.startswith("## ") else line for line in lines]
    text = "\n".join(lines)
    atomic_write(result.root / "report.md", lambda f: f.write(text.encode()))
