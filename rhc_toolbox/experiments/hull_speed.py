"""The hull's speed–turn-rate envelope and what slowing down buys under it:
``rhc-toolbox study hull-speed`` (issue 33, item 7).

Under the surge-first allocation (:mod:`rhc_toolbox.world.hull_control`) the yaw rate the
Otter can turn depends on its speed: thrust spent on surge is not left for the
differential that turns it. :func:`~rhc_toolbox.world.hull_control.turn_rate_envelope`
computes where the hull settles for a held command [u_c, π/2]; the report tabulates and
draws it. The study then runs backends of each family on both plants at the paper's
u_max = 2 m/s and at 1 m/s, on paired seeds, and judges per backend, by Wilcoxon's
signed-rank and McNemar's exact tests with Holm over the backends
(:func:`~rhc_toolbox.experiments.fairness.paired_claims`): "under the hull, u_max = 1
lowers the steady error and the runs colliding" and "the hull raises them against Eq. 1"
at each u_max. Nothing in the report is a number typed in: every claim is a rule over the
study's runs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from rhc_toolbox.experiments.fairness import paired_claims, runs_table
from rhc_toolbox.experiments.runs import CellRuns, StudyResult
from rhc_toolbox.experiments.study_report import QUICK, quick_note
from rhc_toolbox.experiments.studyfile import StudySpec
from rhc_toolbox.files import atomic_write
from rhc_toolbox.plots.hull import plot_turn_envelope
from rhc_toolbox.plots.style import save_png
from rhc_toolbox.stability.gains import check_gains
from rhc_toolbox.world import hull
from rhc_toolbox.world.hull_control import SteadyTurn, turn_rate_envelope

ENVELOPE_SPEEDS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0)
"""The commanded speeds (m/s) the report's envelope is computed at (and max_speed)."""

CellKey = tuple[str, str, float]
"""(solver.name, plant.model, vehicles.u_max) of a cell."""


def cell_key(cell: CellRuns) -> CellKey:
    """The backend, plant and speed bound of a cell."""
    s = cell.cell.scenario
    return s.solver.name, s.plant.model, float(s.vehicles.u_max)


def envelope(plant: Any) -> list[SteadyTurn]:
    """The Otter's envelope under ``plant``'s (a ``[plant]`` table's) bandwidths at the
    paper's ω_c = π/2, at :data:`ENVELOPE_SPEEDS` and the full-thrust speed."""
    speeds = [*ENVELOPE_SPEEDS, hull.max_speed(hull.OTTER)]
    return turn_rate_envelope(
        speeds, math.pi / 2, hull.OTTER, plant.surge_bandwidth, plant.yaw_bandwidth
    )


def envelope_table(turns: Sequence[SteadyTurn]) -> list[str]:
    """The envelope as a markdown table."""
    lines = [
        "| u_c (m/s) | settled u (m/s) | sway v (m/s) | yaw rate r (rad/s) |",
        "|---|---|---|---|",
    ]
    for t in turns:
        lines.append(f"| {t.u_command:.3g} | {t.u:.3f} | {t.v:.3f} | {t.r:.3f} |")
    return lines


def stability_lines(cells: Mapping[CellKey, CellRuns]) -> list[str]:
    """Per speed bound, whether the scenario keeps the paper's Section 3.1 conditions
    (``check-gains``): a bound that breaks one is run all the same, and said so."""
    lines = []
    seen: set[float] = set()
    for (_, _, u_max), cell in cells.items():
        if u_max in seen:
            continue
        seen.add(u_max)
        report = check_gains(cell.cell.scenario, symbolic_points=0, empirical_samples=0)
        broken = [
            f"{c.name} ({c.requirement}: {c.value:.3g} vs {c.bound:.3g})" for c in report.failures
        ]
        lines.append(
            f"- u_max = {u_max:g} m/s: "
            + (
                "keeps Section 3.1's conditions."
                if not broken
                else "breaks " + "; ".join(broken) + "."
            )
        )
    return lines


