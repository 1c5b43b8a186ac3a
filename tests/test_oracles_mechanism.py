"""Oracles for the mechanism audit (``experiments/mechanism.py``) and the per-pass audit
(``experiments/passes.py``) on hand-built runs whose solves differ.

Every count, share, look-back and median asserted here was worked out by hand from the
fixtures' flags (listed in each docstring), and each fixture places flags on both sides
of every filter the audit applies — inside and outside the switch window, on the
colliding pair and on the third vehicle, inside the look-back and just before it, on
d_safe at the scenario's non-default ``repair_margin`` and at the default one — so a
filter that selected its complement, or a border moved by one step, changes a number.
"""

from __future__ import annotations

import types
from typing import Any

import numpy as np
import pytest

from rhc_toolbox import load_scenario
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.experiments.mechanism import (
    AUDIT,
    SMC_PSO,
    CellAudit,
    EventAudit,
    RunAudit,
    audit_run,
    chance_of_a_plan_on_d_safe,
    find,
    findings,
    mechanism_summary,
    run_shares,
    sweep,
)
from rhc_toolbox.experiments.passes import find_passes
from rhc_toolbox.experiments.runs import CellRuns
from rhc_toolbox.experiments.studyfile import Cell, read_study
from rhc_toolbox.solvers.base import DEPTH_BINS

DT = 0.5
"""The hand runs' step (s): every time below is a multiple of it, exact in binary."""
MARGIN = 0.05
"""The scenario's ``repair_margin`` (m): a plan is on d_safe at slack 0.05 ± 1e-4."""


@pytest.fixture(scope="module")
def margin_scenario() -> Scenario:
    """paper-square (switches at 80 s and 120 s) with ``repair_margin`` = 0.05 m."""
    return load_scenario("paper-square", **{"solver.repair_margin": MARGIN})


def at(t: float) -> int:
    """The step index of time ``t`` (s) on the :data:`DT` clock."""
    return round(t / DT)


