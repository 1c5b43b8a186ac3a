"""Readings of the paper's RHPSO (issue 33, item 6): ``controller.neighbour_prediction``
and ``controller.collision_scope`` change what the collision terms see, nothing else.

- ``"pose"``: every other vehicle held over the horizon at the position its shifted
  plan gives for now;
- ``"graph"``: only the vehicle's own graph neighbours N_j (the paper's Fig. 2 tree:
  vehicle 1 has none, 2 and 3 see 1, 4 sees 2) within reach of a penalty.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.config.scenario import READING_DEFAULTS
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.experiments.studyfile import read_study, scenario_key
from rhc_toolbox.sim.fleet import FAR_AWAY, ControllerFleet
from tests.helpers import assert_one_line_error, run_cli

SHORT = {"duration": 1.0, "solver.particles": 10, "solver.generations": 3}


def others_of(fleet: ControllerFleet, seed: int = 0) -> np.ndarray:
    """Distinct predicted positions for every (vehicle, other, step)."""
    rng = np.random.default_rng(seed)
    N, M = fleet.n_vehicles, fleet.horizon
    return rng.normal(0.0, 5.0, (N, N - 1, M + 1, 2))


def test_the_paper_reading_is_the_default_and_leaves_the_scenarios_data_as_it_was() -> None:
    paper = load_scenario("paper-square")
    assert {
        "neighbour_prediction": paper.controller.neighbour_prediction,
        "collision_scope": paper.controller.collision_scope,
    } == READING_DEFAULTS
    data = paper.to_dict()["controller"]
    assert not set(READING_DEFAULTS) & set(data)  # so every stored cell keeps its key
    read = load_scenario("paper-square", **{"controller.collision_scope": "graph"})
    assert read.to_dict()["controller"]["collision_scope"] == "graph"
    assert scenario_key(read) != scenario_key(paper)
    fleet = ControllerFleet(load_scenario("paper-square", **SHORT))
    others = others_of(fleet)
    assert fleet._read_others(others) is others  # untouched


def test_pose_holds_every_other_vehicle_where_its_plan_puts_it_now() -> None:
    scenario = load_scenario("paper-square", **SHORT, **{"controller.neighbour_prediction": "pose"})
    fleet = ControllerFleet(scenario)
    others = others_of(fleet)
    seen = fleet._read_others(others)
    assert seen.shape == others.shape
    np.testing.assert_array_equal(seen, np.broadcast_to(others[:, :, :1], others.shape))
    assert not np.array_equal(others[:, :, 1:], others[:, :, :1].repeat(fleet.horizon, 2))


def test_graph_keeps_only_each_vehicles_own_neighbours_in_reach() -> None:
    """Fig. 2's tree (neighbours [[], [1], [1], [2]], 1-based): vehicle 1 sees nobody,
    vehicles 2 and 3 see vehicle 1 only, vehicle 4 sees vehicle 2 only. A vehicle that
    is not a neighbour is FAR_AWAY off in x and y at every step, a neighbour untouched."""
    scenario = load_scenario("paper-square", **SHORT, **{"controller.collision_scope": "graph"})
    fleet = ControllerFleet(scenario)
    others = others_of(fleet)
    seen = fleet._read_others(others)
    seen_by = {  # vehicle (0-based) → the others (0-based) it still sees
        j: {
            int(i)
            for c, i in enumerate(fleet._others_index[j])
            if np.array_equal(seen[j, c], others[j, c])
        }
        for j in range(4)
    }
    assert seen_by == {0: set(), 1: {0}, 2: {0}, 3: {1}}
    moved = ~np.isclose(seen, others).all(axis=(2, 3))
    np.testing.assert_allclose((seen - others)[moved], FAR_AWAY)
    assert moved.sum() == 4 * 3 - 3


def test_graph_makes_vehicle_1_blind_in_closed_loop() -> None:
    """In closed loop with every vehicle's plan in reach: under the default reading the
    first vehicle's solves carry collision terms with the others; under "graph" it has
    no neighbour, so no plan of it is ever penalised (its close steps are all 0)."""
    crowded = {**SHORT, "duration": 2.0, "current.speed": 0.0}
    base = simulate(load_scenario("paper-square", **crowded), solver="pso", diagnostics=True)
    graph = simulate(
        load_scenario("paper-square", **crowded, **{"controller.collision_scope": "graph"}),
        solver="pso",
        diagnostics=True,
    )
    slack_all = base.plan_slack[:, 0]
    slack_graph = graph.plan_slack[:, 0]
    assert np.isfinite(slack_all).all() and np.all(slack_all < FAR_AWAY / 2)
    assert np.all(slack_graph > FAR_AWAY / 2)  # nobody within any d_safe of it


@pytest.mark.parametrize(
    ("field", "value"),
    [("neighbour_prediction", "broadcast"), ("collision_scope", "neighbours")],
)
def test_a_bad_reading_is_one_line_naming_the_field_and_its_values(field: str, value: str) -> None:
    with pytest.raises(ScenarioError, match=f"controller.{field}: must be one of"):
        load_scenario("paper-square", **{f"controller.{field}": value})
    line = assert_one_line_error(
        run_cli("run", "paper-square", "--set", f"controller.{field}={value!r}", "--quiet")
    )
    assert f"controller.{field}" in line and value in line


def test_the_readings_study_crosses_both_readings_with_both_methods() -> None:
    spec = read_study("readings")
    cells = spec.cells()
    readings = {
        (
            c.scenario.solver.name,
            c.scenario.controller.neighbour_prediction,
            c.scenario.controller.collision_scope,
            c.scenario.current.speed,
        )
        for c in cells
    }
    assert len(readings) == len(cells) == 2 * 4 * 3
    assert {r[1:3] for r in readings} == {
        ("plan", "all"),
        ("pose", "all"),
        ("plan", "graph"),
        ("pose", "graph"),
    }
    assert spec.runs == 30  # the paper's 90 windows per cell


def test_the_readings_report_names_a_reading_only_when_it_is_within_at_every_speed() -> None:
    """rhpso as ours (1 of 90 at every speed) is outside the paper's 32 / 27 / 30 of 90
    (exact 95 % interval of 1/90: 0.03–6.0 %); a reading at exactly the paper's counts is
    inside at every speed; one inside at two speeds of three is not named."""
    from rhc_toolbox.experiments.readings import findings, rows, within
    from rhc_toolbox.experiments.stats import Rate

    assert not within(Rate(1, 90), Rate(30, 90)) and within(Rate(30, 90), Rate(30, 90))
    paper = {0.2: 32, 0.3: 27, 0.4: 30}
    cells = {}
    for speed, n in paper.items():
        cells["rhpso", ("plan", "all"), speed] = {"N_co": 1, "N_total": 90}
        cells["rhpso", ("pose", "graph"), speed] = {"N_co": n, "N_total": 90}
        cells["rhpso", ("pose", "all"), speed] = {"N_co": n if speed < 0.4 else 0, "N_total": 90}
    table = rows(cells)
    assert len(table) == 9
    lines = findings(table)
    assert lines == [
        "- **rhpso** comes within the paper's RHPSO column at all 3 speeds with: "
        "*held at their pose, graph neighbours only* (the paper's rate inside our exact "
        "95 % interval at each; consistency, not identity)."
    ]
    ours = next(r for r in table if r["reading"] == ("plan", "all") and r["speed"] == 0.4)
    assert ours["contrast"].differs  # 1 vs 30 of 90


def test_the_pairs_the_graph_links_are_those_one_vehicle_lists() -> None:
    """Fig. 2's tree links 1–2, 1–3 and 2–4; 1–4, 2–3 and 3–4 are in no vehicle's
    collision terms under the graph reading."""
    from rhc_toolbox.experiments.readings import linked_pairs

    neighbors = load_scenario("paper-square").formation.graph.neighbors
    assert linked_pairs(neighbors) == {frozenset(p) for p in ((1, 2), (1, 3), (2, 4))}
    assert linked_pairs([[2, 3], [1], [1]]) == {frozenset((1, 2)), frozenset((1, 3))}


def _cell(scope: str, events: list[list[list[int]]], method: str = "rhpso") -> Any:
    """A stored cell of the readings study: one run per entry of ``events`` (the
    colliding pairs of that run)."""
    from types import SimpleNamespace

    scenario = load_scenario(
        "paper-square", **{"solver.name": method, "controller.collision_scope": scope}
    )
    summaries = tuple({"collision_events": [{"pair": p} for p in run]} for run in events)
    return SimpleNamespace(cell=SimpleNamespace(scenario=scenario), summaries=summaries)


def test_the_pair_contrast_tells_unlinked_from_linked_pairs_and_adjusts() -> None:
    """Graph: 9 of 10 runs collide on 1–4 (unlinked), 1 on 1–2 (linked); all: 1 of 10
    on 1–4 and 1 on 1–2. Unlinked 9/10 vs 1/10: Fisher's exact p = 0.0011 (two-sided,
    by hand: the tables as or more extreme have probability 2·(C(10,9)C(10,1) +
    C(10,10)C(10,0))/C(20,10) = 2·101/184756), Holm ×2; linked 1/10 vs 1/10: p = 1."""
    from rhc_toolbox.experiments.readings import pair_contrasts, pair_section

    graph = _cell("graph", [[[1, 4]]] * 9 + [[[1, 2]]])
    every = _cell("all", [[[1, 4]]] + [[[1, 2]]] + [[]] * 8)
    rows = {r["kind"]: r for r in pair_contrasts([graph, every])}
    assert (rows["unlinked"]["graph"].k, rows["unlinked"]["all"].k) == (9, 1)
    assert (rows["linked"]["graph"].k, rows["linked"]["all"].k) == (1, 1)
    assert rows["unlinked"]["contrast"].p_value == pytest.approx(2 * 2 * 101 / 184756)
    assert rows["linked"]["contrast"].p_value == 1.0
    text = "\n".join(pair_section(list(rows.values())))
    assert "| rhpso | a pair the graph does not link | 9/10" in text
    # a run colliding on both kinds counts for both; a method without "all" cells: no row
    both = _cell("graph", [[[1, 4], [1, 2]]])
    rows = {r["kind"]: r for r in pair_contrasts([both, _cell("all", [[]])])}
    assert rows["linked"]["graph"].k == rows["unlinked"]["graph"].k == 1
    assert pair_contrasts([_cell("graph", [[[1, 4]]], "smc-pso")]) == []
