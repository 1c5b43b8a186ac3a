"""The mechanism study (issue 21, item 4): paired seeds and diagnostics in studies, the
audit of one run against numbers built by hand, and the bundled study in quick mode."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rhc_toolbox import load_scenario
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.experiments.mechanism import (
    AUDIT,
    LEAD_S,
    LOOKBACK_S,
    PENALTY_METHODS,
    TAIL_S,
    CellAudit,
    RunAudit,
    _band_verdict,
    audit_run,
    chance_of_a_plan_on_d_safe,
    find,
    findings,
    paired_contrast,
    penalty_sweep,
    sweep,
    switch_time,
)
from rhc_toolbox.experiments.runs import CellRuns, RunStore
from rhc_toolbox.experiments.study import (
    DIAGNOSTIC_TRACES,
    definition_hash,
    execute,
    plan,
    run_study,
)
from rhc_toolbox.experiments.studyfile import read_study, study_from_dict
from rhc_toolbox.solvers.base import DEPTH_BINS
from tests.test_study import TINY


def synthetic_run(scenario: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Two vehicles on the x axis that pass each other at the switch t_s = 80 s, one
    collision event at 82 s; vehicle 0's plans have a close step from 79 s on, vehicle
    1's lie on d_safe at 81 s and 81.2 s; everything else clear."""
    dt, t_s = 0.2, switch_time(scenario)
    time = np.round(np.arange(0.0, 100.0 + dt / 2, dt), 10)
    K, N = time.size - 1, 2
    states = np.zeros((K + 1, N, 3))
    states[:, 0, 0] = np.where(time < t_s + 2, -1.0, 1.0)  # vehicle 0 from left to right
    states[:, 1, 0] = -states[:, 0, 0]
    close = np.zeros((K, N), dtype=np.int16)
    slack = np.full((K, N), 5.0, dtype=np.float32)
    steps = time[:-1]
    close[(steps >= 79.0 - 1e-9) & (steps < 82.0), 0] = 2
    slack[np.isclose(steps, 81.0) | np.isclose(steps, 81.2), 1] = 1e-6
    traces: dict[str, np.ndarray] = {
        "time": time,
        "errors": np.zeros(K + 1),
        "states": states,
        "close_steps": close,
        "plan_slack": slack,
        "best_repaired": (slack < 1e-4).astype(np.int8),
        "best_du0": np.where(slack < 1e-4, 0.0, np.nan).astype(np.float32),
        "best_domega0": np.where(slack < 1e-4, 0.001, np.nan).astype(np.float32),
    }
    for name in ("initial_spread", "initial_u0_std", "initial_omega0_std", "initial_close_share"):
        traces[name] = np.full((K, N), 0.5, dtype=np.float32)
    summary = {
        "collisions_per_window": [0, 1, 0],
        "collision_events": [{"pair": [1, 2], "start": 82.0, "end": 82.4, "min_distance": 0.3}],
    }
    return summary, traces


def test_the_audit_of_a_run_built_by_hand() -> None:
    scenario = load_scenario("paper-square")
    assert switch_time(scenario) == 80.0  # the P1 → P2 switch
    summary, traces = synthetic_run(scenario)
    audit = audit_run(summary, traces, scenario)
    window_steps = round((LEAD_S + TAIL_S) / 0.2)
    assert audit.plans == 2 * window_steps
    assert audit.close == round(3.0 / 0.2)  # vehicle 0 from 79 s to 82 s
    assert audit.on_d_safe == 2 and audit.repaired == 2
    assert audit.n_co == 1
    (event,) = audit.events
    assert event.in_window and event.swapped and event.on_d_safe_before
    assert event.lead_s == pytest.approx(3.0)  # first close plan at 79 s, event at 82 s
    np.testing.assert_allclose(audit.repaired_domega0, 0.001, rtol=1e-6)
    assert audit.initial["initial_spread"] == pytest.approx(0.5)


def test_an_event_nobody_predicted_and_outside_the_window() -> None:
    scenario = load_scenario("paper-square")
    summary, traces = synthetic_run(scenario)
    traces["close_steps"][:] = 0
    summary["collision_events"].append(
        {"pair": [2, 1], "start": 50.0, "end": 50.2, "min_distance": 0.9}
    )
    audit = audit_run(summary, traces, scenario)
    late, early = audit.events
    assert late.lead_s is None and not early.in_window and early.lead_s is None
    assert not early.on_d_safe_before  # on d_safe only at 81 s, not in [40, 50)
    assert LOOKBACK_S == 10.0 and TAIL_S > 0


