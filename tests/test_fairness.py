"""The fairness study (issue 33, item 5): its cells, and how its report judges them.

The report's claims are checked on hand-made runs whose answers are known: McNemar's
exact p for the discordant seeds, Holm over the contrasts of a line, and the verdict's
direction (a larger d_safe *raising* the steady error is the claim there)."""

from __future__ import annotations

from typing import Any

import pytest

from rhc_toolbox.experiments.fairness import (
    PAPER_D_SAFE,
    CellKey,
    cell_key,
    d_safe_findings,
    paired_colliding,
    table,
    warm_start_findings,
)
from rhc_toolbox.experiments.runs import CellRuns
from rhc_toolbox.experiments.studyfile import read_study

SEEDS = list(range(10))


@pytest.fixture(scope="module")
def cells() -> dict[CellKey, Any]:
    """The bundled study's twelve cells (quick scenarios), by their fairness key."""
    spec = read_study("fairness")
    return {cell_key(CellRuns(c, 0, (), (), ())): c for c in spec.cells(quick=True)}


def runs(cell: Any, colliding: int, steady: list[float]) -> CellRuns:
    """Ten runs on seeds 0–9, the first ``colliding`` with a collision event."""
    summaries = tuple(
        {"seed": k, "collision_events": [{}] if k < colliding else [], "steady_error": v}
        for k, v in zip(SEEDS, steady, strict=True)
    )
    return CellRuns(cell, len(SEEDS), summaries, tuple(SEEDS), ())


def test_the_study_has_every_method_at_both_distances_and_two_warm_baselines(
    cells: dict[CellKey, Any],
) -> None:
    rho, dt, u_max = 0.5, 0.2, 2.0  # the paper scenario
    assert pytest.approx(2 * (rho + dt * u_max)) == PAPER_D_SAFE
    methods = {(n, o) for n, o, _, _ in cells}
    assert methods == {
        ("pso", "tracking"),
        ("pso", "shared"),
        ("rhpso", "shared"),
        ("smc-pso", "shared"),
        ("safe-pso", "shared"),
    }
    for name, objective in methods:
        assert (name, objective, 1.4, False) in cells
        assert (name, objective, 1.8, False) in cells
    assert {k for k in cells if k[3]} == {
        ("rhpso", "shared", 1.4, True),
        ("smc-pso", "shared", 1.4, True),
    }
    assert read_study("fairness").paired


def test_a_warm_start_that_avoids_every_collision_is_found_by_mcnemar(
    cells: dict[CellKey, Any],
) -> None:
    """rhpso cold collides on 8 of 10 seeds, warm on none: 8 discordant seeds all one
    way, McNemar's exact p = 2·0.5⁸ = 0.0078; smc-pso's 2 vs 1 is not a difference, so
    over the two the claim is not shown; Holm doubles the smaller p."""
    flat = [0.07] * 10
    made = {
        ("rhpso", "shared", 1.4, True): runs(cells["rhpso", "shared", 1.4, True], 0, flat),
        ("rhpso", "shared", 1.4, False): runs(cells["rhpso", "shared", 1.4, False], 8, flat),
        ("smc-pso", "shared", 1.4, True): runs(cells["smc-pso", "shared", 1.4, True], 1, flat),
        ("smc-pso", "shared", 1.4, False): runs(cells["smc-pso", "shared", 1.4, False], 2, flat),
    }
    rhpso = paired_colliding(
        made["rhpso", "shared", 1.4, True], made["rhpso", "shared", 1.4, False]
    )
    assert rhpso is not None and rhpso.p_value == pytest.approx(2 * 0.5**8)
    lines = warm_start_findings(made, 1.4)
    fewer = next(line for line in lines if "fewer runs collide" in line)
    assert "— **not shown**" in fewer
    assert f"p = {2 * 2 * 0.5**8:.2g}" in fewer  # Holm over the two baselines
    assert "rhpso: differs (0/10 vs 8/10; 0 seeds in the first only, 8 in the second" in fewer
    alone = warm_start_findings({k: v for k, v in made.items() if k[0] == "rhpso"}, 1.4)
    assert "— **reproduced**" in alone[0]


def test_a_larger_d_safe_raising_the_error_is_the_claim_and_lowering_it_contradicts(
    cells: dict[CellKey, Any],
) -> None:
    """Ten seeds whose steady error is 0.01 higher at 1.8 m (Wilcoxon's exact p =
    2/2¹⁰): "the steady error is higher" is reproduced; 0.01 lower contradicts it."""
    base = [0.05 + 0.003 * k for k in SEEDS]
    key = ("smc-pso", "shared")

    def finding(shifted: list[float]) -> str:
        made = {
            (*key, 1.8, False): runs(cells[(*key, 1.8, False)], 0, shifted),
            (*key, 1.4, False): runs(cells[(*key, 1.4, False)], 0, base),
        }
        line = d_safe_findings(made, 1.4)[1]
        assert "the steady error is higher" in line
        return line

    higher = finding([v + 0.01 for v in base])
    assert "— **reproduced**" in higher and "Wilcoxon p = 0.002" in higher
    assert "— **contradicted**" in finding([v - 0.01 for v in base])


def test_the_table_counts_runs_colliding_beside_the_windows(cells: dict[CellKey, Any]) -> None:
    key: CellKey = ("rhpso", "shared", 1.8, False)
    cell = runs(cells[key], 3, [0.06] * 10)
    row = {"runs": 10, "N_co": 4, "N_total": 30, "steady_error": 0.06}
    row |= {"steady_low": 0.06, "steady_high": 0.06}
    lines = table({key: cell}, {cell.cell.key: row})
    assert lines[2] == "| rhpso | 1.8 | off | 10 | 3 | 4 / 30 | 0.060 [0.060, 0.060] |"