def findings(cells: Mapping[CellKey, CellRuns], fast: float, slow: float) -> list[str]:
    """Per backend: the slower bound under the hull against the faster; the hull
    against Eq. 1 at each bound."""
    backends = list(dict.fromkeys(name for name, _, _ in cells))

    def pairs(a: tuple[str, float], b: tuple[str, float]) -> list[tuple[str, CellRuns, CellRuns]]:
        return [
            (name, cells[name, *a], cells[name, *b])
            for name in backends
            if (name, *a) in cells and (name, *b) in cells
        ]

    lines = paired_claims(
        f"under the hull, u_max = {slow:g} against {fast:g}",
        pairs(("dynamic", slow), ("dynamic", fast)),
        expected=-1,
    )
    for bound in (fast, slow):
        lines += paired_claims(
            f"the hull against Eq. 1 at u_max = {bound:g}",
            pairs(("dynamic", bound), ("kinematic", bound)),
            expected=1,
            collide=1,
        )
    return lines


def write_hull_speed_report(
    result: StudyResult, study: StudySpec, outputs: Mapping[str, Any]
) -> None:
    """``report.md`` and ``hull_envelope.png`` beside the study's tables (``outputs``:
    what :func:`~rhc_toolbox.experiments.study_report.write_study_outputs` wrote)."""
    rows = {r["cell"]: r for r in outputs["rows"]}
    cells = {cell_key(c): c for c in outputs["cells"]}
    bounds = sorted({u for _, _, u in cells}, reverse=True)
    lines = [f"# {study.name}{QUICK if result.quick else ''}: the hull's envelope and speed", ""]
    if result.quick:
        lines += [quick_note(study), ""]
    any_cell = next(iter(cells.values()), None)
    if any_cell is not None:
        s = any_cell.cell.scenario
        turns = envelope(s.plant)
        at = {round(t.u_command, 9): t for t in turns}
        rates = ", ".join(
            f"{abs(at[round(u, 9)].r):.3f} rad/s at {u:g} m/s" for u in bounds if round(u, 9) in at
        )
        save_png(
            plot_turn_envelope(
                turns,
                {"hull-matched": 0.3},
                {f"a cell's u_max = {u:g} m/s": u for u in bounds},
            ),
            result.root / "hull_envelope.png",
        )
        lines += [
            "## The envelope",
            "",
            "Where the Otter settles under its low-level controller with [u_c, ω_c = π/2] "
            "held for 60 s from rest in still water "
            f"(`rhc_toolbox.world.hull_control.turn_rate_envelope`; k_u = "
            f"{s.plant.surge_bandwidth:g}, k_r = {s.plant.yaw_bandwidth:g} 1/s). The "
            f"controllers plan with ω_max = {s.vehicles.omega_max:.3g} rad/s; the hull "
            f"turns at {rates}; on the spot at most {hull.spin_rate_limit(hull.OTTER):.3f} "
            f"rad/s, and none at the full-thrust {hull.max_speed(hull.OTTER):.3f} m/s.",
            "",
            *envelope_table(turns),
            "",
            "![the speed–turn-rate envelope](hull_envelope.png)",
            "",
        ]
    labelled = [((name, plant, f"{u:g}"), c) for (name, plant, u), c in cells.items()]
    lines += [
        "## The runs",
        "",
        f"{sum(len(c.summaries) for c in cells.values())} runs in {len(cells)} cells, "
        f"{'paired seeds' if study.paired else 'independent seeds'}. Tests: McNemar's "
        "exact test on the runs colliding per seed, Wilcoxon's signed-rank test on the "
        "steady error, Holm over the backends.",
        "",
        *runs_table(("backend", "plant", "u_max (m/s)"), labelled, rows),
        "",
        *stability_lines(cells),
        "",
    ]
    if len(bounds) == 2:
        lines += ["## Findings", "", *findings(cells, bounds[0], bounds[1]), ""]
    if result.quick:
        lines = [f"{line}{QUICK}" if line.startswith("## ") else line for line in lines]
    text = "\n".join(lines)
    atomic_write(result.root / "report.md", lambda f: f.write(text.encode()))


__all__ = [
    "ENVELOPE_SPEEDS",
    "cell_key",
    "envelope",
    "envelope_table",
    "findings",
    "stability_lines",
    "write_hull_speed_report",
]