def test_study_flags_are_validated_and_change_the_definition() -> None:
    with pytest.raises(ScenarioError, match=r"^paired: must be true or false"):
        study_from_dict({**TINY, "paired": "yes"})
    with pytest.raises(ScenarioError, match=r"^diagnostics: must be true or false"):
        study_from_dict({**TINY, "diagnostics": 1})
    plain, paired = study_from_dict(TINY), study_from_dict({**TINY, "paired": True})
    seeds = {c.key: [t.seed for t in tasks] for c, tasks in plan(paired, False)}
    assert len({tuple(s) for s in seeds.values()}) == 1  # run i: one seed in every cell
    unpaired = {tuple(t.seed for t in tasks) for _, tasks in plan(plain, False)}
    assert len(unpaired) == len(seeds)  # keyed by the cell otherwise
    assert definition_hash(
        {"tiny": plan(paired, False)}, {"tiny": 7}, {"tiny": True}
    ) != definition_hash({"tiny": plan(plain, False)}, {"tiny": 7})


def test_a_diagnostics_study_recomputes_a_plain_run_and_stores_the_diagnostics(
    tmp_path: Path,
) -> None:
    spec = study_from_dict({**TINY, "runs": 1, "diagnostics": True})
    cell, (task,) = plan(spec, False)[0]
    assert task.diagnostics
    store = RunStore(tmp_path)
    plain = execute(dataclasses.replace(task, diagnostics=False))
    store.save(plain)
    assert store.load(task.cell, 0, task.seed) is not None
    assert store.load(task.cell, 0, task.seed, diagnostics=True) is None  # recomputed
    outcome = execute(task)
    assert outcome.summary is not None and "diagnostics" in outcome.summary
    for name, dtype in DIAGNOSTIC_TRACES.items():
        assert outcome.traces[name].dtype == dtype
        per_pair = (4,) if name == "pair_slack" else ()  # one value per other vehicle
        assert outcome.traces[name].shape == outcome.traces["current_estimate"].shape[:2] + per_pair
    # asking changes nothing: the same run
    np.testing.assert_array_equal(outcome.traces["errors"], plain.traces["errors"])
    assert cell.key == task.cell


def test_the_bundled_mechanism_study_runs_quick(tmp_path: Path) -> None:
    spec = read_study("mechanism")
    assert spec.paired and spec.diagnostics and spec.report == "mechanism"
    labels = [dict(c.label) for c in spec.cells()]
    for wanted in AUDIT.values():  # every audit method is a cell
        assert any(all(label[k] == v for k, v in wanted.items()) for label in labels)
    result = run_study("mechanism", tmp_path, quick=True, progress=False)
    assert result.failed == 0 and all(c.complete for c in result.cells)
    report = (tmp_path / "report.md").read_text()
    assert report.startswith("# mechanism (quick): a smoke test")
    headings = [line for line in report.splitlines() if line.startswith("## ")]
    assert all(h.endswith(" (quick)") for h in headings) and len(headings) == 6
    for number in range(1, 7):
        assert f"\n{number}. *" in report
    for figure in ("repair_reach.png", "audit.png", "smc_diversity.png", "penalty.png"):
        assert (tmp_path / figure).stat().st_size > 10_000
    seeds = {json.loads(p.read_text())["seed"] for p in (tmp_path / "runs").glob("*/0.json")}
    assert len(seeds) == 1  # paired
    tracking = next(c for c in result.cells if c.cell.label["solver.objective"] == "tracking")
    summary = tracking.summaries[0]
    assert summary["diagnostics"]["repairs"] is None  # pso has no Alg. 3
    assert not math.isnan(summary["diagnostics"]["close_plan_share"])


def test_the_report_picks_each_part_s_cells_by_their_labels() -> None:
    """Every part of the report finds its cells in the bundled study: one cell per audit
    method, the σ, margin and penalty sweeps with the paper's cell shared by all."""
    cells = read_study("mechanism").cells()
    audits = [CellAudit(CellRuns(c, 0, (), (), ()), ()) for c in cells]
    found = {name: find(audits, wanted) for name, wanted in AUDIT.items()}
    assert all(a is not None for a in found.values())
    assert len({id(a) for a in found.values()}) == len(AUDIT)
    assert found["SMC only"].cell.cell.label["solver.repair"] is False  # type: ignore[union-attr]
    sigmas = sweep(audits, "solver.kernel_sigma", AUDIT["smc-pso"])
    assert list(sigmas) == [0.5, 1.0, 2.0, 4.0] and sigmas[0.5] is found["smc-pso"]
    margins = sweep(audits, "solver.repair_margin", AUDIT["smc-pso"])
    assert list(margins) == [1e-6, 0.05, 0.2]
    for method in PENALTY_METHODS:
        penalties = penalty_sweep(audits, method)
        assert list(penalties) == [50.0, 250.0, 1250.0]
        assert penalties[50.0] is found[method]


