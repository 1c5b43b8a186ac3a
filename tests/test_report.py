"""Aggregation of run summaries into the Table 1-style comparison."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from rhc_toolbox.cli import main
from rhc_toolbox.experiments.report import aggregate, find_summaries, markdown_table
from rhc_toolbox.experiments.stats import Rate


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
    table = markdown_table(rows)
    assert table.count("\n") == 3
    # runs with a collision event and their exact (Clopper–Pearson) interval: 2 of 2 runs
    # give [2.5^(1/2), 1] = [16, 100] %; 0 of 1 gives [0, 1 − 0.025] = [0, 98] %
    assert a.colliding == Rate(2, 2) and b.colliding == Rate(0, 1)
    assert "| 2/2 [16, 100] % |" in table and "| 0/1 [0, 98] % |" in table
    assert a.steady_interval[0] <= 0.2 <= a.steady_interval[1]
    assert all(math.isnan(v) for v in b.steady_interval)  # one run: no interval


def test_summarize_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for i, windows in enumerate(([0, 1, 0], [0, 0, 0])):
        (tmp_path / f"r{i}").mkdir()
        (tmp_path / f"r{i}" / "summary.json").write_text(json.dumps(fake("pso", i, windows, 0.1)))
    assert len(find_summaries([tmp_path])) == 2
    assert main(["summarize", str(tmp_path)]) == 0
    assert "| 2 | 1 / 6 | 83.3 | 1/2 [1, 99] % | 0.100 [0.100, 0.100] |" in capsys.readouterr().out
    assert main(["summarize", str(tmp_path / "nothing")]) == 2


def test_cells_are_never_merged(tmp_path: Path) -> None:
    """Two cells of one backend (other generations, other current) stay two rows."""
    summaries = []
    for i, (generations, speed) in enumerate([(50, 0.4), (100, 0.4), (50, 0.2), (50, 0.4)]):
        s = fake("pso", i, [i % 2, 0, 0], 0.1 * (i + 1))
        s.update(
            config_hash=f"h{generations}-{speed}",
            current_speed=speed,
            horizon=10,
            estimator="truth",
            solver_options={"generations": generations, "particles": 50},
            estimator_options={},
        )
        summaries.append(s)
    rows = aggregate(summaries)
    assert [(r.runs, r.current_speed) for r in rows] == [(2, 0.4), (1, 0.4), (1, 0.2)]
    assert rows[0].seeds == (0, 3) and rows[0].n_co == 1
    assert rows[1].differs == "solver.generations=100" and rows[0].differs.endswith("=50")
    table = markdown_table(rows)
    assert table.count("| pso | truth |") == 3 and "h100-0.4"[:8] in table


def test_real_runs_of_two_cells_get_two_hashes() -> None:
    from rhc_toolbox import load_scenario, simulate

    base = load_scenario("paper-square", duration=0.2, **{"solver.compiled": False})
    a = simulate(base, solver="pso", seed=0).summary()
    b = simulate(base, solver="pso", seed=1).summary()
    c = simulate(
        load_scenario("paper-square", duration=0.2, **{"solver.generations": 3}), solver="pso"
    ).summary()
    assert a["config_hash"] == b["config_hash"] != c["config_hash"]
    assert a["solver_options"]["generations"] == 50 and c["solver_options"]["generations"] == 3
    assert len(aggregate([a, b, c])) == 2


def test_summary_problem_names_what_is_missing_or_of_the_wrong_kind() -> None:
    from rhc_toolbox.experiments.report import summary_problem

    good = fake("pso", 0, [0, 0, 0], 0.1)
    assert summary_problem(good) is None
    assert summary_problem({**good, "min_distance": None}) is None  # one vehicle: no pairs
    assert summary_problem([good]) == "a JSON list, not an object"
    missing = {k: v for k, v in good.items() if k not in ("seed", "steady_error")}
    assert summary_problem(missing) == "missing seed, steady_error"
    wrong = {**good, "steady_error": "0.1", "solve_time_ms": {"p95": 1.0}, "seed": True}
    assert summary_problem(wrong) == "wrong kind of seed, steady_error, solve_time_ms"


def test_read_summaries_skips_bad_files_and_load_summaries_warns(tmp_path: Path) -> None:
    from rhc_toolbox.errors import SummaryWarning
    from rhc_toolbox.experiments.report import load_summaries, read_summaries

    for name, text in {
        "good": json.dumps(fake("pso", 0, [0, 1, 0], 0.1)),
        "cut": json.dumps(fake("pso", 1, [0, 1, 0], 0.1))[:30],
        "other": '{"name": "not a run"}',
        "binary": "",
    }.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(text)
    (tmp_path / "binary" / "summary.json").write_bytes(b"\xff\xfe\x00")
    summaries, skipped = read_summaries([tmp_path])
    assert [s["seed"] for s in summaries] == [0]
    reasons = {path.parent.name: reason for path, reason in skipped}
    assert reasons["binary"] == "not readable (UnicodeDecodeError)"
    assert reasons["cut"].startswith("not valid JSON, truncated? (")
    assert reasons["other"].startswith("not a run summary (missing solver, seed, ")
    with pytest.warns(SummaryWarning) as record:
        assert len(load_summaries([tmp_path])) == 1
    assert [str(w.message).split(":")[0] for w in record] == [
        f"skipped {tmp_path / name / 'summary.json'}" for name in ("binary", "cut", "other")
    ]


def test_find_summaries_sees_study_runs_in_their_table_order(tmp_path: Path) -> None:
    from rhc_toolbox.experiments.report import find_summaries

    study = tmp_path / "study"
    cells = ["b" * 16, "a" * 16]  # the study's table order, not the folders' name order
    for cell in cells:
        (study / "runs" / cell).mkdir(parents=True)
        for i in (0, 2, 10):
            (study / "runs" / cell / f"{i}.json").write_text("{}")
        (study / "runs" / cell / ".0.json.tmp1234").write_text("{")  # a writer's staging
    (study / "study.json").write_text(json.dumps({"name": "s", "cells": cells}))
    (study / "runs" / "notacell").mkdir()
    (study / "runs" / "notacell" / "0.json").write_text("{}")
    (study / "options.json").write_text("{}")
    (tmp_path / "single").mkdir()
    (tmp_path / "single" / "summary.json").write_text("{}")
    found = [p.relative_to(tmp_path).as_posix() for p in find_summaries([tmp_path, study])]
    assert found == [
        "single/summary.json",
        *[f"study/runs/{cell}/{i}.json" for cell in cells for i in (0, 2, 10)],
    ]


def test_aggregate_without_distances_gives_nan() -> None:
    rows = aggregate([{**fake("pso", 0, [0, 0, 0], 0.1), "min_distance": None}])
    assert rows[0].min_distance != rows[0].min_distance
    assert "| nan |" in markdown_table(rows)
