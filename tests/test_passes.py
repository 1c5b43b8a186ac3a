"""The case-control audit of passes and the counterfactual replays of collisions
(issue 33, items 2 and 3): definitions on hand-made traces, the tests' known values,
and the quick study end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox.experiments import passes
from rhc_toolbox.experiments.passes import (
    PLACEBO,
    PassAudit,
    ReplayOutcome,
    case_control,
    find_passes,
    intervention_findings,
    judge_interventions,
)
from rhc_toolbox.scenarios import load_scenario
from rhc_toolbox.sim.loop import simulate
from rhc_toolbox.sim.replay import Intervention, replay
from tests.helpers import run_cli

DT = 0.2


def straight_traces(n_steps: int = 800) -> dict[str, np.ndarray]:
    """Three vehicles on the paper scenario's clock (switches at 80 and 120 s): 0 and 1
    swap sides around 85 s (1 passes 0 along x), 2 stays far to the side of both."""
    time = np.arange(n_steps + 1) * DT
    states = np.zeros((n_steps + 1, 3, 3))
    states[:, 0, 0] = 0.0
    states[:, 1, 0] = np.clip(time - 85.0, -10.0, 10.0)  # from −10 m to +10 m of vehicle 0
    states[:, 1, 1] = 1.0
    states[:, 2, 1] = 30.0
    slack = np.full((n_steps, 3, 3), 5.0)
    slack[:, np.arange(3), np.arange(3)] = np.nan
    return {
        "time": time,
        "states": states,
        "pair_slack": slack,
        "best_repaired": np.zeros((n_steps, 3), dtype=np.int64),
    }


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return load_scenario("paper-square", **{"solver.name": "smc-pso"})


def test_a_pass_is_a_pair_that_swaps_sides_and_a_case_is_one_that_collides(scenario) -> None:  # type: ignore[no-untyped-def]
    traces = straight_traces()
    # vehicle 0 planned on d_safe of vehicle 1 at 84.0 s (0.6 s before the collision)
    traces["pair_slack"][420, 0, 1] = 1e-6
    # and vehicle 1 inside d_safe of 0 at 74.0 s: 10.6 s before, outside both spans
    traces["pair_slack"][370, 1, 0] = -0.2
    # vehicle 2's plan came inside d_safe of 0 at 70 s: another pair, another window
    traces["pair_slack"][350, 2, 0] = -0.3
    summary = {"seed": 7, "collision_events": [{"pair": [1, 2], "start": 84.6}]}
    found, not_passes = find_passes(summary, traces, scenario, run=3)
    assert not_passes == 0
    assert [(p.pair, p.switch, p.case) for p in found] == [((0, 1), 80.0, True)]
    (case,) = found
    assert (case.run, case.seed, case.reference) == (3, 7, 84.6)
    exposed = {name for name, flag in case.exposures.items() if flag}
    assert exposed == {"plan on d_safe (0–2 s before)"}


def test_a_control_is_referred_to_its_closest_approach_and_its_exposures_to_that(
    scenario,  # type: ignore[no-untyped-def]
) -> None:
    traces = straight_traces()
    traces["pair_slack"][410, 1, 0] = -0.1  # 1's plan inside d_safe of 0 at 82.0 s
    traces["best_repaired"][380, 0] = 1  # 0 applied a repaired particle at 76 s
    traces["best_repaired"][415, 2] = 1  # vehicle 2's repair is not the pair's
    found, _ = find_passes({"seed": 1, "collision_events": []}, traces, scenario, run=0)
    (control,) = found
    assert not control.case and control.reference == pytest.approx(85.0)
    exposed = {name for name, flag in control.exposures.items() if flag}
    assert exposed == {
        "plan inside d_safe (2–10 s before)",
        "repaired plan applied (2–10 s before)",
    }


def test_a_collision_of_a_pair_that_did_not_swap_is_counted_apart(scenario) -> None:  # type: ignore[no-untyped-def]
    traces = straight_traces()
    summary = {"seed": 1, "collision_events": [{"pair": [1, 3], "start": 82.0}]}
    found, not_passes = find_passes(summary, traces, scenario, run=0)
    assert not_passes == 1 and [p.pair for p in found] == [(0, 1)]


def synthetic(case: bool, exposed: bool, run: int = 0) -> PassAudit:
    return PassAudit(
        run, run, (0, 1), 80.0, case, 84.0, dict.fromkeys(passes.exposure_names(), exposed)
    )


def test_case_control_gives_fishers_p_holm_adjusted_over_the_exposures() -> None:
    """8 of 10 cases and 2 of 10 controls exposed: Fisher's two-sided p = 0.0230 (the
    textbook table), × 6 by Holm when all six exposures have it (capped at 1 above)."""
    audits = [synthetic(True, i < 8) for i in range(10)]
    audits += [synthetic(False, i < 2) for i in range(10)]
    contrasts = case_control(audits)
    assert len(contrasts) == 6
    for contrast in contrasts:
        c = contrast.contrast
        assert (c.a.k, c.a.n, c.b.k, c.b.n) == (8, 10, 2, 10)
        assert c.p_value == pytest.approx(6 * 0.02301, rel=1e-3)
        low, high = c.odds_interval
        assert 1 < low < c.odds_ratio < high
    assert case_control(audits[:10]) == []  # no controls: no table


def outcomes(
    avoided: dict[str, list[int]], draws: int
) -> dict[tuple[str, str, int], ReplayOutcome]:
    """Case i of label L avoided in its first avoided[L][i] draws (``none``: one draw)."""
    out = {}
    for label, per_case in avoided.items():
        n = 1 if label == "none" else draws
        for i, k in enumerate(per_case):
            for d in range(n):
                out[(f"case{i}", label, d)] = ReplayOutcome(
                    f"case{i}", label, d, collided=d >= k, closest_m=1.0
                )
    return out


def test_each_intervention_is_judged_per_case_against_the_placebo() -> None:
    """10 cases, 10 draws: the placebo avoids none, repair off 1, 2, …, 10 of case i's
    draws — ten positive, distinct differences, so Wilcoxon's exact two-sided p is
    2/2¹⁰ = 0.00195, × 5 by Holm (the smallest of five); the other changes equal the
    placebo (p = 1). The mean share and its interval are over the cases."""
    cases = 10
    keys = [f"case{i}" for i in range(cases)]
    zeros = [0] * cases
    avoided = {label: zeros for label in passes.INTERVENTIONS}
    avoided["repair off"] = list(range(1, cases + 1))
    judged = judge_interventions(keys, outcomes(avoided, 10))
    by = {j.label: j for j in judged}
    assert by["none"].against_placebo is None and by[PLACEBO].against_placebo is None
    repair = by["repair off"].against_placebo
    assert repair is not None and repair.p_value == pytest.approx(5 * 2 / 2**10)
    assert repair.differs and repair.direction == 1
    assert repair.mean_difference == pytest.approx(0.55)
    assert (by["repair off"].avoided.k, by["repair off"].avoided.n) == (55, 100)
    low, high = by["repair off"].interval
    assert low < 0.55 < high
    smc = by["SMC off"].against_placebo
    assert smc is not None and not smc.differs and smc.p_value == 1.0
    lines = intervention_findings(judged)
    assert lines[0].startswith("- The unchanged replay reproduced every collision (10 of 10)")
    assert lines[1].startswith(
        "- Re-drawn random numbers alone, with nothing else changed, avoid 0 % of a case's"
    )
    assert lines[2].startswith("- **repair off** avoids more collisions than the placebo")
    assert lines[3].startswith("- **repair off** avoids the largest share: 55 %")
    assert "more than re-drawn random numbers alone do (Wilcoxon" in lines[3]


def test_an_unchanged_replay_that_avoids_a_collision_says_the_table_does_not_hold() -> None:
    keys = [f"case{i}" for i in range(4)]
    judged = judge_interventions(
        keys, outcomes({label: [1, 0, 0, 0] for label in passes.INTERVENTIONS}, 2)
    )
    assert "do not reproduce the recorded runs" in intervention_findings(judged)[0]


def test_one_case_is_reported_but_not_tested() -> None:
    judged = judge_interventions(
        ["case0"], outcomes({label: [0] for label in passes.INTERVENTIONS}, 2)
    )
    assert all(j.against_placebo is None for j in judged)
    assert intervention_findings(judged)[-1] == (
        "- Too few cases to test a change against the placebo."
    )


def test_a_case_is_replayed_under_every_arm_with_the_streams_re_drawn_per_draw() -> None:
    task = passes.ReplayTask("k", {}, 0, 0, 1, (0, 1), False, draws=3)
    arms = task.arms()
    others = [label for label in passes.INTERVENTIONS if label != "none"]
    assert arms[0] == ("none", 0) and len(arms) == 1 + 3 * len(others)
    assert passes.intervention_for("none", (0, 1)).reseed is None
    placebo = passes.intervention_for(PLACEBO, (0, 1), 2)
    assert (placebo.reseed, placebo.vehicles, placebo.solver, placebo.changes) == (
        2, (0, 1), None, {}
    )  # fmt: skip
    unranked = passes.intervention_for("repaired particles unranked", (2, 3), 1)
    assert unranked.changes == {"rank_repaired": False} and unranked.reseed == 1


def test_pair_slack_is_plan_slack_per_neighbour_for_six_vehicles() -> None:
    run = simulate(
        load_scenario("crossing", duration=44.0, **{"solver.particles": 20}), diagnostics=True
    )
    slack = run.pair_slack
    assert slack.shape == (220, 6, 6)
    assert np.isnan(slack[:, np.arange(6), np.arange(6)]).all()
    assert np.array_equal(np.nanmin(slack, axis=2), run.plan_slack)  # no fallback here
    assert run.fallbacks.sum() == 0
    # per neighbour, not the minimum: where a plan passes close to one vehicle, others
    # are metres further
    close = np.nanmin(slack, axis=2) < 0.5
    spread = np.nanmax(slack, axis=2) - np.nanmin(slack, axis=2)
    assert close.any() and np.all(spread[close] > 1.0) and np.median(spread[close]) > 3.0
    without = simulate(load_scenario("crossing", duration=2.0, **{"solver.particles": 20}))
    assert without.pair_slack.shape == (10, 6, 6) and np.isnan(without.pair_slack).all()


def test_re_drawn_random_streams_change_only_the_vehicles_they_are_drawn_for() -> None:
    run = simulate(load_scenario("paper-square", duration=6.0, **{"solver.name": "smc-pso"}))
    again = replay(run, at=2.0, intervention=Intervention(reseed=1, vehicles=(0, 3)))
    k = again.start
    assert np.array_equal(again.result.inputs[k, [1, 2]], run.inputs[k, [1, 2]])
    assert not np.array_equal(again.result.inputs[k, 0], run.inputs[k, 0])
    assert not np.array_equal(again.result.inputs[k, 3], run.inputs[k, 3])
    assert Intervention(reseed=1, vehicles=(0, 3)).describe() == (
        "random streams re-drawn (1) (vehicles 1, 4)"
    )


def test_the_quick_passes_study_replays_its_cases_and_resumes_them(tmp_path: Path) -> None:
    out = tmp_path / "passes"
    first = run_cli("study", "passes", "--quick", "--quiet", "--out", str(out))
    assert first.returncode == 0, first.stderr
    report = (out / "report.md").read_text()
    assert report.startswith("# passes (quick): a smoke test of the report, not its findings")
    assert "### Case-control: what the colliding passes had that the others did not" in report
    assert "The unchanged replay reproduced every collision" in report
    assert "![exposures and replays](passes.png)" in report and (out / "passes.png").stat().st_size
    files = sorted((out / "replays").glob("*.json"))
    records = [json.loads(f.read_text()) for f in files]
    arms = 1 + passes.DRAWS * (len(passes.INTERVENTIONS) - 1)
    assert len(files) >= 1 and all(len(r["outcomes"]) == arms for r in records)
    stamps = [f.stat().st_mtime_ns for f in files]
    again = run_cli("study", "passes", "--quick", "--quiet", "--resume", "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert [f.stat().st_mtime_ns for f in files] == stamps  # read back, not replayed
    assert (out / "report.md").read_text() == report
    assert not any(math.isnan(o["closest_m"]) for o in records[0]["outcomes"])
    assert not any(o["error"] for r in records for o in r["outcomes"])


def test_the_figure_draws_the_reports_shares() -> None:
    from rhc_toolbox.plots.passes import plot_passes

    fig = plot_passes(
        {"plan on d_safe (2–10 s before)": ((35, 73, 0.36, 0.60), (285, 623, 0.42, 0.50))},
        {"none": (0, 73, 0.0, 0.05), PLACEBO: (58, 73, 0.68, 0.88), "rhpso": (66, 73, 0.81, 0.96)},
    )
    left, right = fig.axes
    heights = [round(bar.get_height(), 6) for bar in left.patches]
    assert heights == [round(100 * 35 / 73, 6), round(100 * 285 / 623, 6)]
    assert [round(bar.get_height(), 6) for bar in right.patches[-3:]] == [
        0.0, round(100 * 58 / 73, 6), round(100 * 66 / 73, 6)
    ]  # fmt: skip
