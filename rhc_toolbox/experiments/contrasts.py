"""Every cell of a paired study against a reference cell: ``contrasts.md``.

A study with ``paired = true`` runs seed i in every cell, so each cell can be compared
with a reference on the same seeds: its runs colliding by McNemar's exact test and its
steady error by Wilcoxon's signed-rank test with a paired bootstrap interval
(:mod:`rhc_toolbox.experiments.stats`), each Holm-adjusted over every tested cell of
the study (one family per measure: a claim "for every backend" is one claim). With
one axis the reference is the study's first cell; with several, the cells are grouped by
the first axis's value (a backend, say) and each group's first cell is its reference, so
"each link setting against perfect links, per backend" is what is tested. The ``table``,
``cells`` and ``backends`` reports write it beside their tables, so an ablation's "what each
ingredient buys" is a set of tests, not a reading of the table.
"""

from __future__ import annotations

from collections.abc import Sequence

from rhc_toolbox.experiments.fairness import paired_colliding
from rhc_toolbox.experiments.paper_report import steady_contrast
from rhc_toolbox.experiments.runs import CellRuns
from rhc_toolbox.experiments.stats import (
    MeanContrast,
    PairedContrast,
    PairedRateContrast,
    holm_adjusted,
)


def cell_label(cell: CellRuns, axes: Sequence[str], reference: CellRuns | None = None) -> str:
    """The cell by its axis values (``path = value``, comma-separated); with a
    ``reference``, only those that differ from its values."""
    label = cell.cell.label
    other = reference.cell.label if reference is not None else {}
    shown = [p for p in axes if p in label and (reference is None or label[p] != other.get(p))]
    return ", ".join(f"{p} = {label[p]}" for p in shown) or cell.cell.key


def groups(cells: Sequence[CellRuns], axis_paths: Sequence[Sequence[str]]) -> list[list[CellRuns]]:
    """The cells in groups that share the first axis's values (one group with a single
    axis), in study order."""
    if len(axis_paths) < 2:
        return [list(cells)]
    first = axis_paths[0]
    out: dict[tuple[object, ...], list[CellRuns]] = {}
    for cell in cells:
        out.setdefault(tuple(cell.cell.label.get(p) for p in first), []).append(cell)
    return list(out.values())


Tested = tuple[
    CellRuns, list[CellRuns], list[PairedRateContrast], list[PairedContrast | MeanContrast]
]
"""A group's reference, its other cells and their raw contrasts (runs colliding, steady
error), before any correction."""


def _tested(cells: Sequence[CellRuns]) -> Tested | None:
    """Each cell after the first against the first, uncorrected; None when fewer than
    two cells or a contrast cannot be made (too few shared seeds)."""
    if len(cells) < 2:
        return None
    reference, others = cells[0], list(cells[1:])
    rates = [paired_colliding(c, reference) for c in others]
    steady = [steady_contrast(c, reference) for c in others]
    if any(r is None for r in rates) or any(s is None for s in steady):
        return None
    return (
        reference,
        others,
        [r for r in rates if r is not None],
        [s for s in steady if s is not None],
    )


def _lines(tested: Tested, axes: Sequence[str], family: int, of_study: bool) -> list[str]:
    """The heading and one line per cell of a group whose contrasts are already
    Holm-adjusted over ``family`` cells (the group's, or the study's)."""
    reference, others, rates, steady = tested
    holm = (
        f"Holm over the {family} cells{' of the study' if of_study else ''} for each"
        if family > 1
        else "one cell, so no correction"
    )
    lines = [
        f"Each cell against **{cell_label(reference, axes)}** on the seeds both ran: runs "
        "colliding by McNemar's exact test, the steady error by Wilcoxon's signed-rank "
        f"test with a paired bootstrap interval; {holm}.",
        "",
    ]
    for cell, rate, error in zip(others, rates, steady, strict=True):
        lines.append(
            f"- **{cell_label(cell, axes, reference)}**: runs colliding {rate.describe()}; "
            f"steady error {error.describe()}."
        )
    return lines


def against_first(cells: Sequence[CellRuns], axes: Sequence[str]) -> list[str]:
    """One line per cell after the first: its runs colliding and steady error against
    the first cell's on the shared seeds, Holm-adjusted over the cells (each measure
    separately); empty when fewer than two cells or no test can be made."""
    tested = _tested(cells)
    if tested is None:
        return []
    reference, others, rates, steady = tested
    adjusted = (reference, others, holm_adjusted(rates), holm_adjusted(steady))
    return _lines(adjusted, axes, len(others), of_study=False)


def contrast_lines(cells: Sequence[CellRuns], axis_paths: Sequence[Sequence[str]]) -> list[str]:
    """:func:`against_first` for each of :func:`groups`, a blank line between, with the
    Holm correction over every tested cell of the study (each measure separately): a
    claim "for every backend" is one family, not one per backend. Groups whose contrasts
    cannot be made are left out."""
    axes = [p for paths in axis_paths for p in paths]
    found = [t for t in (_tested(g) for g in groups(cells, axis_paths)) if t is not None]
    rates = holm_adjusted([r for t in found for r in t[2]])
    steady = holm_adjusted([s for t in found for s in t[3]])
    family, lines, k = len(rates), [], 0
    for reference, others, _, _ in found:
        n = len(others)
        adjusted = (reference, others, rates[k : k + n], steady[k : k + n])
        lines += [*_lines(adjusted, axes, family, of_study=len(found) > 1), ""]
        k += n
    return lines


__all__ = ["against_first", "cell_label", "contrast_lines", "groups"]