def hand_run(n_co: int, on_d_safe: int = 0, plans: int = 200) -> RunAudit:
    """A run audit with only the counts the contrasts read."""
    return RunAudit(
        n_co=n_co, plans=plans, on_d_safe=on_d_safe, close=0, repaired=0, initial={},
        events=(), repaired_du0=np.zeros(0), repaired_domega0=np.zeros(0),
        attempted_by_depth=np.zeros(DEPTH_BINS, dtype=np.int64),
        applied_by_depth=np.zeros(DEPTH_BINS, dtype=np.int64), errors=np.zeros(1),
    )  # fmt: skip


def hand_cell(cell: Any, colliding: list[bool]) -> CellAudit:
    return CellAudit(CellRuns(cell, 0, (), (), ()), tuple(hand_run(int(c)) for c in colliding))


def test_the_chance_of_a_plan_on_d_safe_in_a_look_back() -> None:
    """The referee's arithmetic (issue 33): 6 % of plans on d_safe and 80 plans in the
    look-back hold one with probability 1 − 0.94⁸⁰ ≈ 99.3 %."""
    assert chance_of_a_plan_on_d_safe(0.06, 80) == pytest.approx(1 - 0.94**80)
    assert chance_of_a_plan_on_d_safe(0.0, 100) == 0.0
    assert chance_of_a_plan_on_d_safe(1.0, 1) == 1.0
    assert math.isnan(chance_of_a_plan_on_d_safe(math.nan, 10))


def test_paired_contrasts_count_the_discordant_seeds() -> None:
    cells = read_study("mechanism").cells()
    a = hand_cell(cells[0], [True] * 10 + [False] * 2)
    b = hand_cell(cells[1], [False] * 12)
    c = paired_contrast(a, b)
    assert (c.only_a, c.only_b) == (10, 0)
    assert c.p_value == pytest.approx(2 * 0.5**10)
    assert c.differs and c.direction == 1
    # unequal lengths: only the paired seeds count
    shorter = hand_cell(cells[1], [False] * 5)
    assert paired_contrast(a, shorter).a.n == 5


def test_findings_judge_contrasts_by_their_tests_and_never_refute_on_no_difference() -> None:
    """smc-pso's cells collide in 10 of 12 paired seeds, every other cell in none: the
    penalty claim (smc-pso above rhpso and pso (shared) at every penalty, 6 contrasts,
    Holm) is reproduced; the σ sweep, whose widest cell collides as often as the
    narrowest, is not shown (never refuted); the conventional PSO's "most runs", at 0 of
    12, is contradicted by its interval."""
    cells = read_study("mechanism").cells()
    empty = [CellAudit(CellRuns(c, 0, (), (), ()), ()) for c in cells]
    smc_pso_cells = {
        id(a.cell.cell) for P in (50.0, 250.0, 1250.0) for a in [penalty_sweep(empty, "smc-pso")[P]]
    } | {id(a.cell.cell) for a in sweep(empty, "solver.kernel_sigma", AUDIT["smc-pso"]).values()}
    collides = [True] * 10 + [False] * 2
    audits = [hand_cell(c, collides if id(c) in smc_pso_cells else [False] * 12) for c in cells]
    text = "\n".join(findings(audits))
    penalty = next(line for line in text.splitlines() if line.startswith("2. "))
    assert "— **reproduced**" in penalty and "Holm-adjusted over the 6 contrasts" in penalty
    assert penalty.count("differs (10/12 vs 0/12; 10 seeds in the first only") == 6
    sigma = next(line for line in text.splitlines() if "narrowness is what collides" in line)
    assert "— **not shown**" in sigma
    assert "no difference detected with 12 paired seeds (10/12 vs 10/12" in sigma
    tracking = next(line for line in text.splitlines() if line.startswith("5. "))
    assert "— **contradicted**" in tracking and "0/12 (0 %, 95 % CI 0–26 %)" in tracking
    assert "**refuted**" not in penalty + sigma + tracking


def test_a_claimed_rate_is_judged_by_its_exact_interval() -> None:
    """ "Succeeds for 65 % of intrusions" against the band 55–75 %: 45 % of 4,000 lies
    outside (refuted), 65 % of 4,000 inside (reproduced), 6 of 10 straddles an edge (not
    shown), and a failed side condition refutes whatever the rate."""
    from rhc_toolbox.experiments.stats import Rate

    assert _band_verdict(Rate(1800, 4000), 0.55, 0.75, True) == "**refuted**"
    assert _band_verdict(Rate(2600, 4000), 0.55, 0.75, True) == "**reproduced**"
    assert _band_verdict(Rate(6, 10), 0.55, 0.75, True) == "**not shown**"
    assert _band_verdict(Rate(2600, 4000), 0.55, 0.75, False) == "**refuted**"
    assert _band_verdict(None, 0.55, 0.75, True) == "**not shown**"
