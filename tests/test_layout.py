"""Generated formations, neighbour graphs and initial poses (rhc_toolbox.config.layout)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rhc_toolbox import load_scenario
from rhc_toolbox.config import layout
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.scenarios import apply_overrides, read_scenario, scenario_from_dict
from rhc_toolbox.sim.loop import ClosedLoop


def pairwise(xy: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    return d[~np.eye(len(xy), dtype=bool)]


@settings(max_examples=80, deadline=None)
@given(
    shape=st.sampled_from(layout.SHAPES),
    n=st.integers(2, 16),
    spacing=st.floats(0.5, 20.0),
    angle=st.floats(30.0, 90.0),
)
def test_generated_patterns_have_the_requested_spacing(
    shape: str, n: int, spacing: float, angle: float
) -> None:
    xy = layout.pattern_offsets(shape, n, spacing, angle_deg=angle)
    assert xy.shape == (n, 2)
    d = pairwise(xy)
    assert d.min() == pytest.approx(spacing, rel=1e-9)  # nearest neighbours exactly s apart
    np.testing.assert_allclose(xy.mean(axis=0), 0.0, atol=1e-9 * spacing * n)


def test_shapes_are_what_their_names_say() -> None:
    line = layout.pattern_offsets("line", 4, 2.0)
    np.testing.assert_allclose(line, [[0, 3], [0, 1], [0, -1], [0, -3]])  # abreast, 1 leftmost
    column = layout.pattern_offsets("column", 3, 2.0)
    np.testing.assert_allclose(column, [[2, 0], [0, 0], [-2, 0]])  # single file, 1 in front
    wedge = layout.pattern_offsets("wedge", 3, 2.0, angle_deg=90.0)
    np.testing.assert_allclose(wedge[:, 0], 0.0, atol=1e-12)  # 90°: a line abreast
    np.testing.assert_allclose(sorted(wedge[:, 1]), [-2, 0, 2], atol=1e-12)
    grid = layout.pattern_offsets("grid", 6, 1.0, columns=3)
    assert sorted(set(np.round(grid[:, 0], 9))) == [-0.5, 0.5]  # two rows, one behind
    assert len(set(np.round(grid[:, 1], 9))) == 3


def reaches_root(mu: list[int], neighbors: list[list[int]]) -> bool:
    """Independent check: a depth-first walk from every vehicle to one with μ = 1."""

    def walk(j: int, seen: frozenset[int]) -> bool:
        if mu[j] == 1:
            return True
        return any(walk(i - 1, seen | {j}) for i in neighbors[j] if i - 1 not in seen)

    return all(walk(j, frozenset()) for j in range(len(mu)))


@settings(max_examples=60, deadline=None)
@given(
    kind=st.sampled_from(layout.GRAPHS),
    shape=st.sampled_from(layout.SHAPES),
    n=st.integers(1, 16),
    k=st.integers(1, 4),
    branching=st.integers(1, 4),
)
def test_generated_graphs_tie_every_vehicle_to_the_reference(
    kind: str, shape: str, n: int, k: int, branching: int
) -> None:
    offsets = layout.pattern_offsets(shape, n, 3.0)
    edges = layout.graph_edges(kind, n, branching=branching, k=k, offsets=offsets)
    mu = [1] + [0] * (n - 1)
    assert reaches_root(mu, [list(e) for e in edges])
    assert edges[0] == ()
    for j, e in enumerate(edges):
        assert all(1 <= i <= n and i != j + 1 for i in e)
        if j > 0:
            assert 1 <= len(e) <= (k if kind == "k-nearest" else 1)


def test_tree_and_chain_parents() -> None:
    assert layout.graph_edges("chain", 4) == ((), (1,), (2,), (3,))
    assert layout.graph_edges("tree", 7, branching=2) == ((), (1,), (1,), (2,), (2,), (3,), (3,))


def test_k_nearest_picks_the_nearest_earlier_vehicles() -> None:
    offsets = layout.pattern_offsets("column", 5, 2.0)  # 1 in front, 5 last
    edges = layout.graph_edges("k-nearest", 5, k=2, offsets=offsets)
    assert edges == ((), (1,), (1, 2), (2, 3), (3, 4))


def swarm_data(**changes: Any) -> dict[str, Any]:
    """The paper file with 8 generated vehicles, patterns and graph."""
    data = read_scenario("paper-square")
    data["vehicles"]["count"] = 8
    data["vehicles"]["initial"] = {"pattern": "P1", "behind": 4.0}
    data["formation"]["patterns"] = {
        "P1": {"shape": "column", "spacing": 3.0},
        "P2": {"shape": "wedge", "spacing": 3.0, "angle_deg": 60.0},
        "P3": {"shape": "grid", "spacing": 3.0, "columns": 4},
    }
    data["formation"]["graph"] = {"kind": "k-nearest", "k": 2, "pattern": "P3"}
    return apply_overrides(data, changes)


def test_a_generated_scenario_loads_with_explicit_lists() -> None:
    s = scenario_from_dict(swarm_data())
    assert s.vehicles.count == 8
    assert s.formation.graph.mu == (1, 0, 0, 0, 0, 0, 0, 0)
    # initial poses: the column, 4 m behind the reference start (0, 0), heading east
    xy = np.array(s.vehicles.initial)[:, :2]
    np.testing.assert_allclose(xy[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(xy[:, 0], 3.0 * (3.5 - np.arange(8)) - 4.0)
    assert all(p[2] == 0.0 for p in s.vehicles.initial)
    again = scenario_from_dict(s.to_dict())  # the expanded form round-trips
    assert again == s


@pytest.mark.parametrize(
    ("changes", "field", "text"),
    [
        ({"formation.patterns.P2.shape": "star"}, "formation.patterns.P2.shape", "one of"),
        ({"formation.patterns.P1.spacing": 0.0}, "formation.patterns.P1.spacing", "> 0"),
        ({"formation.patterns.P1.columns": 2}, "formation.patterns.P1.columns", "unknown key"),
        ({"formation.patterns.P3.columns": 9}, "formation.patterns.P3.columns", "[1, 8]"),
        ({"formation.patterns.P2.angle_deg": 10.0}, "formation.patterns.P2.angle_deg", "[30, 90]"),
        ({"formation.graph.kind": "ring"}, "formation.graph.kind", "one of"),
        ({"formation.graph.k": 0}, "formation.graph.k", "≥ 1"),
        ({"formation.graph.pattern": "P9"}, "formation.graph.pattern", "unknown pattern"),
        ({"formation.graph.reference": "some"}, "formation.graph.reference", "'root' or 'all'"),
        ({"vehicles.count": 0}, "vehicles.count", "in 1..64"),
        ({"vehicles.initial.pattern": "P7"}, "vehicles.initial.pattern", "unknown pattern"),
        ({"vehicles.initial.ahead": 1.0}, "vehicles.initial.ahead", "unknown key"),
    ],
)
def test_bad_generation_requests_name_the_field(
    changes: dict[str, Any], field: str, text: str
) -> None:
    with pytest.raises(ScenarioError) as error:
        scenario_from_dict(swarm_data(**changes))
    assert error.value.field == field and text in error.value.message


def test_count_must_match_explicit_poses_and_is_needed_for_generated_ones() -> None:
    data = read_scenario("paper-square")
    data["vehicles"]["count"] = 5
    with pytest.raises(ScenarioError, match=r"vehicles.count: must equal the 4 poses"):
        scenario_from_dict(data)
    data = swarm_data()
    del data["vehicles"]["count"]
    with pytest.raises(ScenarioError, match=r"vehicles\.count: required"):
        scenario_from_dict(data)


def test_a_graph_cycle_cut_off_from_the_reference_is_rejected() -> None:
    with pytest.raises(ScenarioError, match=r"vehicles 3, 4 have no neighbor path"):
        load_scenario(
            "paper-square",
            **{
                "formation.graph.mu": [1, 1, 0, 0],
                "formation.graph.neighbors": [[], [1], [4], [3]],
            },
        )


def test_collision_slots_range() -> None:
    with pytest.raises(ScenarioError, match=r"controller\.collision_slots: must be an integer ≥ 0"):
        load_scenario("paper-square", **{"controller.collision_slots": -1})
    assert load_scenario("paper-square").controller.collision_slots == 0
    # slots beyond N − 1 hold every vehicle: no pruning
    loop = ClosedLoop(load_scenario("paper-square", **{"controller.collision_slots": 9}), "pso")
    assert loop.collision_slots == 0
