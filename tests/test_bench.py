"""The benchmark harness in --quick mode: shape of its JSON (no timing assertions)."""

from __future__ import annotations

import json

import pytest

from rhc_toolbox.cli import main
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.simd import lane_width
from rhc_toolbox.experiments.bench import limit_loop, load_scenario_like


def test_bench_quick_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--quick", "--json", "--horizons", "10", "--solvers", "pso,smc-pso"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) >= {"machine", "results", "full_run_s", "memory", "pyswarms"}
    assert report["quick"] is True and report["full_run_s"] is None and report["run_s"] > 0
    assert report["run_vs_solves"] >= 1.0  # the steps include their solves
    assert report["machine"]["cores"] >= 1 and report["machine"]["casadi"]
    rows = {(r["solver"], r["horizon"]): r for r in report["results"]}
    assert set(rows) == {("pso", 10), ("smc-pso", 10)}
    for row in rows.values():
        assert 0 < row["median_ms"] <= row["p95_ms"] <= row["max_ms"]
        assert row["solves"] == 50 * 4
        assert row["limit"]["of"] == row["solver"] and row["limit"]["reps"] == 20
        assert 0 < row["limit"]["min_ms"] <= row["limit_ms"] == row["limit"]["ms"]
        assert row["vs_limit"] == pytest.approx(row["median_ms"] / row["limit_ms"])
        # the lane limit: the lane cost, ceil(50 / W) calls per generation
        assert row["limit"]["lane_calls"] == 51 * -(-50 // lane_width())
        assert row["vs_lane_limit"] == pytest.approx(row["median_ms"] / row["limit"]["lane_ms"])
    assert rows["pso", 10]["limit"]["cost_calls"] == 51 * 50
    assert rows["pso", 10]["limit"]["initialisation_calls"] == 0
    assert rows["smc-pso", 10]["limit"]["cost_calls"] == 51 * 50
    assert rows["smc-pso", 10]["limit"]["initialisation_calls"] == 100 * 3 + 50
    W = lane_width()  # Alg. 2's candidates through their lane form too
    assert rows["smc-pso", 10]["limit"]["lane_initialisation_calls"] == 3 * -(-100 // W) + -(
        -50 // W
    )
    assert rows["pso", 10]["limit"]["lane_initialisation_calls"] == 0
    assert set(rows["smc-pso", 10]["components_ms"]) >= {
        "initialisation",
        "collision_check",
        "optimisation",
    }
    assert report["memory"]["solves"] == 100
    paired = report["paired"]
    assert paired["snapshots"] == 10 and paired["rounds"] == 2
    for name in ("pso", "smc-pso"):
        assert paired["median_ms"][name] > 0 and paired["limit_ms"][name] > 0
        assert paired["vs_limit"][name] > 0
    assert paired["smc_pso_vs_pso"] > 0
    # safe-pso against smc-pso as the swarm grows: the generated layouts' problems hold
    # every other vehicle, and the ratio is of the two medians of the same run
    vehicles = report["vehicles"]
    assert [(r["vehicles"], r["others"]) for r in vehicles] == [(4, 3), (7, 6)]
    for r in vehicles:
        assert r["ratio"] == pytest.approx(r["safe_pso_ms"] / r["smc_pso_ms"])


def test_bench_without_smc_pso_still_times_the_paper_run(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["bench", "--quick", "--horizons", "10", "--solvers", "ipopt"]) == 0
    out = capsys.readouterr().out
    assert "| ipopt | 10 |" in out and "smc-pso closed-loop run (10 s scenario)" in out
    assert "(pso's) |" in out  # ipopt is set against the pso limit loop


def test_limit_loop_runs_and_counts(paper: Scenario) -> None:
    short = load_scenario_like(paper, 5)
    for name, init_calls in (("pso", 0), ("rhpso", 0), ("smc-pso", 100 * 3 + 50)):
        limit = limit_loop(short, name, reps=3)
        assert limit is not None
        assert limit["cost_calls"] == 51 * 50 and limit["initialisation_calls"] == init_calls
        assert limit["reps"] == 3 and 0 < limit["min_ms"] <= limit["ms"] < 1e4
    assert limit_loop(short, "ipopt", reps=3) is None


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--horizons", "10,x"], "--horizons"),
        (["--horizons", "0"], "in 1..100"),
        (["--horizons", "10,101"], "in 1..100"),
        (["--solvers", "nope"], "nope"),
    ],
)
def test_bench_bad_arguments(
    args: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["bench", "--quick", *args]) == 2
    assert words in capsys.readouterr().err


def test_bench_times_every_family_on_the_same_snapshots(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = ["bench", "--quick", "--json", "--horizons", "10", "--solvers", "pso,mppi,cem,sqp,ipopt"]
    assert main(args) == 0
    family = json.loads(capsys.readouterr().out)["backends"]
    assert family["snapshots"] == 5 and family["rounds"] == 1 and family["horizon"] == 10
    rows = {r["solver"]: r for r in family["rows"]}
    assert list(rows) == ["pso", "mppi", "cem", "sqp", "ipopt"]
    assert rows["pso"]["evaluations"] == 51 * 50  # the paper's budget, both families
    assert rows["mppi"]["evaluations"] == rows["cem"]["evaluations"] == 50 * 50 + 2
    for r in rows.values():  # samples × horizon per second of solve
        assert r["rollout_steps_per_s"] == pytest.approx(
            r["evaluations"] * 10 / (r["median_ms"] / 1e3)
        )
        assert r["vs_pso"] == pytest.approx(r["median_ms"] / rows["pso"]["median_ms"])
    assert rows["ipopt"]["vs_ipopt"] == 1.0 and rows["sqp"]["vs_ipopt"] > 0
    assert rows["mppi"]["vs_ipopt"] is None  # only the gradient backends beside ipopt
