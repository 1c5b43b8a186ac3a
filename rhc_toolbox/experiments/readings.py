"""Readings of the paper's RHPSO: ``rhc-toolbox study readings`` (issue 33, item 6).

Our rhpso collides at 0–1 of 90 corner windows where the paper's RHPSO collides at
32 / 27 / 30 (Table 1). The paper's RHPSO is a 2015 method whose text we do not have, so
two readings of what its collision terms see are options of every scenario
(:class:`~rhc_toolbox.config.scenario.ControllerConfig`): the other vehicles held at
their position now instead of their broadcast plan (``neighbour_prediction = "pose"``),
and only the vehicle's own graph neighbours (``collision_scope = "graph"``). The study
crosses both with rhpso and smc-pso at the three speeds; ``report.md`` says, per method
and reading, whether the paper's count lies inside our cell's exact 95 % interval
(Clopper–Pearson on N_co of N_total, the windows as trials) at every speed, beside
Fisher's exact test of the two counts. Lying inside is consistency, not identity: "no
difference detected" with 90 windows a side still leaves the detectable rates printed.
Where the graph reading collides, the report tells the pairs the graph links from those
it does not (:func:`pair_contrasts`): the scope is the intervention, the kind of pair
its control.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rhc_toolbox.experiments.runs import CellRuns, StudyResult
from rhc_toolbox.experiments.stats import Rate, compare_rates, holm_adjusted
from rhc_toolbox.experiments.study_report import QUICK, quick_note
from rhc_toolbox.experiments.studyfile import StudySpec
from rhc_toolbox.experiments.tables import PAPER_TABLE1
from rhc_toolbox.files import atomic_write

PAPER_COLUMN = {"rhpso": ("RHPSO", 0), "smc-pso": ("proposed", 2)}
"""Each method's column of the paper's Table 1 (its label and index in
:data:`~rhc_toolbox.experiments.tables.PAPER_TABLE1`'s rows)."""
PAPER_WINDOWS = 90
"""N_total of the paper's cells."""

Reading = tuple[str, str]
"""(neighbour_prediction, collision_scope)."""


def reading_label(reading: Reading) -> str:
    """``"plan, all"`` is ours; the others say what they change."""
    prediction, scope = reading
    parts = [
        "broadcast plans" if prediction == "plan" else "held at their pose",
        "every other vehicle" if scope == "all" else "graph neighbours only",
    ]
    return ", ".join(parts) + (" (ours)" if reading == ("plan", "all") else "")


def within(ours: Rate, paper: Rate) -> bool:
    """Whether the paper's rate lies inside our cell's exact 95 % interval."""
    low, high = ours.interval()
    return low <= paper.value <= high


def rows(cells: Mapping[tuple[str, Reading, float], Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per cell with a paper column: our rate, the paper's, Fisher's test and
    whether the paper's rate lies inside our interval."""
    out = []
    for (method, reading, speed), row in sorted(cells.items()):
        if method not in PAPER_COLUMN or speed not in PAPER_TABLE1 or not row["N_total"]:
            continue
        label, index = PAPER_COLUMN[method]
        ours = Rate(int(row["N_co"]), int(row["N_total"]))
        paper = Rate(int(PAPER_TABLE1[speed][index]), PAPER_WINDOWS)
        out.append(
            {
                "method": method,
                "reading": reading,
                "speed": speed,
                "ours": ours,
                "paper": paper,
                "paper_label": label,
                "contrast": compare_rates(ours, paper),
                "within": within(ours, paper),
            }
        )
    return out


def findings(table: list[dict[str, Any]]) -> list[str]:
    """Per method: the readings within the paper's column at every speed, or none."""
    lines = []
    for method, (label, _) in PAPER_COLUMN.items():
        mine = [r for r in table if r["method"] == method]
        if not mine:
            continue
        readings = sorted({r["reading"] for r in mine})
        good = [
            reading
            for reading in readings
            if all(r["within"] for r in mine if r["reading"] == reading)
        ]
        speeds = len({r["speed"] for r in mine})
        if good:
            names = "; ".join(f"*{reading_label(g)}*" for g in good)
            lines.append(
                f"- **{method}** comes within the paper's {label} column at all {speeds} "
                f"speeds with: {names} (the paper's rate inside our exact 95 % interval "
                "at each; consistency, not identity)."
            )
        else:
            lines.append(
                f"- **{method}**: no reading comes within the paper's {label} column at all "
                f"{speeds} speeds."
            )
    return lines


Pair = frozenset[int]
"""Two vehicles, 1-based as summaries number them."""


def linked_pairs(neighbors: Sequence[Sequence[int]]) -> set[Pair]:
    """The pairs the formation graph links (1-based ``neighbors`` lists, Eq. 2): one of
    the two lists the other. Under ``collision_scope = "graph"`` these are the pairs
    whose collision terms are still in some vehicle's problem; every other pair is
    seen by neither of its vehicles."""
    return {frozenset((j + 1, i)) for j, nbrs in enumerate(neighbors) for i in nbrs}


def runs_by_pair_kind(cell: CellRuns, linked: set[Pair]) -> tuple[list[bool], list[bool]]:
    """Per run of ``cell``: whether it has a collision event on a linked pair, and
    whether on a pair the graph does not link."""
    on_linked, on_unlinked = [], []
    for summary in cell.summaries:
        pairs = {frozenset(event["pair"]) for event in summary["collision_events"]}
        on_linked.append(bool(pairs & linked))
        on_unlinked.append(bool(pairs - linked))
    return on_linked, on_unlinked


def pair_contrasts(cells: Sequence[CellRuns]) -> list[dict[str, Any]]:
    """Per method and kind of pair (linked by the graph or not): the runs with an event
    on such a pair under ``collision_scope = "graph"`` against ``"all"``, pooled over
    the speeds and predictions (independent cells: Fisher's exact test on runs, Holm
    over every contrast made).

    The intervention is the scope; the control is the kind of pair: if the graph reading
    collides because the pairs it leaves out of every problem go unchecked, the runs
    colliding on unlinked pairs rise under it and those on linked pairs do not.
    """
    counts: dict[tuple[str, str, str], list[bool]] = {}
    for cell in cells:
        scenario = cell.cell.scenario
        linked = linked_pairs(scenario.formation.graph.neighbors)
        on_linked, on_unlinked = runs_by_pair_kind(cell, linked)
        scope = scenario.controller.collision_scope
        for kind, runs in (("linked", on_linked), ("unlinked", on_unlinked)):
            counts.setdefault((scenario.solver.name, kind, scope), []).extend(runs)
    found: list[tuple[str, str, Rate, Rate]] = []
    for (method, kind, scope), graph in sorted(counts.items()):
        every = counts.get((method, kind, "all"))
        if scope == "graph" and every and graph:
            found.append((method, kind, Rate(sum(graph), len(graph)), Rate(sum(every), len(every))))
    adjusted = holm_adjusted([compare_rates(a, b) for _, _, a, b in found])
    return [
        {"method": method, "kind": kind, "graph": a, "all": b, "contrast": contrast}
        for (method, kind, a, b), contrast in zip(found, adjusted, strict=True)
    ]


PAIR_KIND = {
    "linked": "a pair the graph links (one lists the other)",
    "unlinked": "a pair the graph does not link",
}


def pair_section(contrasts: Sequence[dict[str, Any]]) -> list[str]:
    """The report's section on which pairs collide under each scope."""
    if not contrasts:
        return []
    lines = [
        "## Which pairs collide under each scope",
        "",
        "Runs with a collision event on each kind of pair, pooled over the speeds and "
        "the two predictions; graph neighbours only against every other vehicle "
        "(Fisher's exact test on runs, Holm over the rows). Under *graph neighbours "
        "only*, a pair the graph does not link is in neither vehicle's problem.",
        "",
        "| method | event on | graph neighbours only | every other vehicle | graph against all |",
        "|---|---|---|---|---|",
    ]
    for row in contrasts:
        lines.append(
            f"| {row['method']} | {PAIR_KIND[row['kind']]} | {row['graph'].describe()} "
            f"| {row['all'].describe()} | {row['contrast'].describe('run')} |"
        )
    return [*lines, ""]


def cell_reading(cell: CellRuns) -> Reading:
    """A cell's reading."""
    controller = cell.cell.scenario.controller
    return controller.neighbour_prediction, controller.collision_scope


def write_readings_report(
    result: StudyResult, study: StudySpec, outputs: Mapping[str, Any]
) -> None:
    """``report.md`` beside the study's tables (``outputs``: what
    :func:`~rhc_toolbox.experiments.study_report.write_study_outputs` wrote)."""
    by_cell = {r["cell"]: r for r in outputs["rows"]}
    cells: dict[tuple[str, Reading, float], Mapping[str, Any]] = {}
    for cell in outputs["cells"]:
        scenario = cell.cell.scenario
        key = (scenario.solver.name, cell_reading(cell), float(scenario.current.speed))
        cells[key] = by_cell[cell.cell.key]
    table = rows(cells)
    runs = sum(len(c.summaries) for c in outputs["cells"])
    lines = [f"# {study.name}{QUICK if result.quick else ''}: readings of the paper's RHPSO", ""]
    if result.quick:
        lines += [quick_note(study), ""]
    lines += [
        f"{runs} runs in {len(outputs['cells'])} cells. N_co of N_total corner windows "
        "with its exact (Clopper–Pearson) 95 % interval, beside the paper's count of 90 "
        "and Fisher's exact test of the two (`rhc_toolbox.experiments.stats`; the windows "
        "as trials, as the paper counts them).",
        "",
        "| method | what the collision terms see | V_c (m/s) | N_co / N_total (95 % CI) "
        "| paper | against the paper | paper inside our interval |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in table:
        ours, paper = r["ours"], r["paper"]
        lines.append(
            f"| {r['method']} | {reading_label(r['reading'])} | {r['speed']:g} "
            f"| {ours.describe()} | {r['paper_label']} {paper.k}/{paper.n} "
            f"| {r['contrast'].describe('corner window')} | {'yes' if r['within'] else 'no'} |"
        )
    lines += ["", "## Which reading, if any", "", *findings(table), ""]
    lines += pair_section(pair_contrasts(outputs["cells"]))
    if result.quick:
        lines = [f"{line}{QUICK}" if line.startswith("## ") else line for line in lines]
    text = "\n".join(lines)
    atomic_write(result.root / "report.md", lambda f: f.write(text.encode()))
