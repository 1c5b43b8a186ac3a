"""Every cell of a paired study against a reference cell: ``contrasts.md``.

A study with ``paired = true`` runs seed i in every cell, so each cell can be compared
with a reference on the same seeds: its runs colliding by McNemar's exact test and its
steady error by Wilcoxon's signed-rank test with a paired bootstrap interval
(:mod:`rhc_toolbox.experiments.stats`), each Holm-adjusted over the group's cells. With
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
from rhc_toolbox.experiments.stats import holm_adjusted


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


def against_first(cells: Sequence[CellRuns], axes: Sequence[str]) -> list[str]:
    """One line per cell after the first: its runs colliding and steady error against
    the first cell's on the shared seeds, Holm-adjusted over the cells (each measure
    separately); empty when fewer than two cells or no test can be made."""
    if len(cells) < 2:
        return []
    reference, others = cells[0], cells[1:]
    rates = [paired_colliding(c, reference) for c in others]
    steady = [steady_contrast(c, reference) for c in others]
    if any(r is None for r in rates) or any(s is None for s in steady):
        return []
    rates_adj = holm_adjusted([r for r in rates if r is not None])
    steady_adj = holm_adjusted([s for s in steady if s is not None])
    lines = [
        f"Each cell against **{cell_label(reference, axes)}** on the seeds both ran: runs "
        "colliding by McNemar's exact test, the steady error by Wilcoxon's signed-rank "
        f"test with a paired bootstrap interval; Holm over the {len(others)} cells for each.",
        "",
    ]
    for cell, rate, error in zip(others, rates_adj, steady_adj, strict=True):
        lines.append(
            f"- **{cell_label(cell, axes, reference)}**: runs colliding {rate.describe()}; "
            f"steady error {error.describe()}."
        )
    return lines


def contrast_lines(cells: Sequence[CellRuns], axis_paths: Sequence[Sequence[str]]) -> list[str]:
    """:func:`against_first` for each of :func:`groups`, a blank line between."""
    axes = [p for paths in axis_paths for p in paths]
    lines: list[str] = []
    for group in groups(cells, axis_paths):
        found = against_first(group, axes)
        if found:
            lines += [*found, ""]
    return lines


__all__ = ["against_first", "cell_label", "contrast_lines", "groups"]
