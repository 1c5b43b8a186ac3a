"""Aggregation of run summaries into the Table 1-style comparison."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rhc_toolbox.cli import main
from rhc_toolbox.report import aggregate, find_summaries, markdown_table


def fake(solver: str, seed: int, windows: list[int], steady: float) -> dict:
    return {
        "solver": solver,
        "seed": seed,
        "collisions_per_window": windows,
        "steady_error": steady,
        "mean_error": 2 * steady,
        "min_distance": 0.5 + seed,
        "collision_events": [{}] * sum(windows),
        "solve_time_ms": {"median": 1.0 + seed, "p95": 2.0, "max": 3.0},
    }


def test_aggregate_counts_window_observations() -> None:
    rows = aggregate(
        [fake("a", 0, [1, 0, 0], 0.1), fake("a", 1, [1, 1, 0], 0.3), fake("b", 0, [0, 0, 0], 0.2)]
    )
    a, b = rows
    assert (a.solver, a.runs, a.n_co, a.n_total, a.seeds) == ("a", 2, 3, 6, (0, 1))
    assert a.p_ca == pytest.approx(50.0) and a.steady_error == pytest.approx(0.2)
    assert a.min_distance == 0.5 and a.collision_events == 3 and a.median_solve_ms == 1.5
    assert (b.n_co, b.p_ca) == (0, 100.0)
    assert markdown_table(rows).count("\n") == 3


def test_summarize_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for i, windows in enumerate(([0, 1, 0], [0, 0, 0])):
        (tmp_path / f"r{i}").mkdir()
        (tmp_path / f"r{i}" / "summary.json").write_text(json.dumps(fake("pso", i, windows, 0.1)))
    assert len(find_summaries([tmp_path])) == 2
    assert main(["summarize", str(tmp_path)]) == 0
    assert "| pso | 2 | 1 / 6 | 83.3 |" in capsys.readouterr().out
    assert main(["summarize", str(tmp_path / "nothing")]) == 2