def three_vehicle_run() -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Three vehicles on a 0.5 s clock to 100 s (200 solves each); the window of the
    switch at 80 s is [75, 95): steps 75.0 … 94.5, 40 of them.

    close steps (vehicle @ time): in the window v1@75.0, v2@75.5, v0@76.0, v0@77.0,
    v0@85.0; outside v0@51.0, v2@58.5, v1@74.5, v1@95.0.

    slack (m; 5 elsewhere): on d_safe at the margin 0.05 (±1e-4): v1@52.0, v0@74.5,
    v2@80.0, v1@85.0, v0@90.0 (0.05005), v1@95.0; not on it although near:
    v1@92.0 (1e-6, on d_safe only at the default margin), v0@94.5 (0.0498), and
    v2@76.5 (0.99), v0@78.0 (1.0, the contested border).

    repaired (with Δu⁰, Δω⁰): v0@74.5 (0, 0.001), v1@75.0 (0.01, −0.002),
    v2@80.0 (−0.02, 0), v2@94.5 (0, 0.004), v0@95.0 (0.03, 0.0005).

    Positions: v0 at x = −1 and v1 at x = +1 until 95 s, then swapped; v2 at (0, 5).
    Events: E1 pair (1, 2) at 85 s, E2 pair (3, 2) at 60 s, E3 pair (1, 3) at 95 s.
    """
    time = np.arange(201) * DT
    K, N = 200, 3
    close = np.zeros((K, N), dtype=np.int16)
    for v, t, n in [(1, 75.0, 1), (2, 75.5, 2), (0, 76.0, 3), (0, 77.0, 1), (0, 85.0, 2),
                    (0, 51.0, 1), (2, 58.5, 4), (1, 74.5, 1), (1, 95.0, 1)]:  # fmt: skip
        close[at(t), v] = n
    slack = np.full((K, N), 5.0, dtype=np.float32)
    for v, t, s in [(1, 52.0, 0.05), (0, 74.5, 0.05), (2, 80.0, 0.05), (1, 85.0, 0.05),
                    (0, 90.0, 0.05005), (1, 95.0, 0.05), (1, 92.0, 1e-6), (0, 94.5, 0.0498),
                    (2, 76.5, 0.99), (0, 78.0, 1.0)]:  # fmt: skip
        slack[at(t), v] = s
    repaired = np.zeros((K, N), dtype=np.int8)
    du0 = np.full((K, N), np.nan, dtype=np.float32)
    domega0 = np.full((K, N), np.nan, dtype=np.float32)
    for v, t, du, dw in [(0, 74.5, 0.0, 0.001), (1, 75.0, 0.01, -0.002), (2, 80.0, -0.02, 0.0),
                         (2, 94.5, 0.0, 0.004), (0, 95.0, 0.03, 0.0005)]:  # fmt: skip
        repaired[at(t), v], du0[at(t), v], domega0[at(t), v] = 1, du, dw
    # initial-swarm statistics: 10 in every solve, 0 in the low-slack solves that are not
    # contested (outside the window, or at the slack border 1.0), and in the six
    # contested ones (in the window, slack < 1 m) the values below (spread):
    spread = np.full((K, N), 10.0, dtype=np.float32)
    for v, t in [(1, 52.0), (0, 74.5), (1, 95.0), (0, 78.0)]:
        spread[at(t), v] = 0.0
    for (v, t), value in zip(
        [(2, 76.5), (2, 80.0), (1, 85.0), (0, 90.0), (1, 92.0), (0, 94.5)],
        [1.0, 2.0, np.nan, 3.0, 4.0, 5.0],
        strict=True,
    ):
        spread[at(t), v] = value
    close_share = np.where(np.isnan(spread), np.nan, spread / 10.0).astype(np.float32)
    omega_std = np.where(spread == 10.0, 1.0, np.nan).astype(np.float32)  # NaN where contested
    states = np.zeros((K + 1, N, 3))
    states[:, 0, 0] = np.where(time < 95.0, -1.0, 1.0)
    states[:, 1, 0] = -states[:, 0, 0]
    states[:, 2, 1] = 5.0
    traces: dict[str, np.ndarray] = {
        "time": time,
        "errors": np.linspace(0.0, 1.0, K + 1),
        "states": states,
        "close_steps": close,
        "plan_slack": slack,
        "best_repaired": repaired,
        "best_du0": du0,
        "best_domega0": domega0,
        "initial_spread": spread,
        "initial_u0_std": (spread * 0.2).astype(np.float32),
        "initial_omega0_std": omega_std,
        "initial_close_share": close_share,
    }
    attempted = np.arange(DEPTH_BINS) + 3
    applied = np.arange(DEPTH_BINS) % 2
    summary = {
        "collisions_per_window": [1, 1, 1],
        "collision_events": [
            {"pair": [1, 2], "start": 85.0},
            {"pair": [3, 2], "start": 60.0},
            {"pair": [1, 3], "start": 95.0},
        ],
        "diagnostics": {
            "repairs": {
                "attempted_by_depth": attempted.tolist(),
                "applied_by_depth": applied.tolist(),
            }
        },
    }
    return summary, traces


def test_the_window_counts_of_a_run_whose_solves_differ(margin_scenario: Scenario) -> None:
    """From :func:`three_vehicle_run`'s flags, by hand:

    - plans: 40 window steps × 3 vehicles = 120;
    - close: v1@75.0, v2@75.5, v0@76.0, v0@77.0, v0@85.0 = 5 (v1@74.5 is just before the
      window, v1@95.0 at its excluded end, v0@51.0 and v2@58.5 far outside);
    - on d_safe (|slack − 0.05| < 1e-4): v2@80.0, v1@85.0, v0@90.0 = 3 (v1@95.0 and
      v0@74.5 lie outside; v1@92.0 at 1e-6 is on d_safe only at the default margin;
      v0@94.5 at 0.0498 is 2e-4 off);
    - repaired in the window: v1@75.0, v2@80.0, v2@94.5 = 3; but Δu⁰ and Δω⁰ list every
      repaired plan of the run, in time order: Δu⁰ = (0, 0.01, −0.02, 0, 0.03),
      Δω⁰ = (0.001, −0.002, 0, 0.004, 0.0005);
    - N_co = 1 + 1 + 1 = 3; the repair counts as stored."""
    summary, traces = three_vehicle_run()
    audit = audit_run(summary, traces, margin_scenario)
    assert audit.plans == 120
    assert audit.close == 5
    assert audit.on_d_safe == 3
    assert audit.repaired == 3
    assert audit.n_co == 3
    np.testing.assert_allclose(audit.repaired_du0, [0.0, 0.01, -0.02, 0.0, 0.03], atol=1e-7)
    np.testing.assert_allclose(
        audit.repaired_domega0, [0.001, -0.002, 0.0, 0.004, 0.0005], atol=1e-9
    )
    assert audit.attempted_by_depth is not None and audit.applied_by_depth is not None
    assert audit.attempted_by_depth.tolist() == [3, 4, 5, 6, 7, 8, 9, 10]
    assert audit.applied_by_depth.tolist() == [0, 1, 0, 1, 0, 1, 0, 1]
    assert audit.errors[-1] == 1.0 and audit.errors.size == 201


def test_each_event_looks_back_at_its_own_pair_only(margin_scenario: Scenario) -> None:
    """Per event, by hand from :func:`three_vehicle_run`:

    - E1, vehicles 0 and 1 at 85 s, look-back [75, 85): in the window; the pair swapped
      sides (v1 − v0 = (2, 0) at 75 s, (−2, 0) at 95 s: dot −4). First close step of
      the pair there: v1@75.0, the look-back's first step: lead 10.0 s (v1@74.5 is
      before it: 10.5 s if it counted). On d_safe before: no — only v2 (not of the
      pair) at 80.0 s, v0 at 74.5 s (before the look-back), v1 at 85.0 s (the event's
      own step, not before).
    - E2, vehicles 2 and 1 (listed (3, 2)) at 60 s, look-back [50, 60): outside the
      window; not swapped (v1 − v2 = (1, −5) then (−1, −5): dot 24). Close: v2@58.5,
      lead 1.5 s (v0@51.0 is not of the pair: 9.0 s if it counted). On d_safe before:
      v1@52.0, yes.
    - E3, vehicles 0 and 2 at 95 s, the window's excluded end, look-back [85, 95): not
      in the window, not swapped (v2 − v0 = (1, 5) then (−1, 5): dot 24). Close:
      v0@85.0, lead 10.0 s; on d_safe before: v0@90.0 (0.05005), yes."""
    summary, traces = three_vehicle_run()
    e1, e2, e3 = audit_run(summary, traces, margin_scenario).events
    assert e1 == EventAudit(
        start=85.0, in_window=True, swapped=True, lead_s=10.0, on_d_safe_before=False
    )
    assert e2 == EventAudit(
        start=60.0, in_window=False, swapped=False, lead_s=1.5, on_d_safe_before=True
    )
    assert e3 == EventAudit(
        start=95.0, in_window=False, swapped=False, lead_s=10.0, on_d_safe_before=True
    )


def test_the_initial_swarm_statistics_are_medians_over_the_contested_solves(
    margin_scenario: Scenario,
) -> None:
    """Contested: in the window with slack < 1 m — v2@76.5, v2@80.0, v1@85.0, v0@90.0,
    v1@92.0, v0@94.5 (v0@78.0 at slack 1.0 is not; v1@52.0, v0@74.5 and v1@95.0 lie
    outside). Their spreads are 1, 2, NaN, 3, 4, 5: the median of the finite ones is 3
    (2.5 with v0@78.0's 0, 1.5 with the outside ones' too, 10 over the whole window);
    u⁰ std is a fifth of it (0.6), the close share (spread/10) 0.3; the ω⁰ std is NaN
    in every contested solve (and 1 elsewhere), so it is left out."""
    summary, traces = three_vehicle_run()
    initial = audit_run(summary, traces, margin_scenario).initial
    assert set(initial) == {"initial_spread", "initial_u0_std", "initial_close_share"}
    assert initial["initial_spread"] == pytest.approx(3.0)
    assert initial["initial_u0_std"] == pytest.approx(0.6, rel=1e-6)
    assert initial["initial_close_share"] == pytest.approx(0.3, rel=1e-6)


def test_the_default_margin_moves_what_lies_on_d_safe() -> None:
    """The same run under paper-square's own ``repair_margin`` (1e-6 m): on d_safe is now
    v1@92.0 alone (slack 1e-6; every 0.05 is 0.05 off), in the window, so 1 plan. E3's
    look-back [85, 95) holds that plan but v1 is not of E3's pair (0, 2): no event is
    preceded by a plan on d_safe (E2's v1@52.0 at 0.05 no longer counts)."""
    summary, traces = three_vehicle_run()
    audit = audit_run(summary, traces, load_scenario("paper-square"))
    assert audit.on_d_safe == 1
    assert [e.on_d_safe_before for e in audit.events] == [False, False, False]


def hand_run(
    n_co: int, plans: int, on_d_safe: int, spread: float | None, events: tuple[EventAudit, ...]
) -> RunAudit:
    """A run audit with the given counts (depth counts 1, 2, … and 0, 1, …)."""
    return RunAudit(
        n_co=n_co, plans=plans, on_d_safe=on_d_safe, close=2 * on_d_safe, repaired=0,
        initial={} if spread is None else {"initial_spread": spread}, events=events,
        repaired_du0=np.zeros(0), repaired_domega0=np.zeros(0),
        attempted_by_depth=np.arange(1, DEPTH_BINS + 1), applied_by_depth=np.arange(DEPTH_BINS),
        errors=np.zeros(1),
    )  # fmt: skip


def event(in_window: bool, swapped: bool, on: bool, lead: float | None = 2.0) -> EventAudit:
    return EventAudit(80.0, in_window, swapped, lead, on)


SMC_RUNS = (
    hand_run(2, 120, 6, 3.0, (event(True, True, True), event(True, False, False))),
    hand_run(0, 40, 1, 7.0, ()),
    hand_run(1, 0, 0, None, (event(False, True, True),)),
    hand_run(0, 0, 0, 4.0, ()),
)
"""smc-pso's runs: 6 of 120 and 1 of 40 window plans on d_safe, two runs with no window
plan; three events, two after a plan on d_safe; initial spreads 3, 7, none and 4."""


def test_a_cell_pools_its_runs_shares_and_medians_them_by_hand() -> None:
    """Over :data:`SMC_RUNS`: N_co 2 + 0 + 1 + 0 = 3 in 2 colliding runs; the pooled
    share on d_safe (6 + 1 + 0 + 0)/(120 + 40 + 0 + 0) = 7/160 = 0.04375 (the mean of
    the per-run shares would be 0.01875); per run 0.05, 0.025 and 0 for each run with no
    plan; close 14/160; the initial spread the median of 3, 7 and 4 (the third run has
    none) = 4 (the mean would be 4.67); depth counts summed: 4·(1, 2, …, 8) and
    4·(0, 1, …, 7); a cell without plans has no share (NaN)."""
    cell = CellAudit(CellRuns(Cell({}, load_scenario("paper-square")), 4, (), (), ()), SMC_RUNS)
    assert (cell.n_co, cell.colliding_runs) == (3, 2)
    assert cell.share(lambda r: r.on_d_safe) == pytest.approx(0.04375)
    assert cell.share(lambda r: r.close) == pytest.approx(14 / 160)
    assert run_shares(cell) == pytest.approx([0.05, 0.025, 0.0, 0.0])
    assert cell.initial("initial_spread") == 4.0
    assert np.isnan(cell.initial("initial_u0_std"))
    counts = cell.depth_counts()
    assert counts is not None
    assert counts[0].tolist() == [4, 8, 12, 16, 20, 24, 28, 32]
    assert counts[1].tolist() == [0, 4, 8, 12, 16, 20, 24, 28]
    assert len(cell.events) == 3
    empty = CellAudit(cell.cell, (hand_run(0, 0, 0, None, ()),))
    assert np.isnan(empty.share(lambda r: r.on_d_safe))


def test_the_chance_of_a_plan_on_d_safe_at_hand_values() -> None:
    """1 − (1 − s)^n: s = 0.5, n = 3 → 1 − 1/8 = 0.875; s = 0.1, n = 2 → 1 − 0.81 =
    0.19; s = 0.2, n = 1 → 0.2 (one plan: the share itself); n = 0 → 0."""
    assert chance_of_a_plan_on_d_safe(0.5, 3) == pytest.approx(0.875, abs=1e-15)
    assert chance_of_a_plan_on_d_safe(0.1, 2) == pytest.approx(0.19, abs=1e-15)
    assert chance_of_a_plan_on_d_safe(0.2, 1) == pytest.approx(0.2, abs=1e-15)
    assert chance_of_a_plan_on_d_safe(0.3, 0) == 0.0


def test_a_sweep_keeps_the_cells_that_differ_only_in_the_varied_key() -> None:
    """Cells (label → kept?): smc-pso σ 2 (yes), smc-pso (σ the default 0.5: yes),
    smc-pso σ 1 without the repair (no: repair differs), rhpso σ 1 (no), smc-pso σ 4
    with the default margin written out (yes). The sweep is by σ in order: 0.5, 2, 4;
    ``find`` of smc-pso is the σ-default cell, of smc-pso σ 1 none."""
    scenario = load_scenario("paper-square")
    labels: list[dict[str, Any]] = [
        {"solver.name": "smc-pso", "solver.kernel_sigma": 2.0},
        {"solver.name": "smc-pso"},
        {"solver.name": "smc-pso", "solver.kernel_sigma": 1.0, "solver.repair": False},
        {"solver.name": "rhpso", "solver.kernel_sigma": 1.0},
        {"solver.name": "smc-pso", "solver.kernel_sigma": 4.0, "solver.repair_margin": 1e-6},
    ]
    audits = [
        CellAudit(CellRuns(Cell(types.MappingProxyType(label), scenario), 0, (), (), ()), ())
        for label in labels
    ]
    found = sweep(audits, "solver.kernel_sigma", SMC_PSO)
    assert list(found) == [0.5, 2.0, 4.0]
    assert [found[s] is audits[i] for s, i in [(0.5, 1), (2.0, 0), (4.0, 4)]] == [True] * 3
    assert find(audits, SMC_PSO) is audits[1]
    assert find(audits, {**SMC_PSO, "solver.kernel_sigma": 1.0}) is None


def bundled_audits() -> list[CellAudit]:
    """The bundled mechanism study's cells: smc-pso with :data:`SMC_RUNS`; rhpso with
    runs of 4 of 80 and 0 of 80 plans on d_safe and one in-window swapped event; pso
    (tracking) two out-of-window swapped events; every other cell two quiet runs."""
    quiet = (hand_run(0, 80, 0, None, ()), hand_run(0, 80, 0, None, ()))
    rh_runs = (hand_run(1, 80, 4, None, (event(True, True, False),)), quiet[0])
    tracking_runs = (
        hand_run(2, 80, 0, None, (event(False, True, False), event(False, True, False))),
        quiet[0],
    )
    cells = read_study("mechanism").cells()
    probe = [CellAudit(CellRuns(c, 0, (), (), ()), ()) for c in cells]
    smc = find(probe, AUDIT["smc-pso"])
    rh = find(probe, AUDIT["rhpso"])
    tracking = find(probe, AUDIT["pso (tracking)"])
    assert smc is not None and rh is not None and tracking is not None
    runs: dict[int, tuple[RunAudit, ...]] = {
        id(smc.cell.cell): (*SMC_RUNS[:2], hand_run(1, 80, 0, None, SMC_RUNS[2].events))
    }
    runs[id(rh.cell.cell)] = rh_runs
    runs[id(tracking.cell.cell)] = tracking_runs
    return [CellAudit(CellRuns(c, 0, (), (), ()), runs.get(id(c), quiet)) for c in cells]


def test_the_summary_s_look_back_arithmetic_by_hand() -> None:
    """smc-pso's plans on d_safe: (6 + 1 + 0)/(120 + 40 + 80) = 7/240 ≈ 0.029167 (2.9 %);
    rhpso's (4 + 0)/160 = 2.5 %; the pair applies 2·10 s/0.2 s = 100
    plans in the look-back (both vehicles), so the chance is
    1 − (1 − 7/240)^100 = 1 − 0.970833^100 = 1 − 0.05182 = 94.8 %; 2 of smc-pso's 3
    collisions follow a plan on d_safe; of the 4 events of the cells that see collisions
    (pso (tracking)'s 2 left out) 3 start in the window."""
    lines = mechanism_summary(bundled_audits())
    text = "\n".join(lines)
    assert "2 of smc-pso's 3 collisions follow, within 10 s" in text
    assert "2.9 % of smc-pso's plans in the switch window lie on d_safe (2.5 % of rhpso's)" in text
    assert "the pair applies about 100 plans in 10 s" in text
    assert "with probability 1 − (1 − 0.029)^100 = 94.8 %" in text
    assert "3 of 4 collisions start in the switch window." in text
    assert "smc-pso collides in 2 of 3 runs (N_co 3), rhpso in 1" in text


def test_finding_one_counts_swaps_among_the_window_s_events_only() -> None:
    """Finding 1 over the cells that see collisions (all but pso (tracking), whose two
    out-of-window events are left out): smc-pso's 3 events (in and swapped, in and not,
    out and swapped) and rhpso's one (in and swapped): 3 of 4 start in the window, and
    of those 3, 2 swapped (3 swapped events in all, one outside): refuted."""
    text = "\n".join(findings(bundled_audits()))
    line = next(x for x in text.splitlines() if x.startswith("1. "))
    assert "— **refuted**" in line
    assert "3 of 4 events start there; in 2 of those 3 the pair passed each other." in line


# -- the per-pass audit --------------------------------------------------------------


def pass_traces() -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Three vehicles on the 0.5 s clock to 160 s: v0 at the origin, v1 at y = 1 driving
    x from −10 m to +10 m (passing v0 at 85 s), v2 parked at (0, 30) (no pass with
    either). The pair (0, 1) collides at 84 s: spans [82, 84) (0–2 s) and [74, 82)
    (2–10 s). ``pair_slack[k, j, i]`` (5 elsewhere) and repairs:

    - v1 → v0 at 81.5 s: 0.05, on d_safe at the margin 0.05 (2–10 s);
    - v0 → v1 at 83.0 s: 1e-6, on d_safe only at the default margin (0–2 s);
    - v0 → v2 at 83.5 s: 0.05, on d_safe of the *other* vehicle (0–2 s);
    - v0 → v1 at 82.0 s: −0.2, inside d_safe of the pair, at the 0–2 s span's first
      step;
    - v2 → v0 at 78.0 s and v0 → v2 at 79.0 s: −0.5, inside d_safe, of another pair
      (2–10 s);
    - repaired: v1 at 74.0 s (the 2–10 s span's first step), v2 at 83.0 s (not of the
      pair), v0 at 84.0 s (the reference itself, in neither span).

    Events: the pair at 70 s (outside the window: not this pass's collision), the pair at
    84 s, and (1, 3) at 80 s (did not swap: not a pass)."""
    time = np.arange(321) * DT
    K = 320
    states = np.zeros((K + 1, 3, 3))
    states[:, 1, 0] = np.clip(time - 85.0, -10.0, 10.0)
    states[:, 1, 1] = 1.0
    states[:, 2, 1] = 30.0
    slack = np.full((K, 3, 3), 5.0)
    slack[:, np.arange(3), np.arange(3)] = np.nan
    for j, i, t, s in [(1, 0, 81.5, 0.05), (0, 1, 83.0, 1e-6), (0, 2, 83.5, 0.05),
                       (0, 1, 82.0, -0.2), (2, 0, 78.0, -0.5), (0, 2, 79.0, -0.5)]:  # fmt: skip
        slack[at(t), j, i] = s
    repaired = np.zeros((K, 3), dtype=np.int64)
    for v, t in [(1, 74.0), (2, 83.0), (0, 84.0)]:
        repaired[at(t), v] = 1
    traces = {"time": time, "states": states, "pair_slack": slack, "best_repaired": repaired}
    summary = {
        "seed": 5,
        "collision_events": [
            {"pair": [1, 2], "start": 70.0},
            {"pair": [1, 2], "start": 84.0},
            {"pair": [1, 3], "start": 80.0},
        ],
    }
    return summary, traces


def test_a_pass_s_exposures_are_the_pair_s_own_at_the_scenario_s_margin(
    margin_scenario: Scenario,
) -> None:
    """From :func:`pass_traces`, by hand: one pass, the pair (0, 1) at the 80 s switch, a
    case referred to its in-window collision at 84 s (not the one at 70 s); (1, 3)'s
    collision is not a pass. Exposed: plan on d_safe 2–10 s (v1 → v0 at 81.5 s), plan
    inside d_safe 0–2 s (v0 → v1 at 82.0 s), repaired plan 2–10 s (v1 at 74.0 s).
    Not exposed: on d_safe 0–2 s (v0 → v1 at 1e-6 is off the 0.05 margin, v0 → v2 is of
    the other vehicle), inside 2–10 s (v2 → v0 and v0 → v2 are another pair), repaired 0–2 s (v2's
    is not of the pair, v0's at 84.0 s is the reference itself)."""
    summary, traces = pass_traces()
    found, not_passes = find_passes(summary, traces, margin_scenario, run=2)
    assert not_passes == 1
    (case,) = found
    assert (case.pair, case.switch, case.case, case.reference) == ((0, 1), 80.0, True, 84.0)
    assert (case.run, case.seed) == (2, 5)
    exposed = {name for name, flag in case.exposures.items() if flag}
    assert exposed == {
        "plan on d_safe (2–10 s before)",
        "plan inside d_safe (0–2 s before)",
        "repaired plan applied (2–10 s before)",
    }


def test_a_pass_at_the_default_margin_and_as_a_control() -> None:
    """The same traces under paper-square's own margin (1e-6 m) and with no collision: a
    control, referred to its closest approach (85 s, v1 at (0, 1)), spans [83, 85) and
    [75, 83). Exposed: on d_safe 0–2 s (v0 → v1 at 83.0 s, 1e-6: on d_safe now; v1 → v0
    at 81.5 s is 0.05, no longer), inside 2–10 s (v0 → v1 at 82.0 s), repaired 0–2 s
    (v0 at 84.0 s; v1's at 74.0 s is now before both spans)."""
    summary, traces = pass_traces()
    summary["collision_events"] = []
    found, not_passes = find_passes(summary, traces, load_scenario("paper-square"), run=0)
    (control,) = found
    assert not_passes == 0 and not control.case and control.reference == 85.0
    exposed = {name for name, flag in control.exposures.items() if flag}
    assert exposed == {
        "plan on d_safe (0–2 s before)",
        "plan inside d_safe (2–10 s before)",
        "repaired plan applied (0–2 s before)",
    }
