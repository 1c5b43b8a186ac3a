"""Scenario loading: the paper values of DESIGN.md §4, overrides, and every bad input."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from rhc_toolbox import ScenarioError, load_scenario
from rhc_toolbox.config.options import PSOOptions, SMCPSOOptions
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.scenarios import bundled, parse_assignment, read_scenario, scenario_from_dict


def test_paper_scenario_matches_design(paper: Scenario) -> None:
    c, v = paper.controller, paper.vehicles
    assert (c.dt, c.horizon, paper.duration, paper.steps) == (0.2, 10, 160.0, 800)
    assert (v.count, v.radius, v.u_max, v.omega_max) == (4, 0.5, 2.0, math.pi / 2)
    assert v.initial[0] == (-4.0, -6.0, math.pi / 2) and v.initial[3] == (-12.0, -6.0, math.pi / 2)
    assert (c.gamma, c.Q, c.R, c.collision_penalty, c.K_x, c.K_psi) == (
        2.0,
        (0.2, 0.2, 0.02),
        (0.04, 0.04),
        50.0,
        0.2,
        0.2,
    )
    assert c.d_safe == 1.4 and paper.d_safe_formula == pytest.approx(1.8)
    assert paper.solver.name == "smc-pso"
    opts = paper.solver.options
    assert isinstance(opts, SMCPSOOptions)
    assert (opts.candidates, opts.smc_iterations, opts.kernel_sigma, opts.repair) == (
        100,
        3,
        0.5,
        True,
    )
    assert (opts.particles, opts.generations, opts.c1, opts.c2, opts.w_start, opts.w_end) == (
        50,
        50,
        2.0,
        2.0,
        0.9,
        0.4,
    )
    f = paper.formation
    assert f.patterns["P1"] == ((2.5, 0.0), (-2.5, 0.0), (7.5, 0.0), (-7.5, 0.0))
    assert [(e.start, e.pattern) for e in f.schedule] == [(0.0, "P1"), (80.0, "P2"), (120.0, "P3")]
    assert f.graph.mu == (1, 1, 1, 1) and f.graph.neighbors == ((), (1,), (1,), (2,))
    assert paper.current.speed == 0.4 and paper.current.direction_deg == 45.0
    assert bundled() == ("crossing", "paper-square", "swarm16-gyre")


def test_overrides_reach_nested_fields() -> None:
    s = load_scenario("paper-square", **{"solver.generations": 100}, controller__horizon=15)
    assert s.solver.options.generations == 100 and s.controller.horizon == 15
    assert parse_assignment("solver.c1 = 1.5") == ("solver.c1", 1.5)
    assert parse_assignment("name=abc") == ("name", "abc")
    assert parse_assignment("vehicles.initial=[[0,0,0]]") == ("vehicles.initial", [[0, 0, 0]])


def test_solver_switch_carries_shared_options() -> None:
    s = load_scenario("paper-square", **{"solver.name": "pso", "solver.generations": 7})
    assert type(s.solver.options) is PSOOptions and s.solver.options.generations == 7


def test_round_trip_through_plain_data(paper: Scenario) -> None:
    assert scenario_from_dict(paper.to_dict()) == paper


def test_scenario_from_a_path(tmp_path: Path) -> None:
    import tomllib

    text = (Path(__file__).parents[1] / "scenarios" / "paper_square.toml").read_text()
    path = tmp_path / "mine.toml"
    path.write_text(text.replace('name = "paper-square"', 'name = "mine"'))
    assert load_scenario(str(path)).name == "mine"
    assert tomllib.loads(text)["name"] == "paper-square"


BAD = [
    ({"controller.horizn": 5}, "controller.horizn", "unknown key"),
    ({"solver.generatons": 5}, "solver.generatons", "unknown key"),
    ({"durationn": 5}, "durationn", "unknown key"),
    ({"controller.horizon": 0}, "controller.horizon", "in 1..100"),
    ({"controller.horizon": 2.5}, "controller.horizon", "integer"),
    ({"controller.dt": 0.0}, "controller.dt", "> 0"),
    ({"controller.dt": -0.1}, "controller.dt", "> 0"),
    ({"controller.gamma": float("nan")}, "controller.gamma", "finite"),
    ({"vehicles.u_max": float("inf")}, "vehicles.u_max", "finite"),
    ({"vehicles.u_min": 3.0}, "vehicles.u_max", "must be > u_min"),
    ({"vehicles.initial": [[0, 0, 0]] * 3}, "vehicles.initial", "must have 4 poses"),
    ({"vehicles.initial": [[0, 0]] * 4}, "vehicles.initial[0]", "exactly 3"),
    ({"controller.Q": [0.2, 0.2]}, "controller.Q", "exactly 3"),
    ({"formation.graph.mu": [1, 1, 1]}, "formation.graph.mu", "must have 4 entries"),
    ({"formation.graph.neighbors": [[], [5], [1], [2]]}, "formation.graph.neighbors[1]", "1..4"),
    ({"formation.graph.mu": [0, 1, 1, 1]}, "formation.graph.neighbors[0]", "undefined"),
    (
        {"formation.schedule": [{"start": 0.0, "pattern": "P9"}]},
        "formation.schedule[0].pattern",
        "unknown pattern",
    ),
    ({"current.lambda_speed": 1.0}, "current.lambda_speed", "[0, 1)"),
    ({"metrics.collision_windows": [[80.0, 40.0]]}, "metrics.collision_windows[0]", "start < end"),
    ({"solver.name": "nope"}, "solver.name", "pso"),
    ({"solver.particles": 1}, "solver.particles", "in 2..10000"),
    ({"solver.candidates": 10}, "solver.candidates", "≥ particles = 50"),
    ({"solver.kernel_sigma": 0.0}, "solver.kernel_sigma", "> 0"),
    ({"estimator.name": "oracle"}, "estimator.name", "truth"),
    ({"seed": -1}, "seed", "0..2**64 - 1"),
    ({"duration": 0.1}, "duration", "at least one step"),
    ({"controller.d_safe": "far"}, "controller.d_safe", "number"),
]


@pytest.mark.parametrize(("overrides", "field", "words"), BAD, ids=[b[1] for b in BAD])
def test_bad_input_names_field_and_allowed_range(overrides: dict, field: str, words: str) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-square", **overrides)
    assert info.value.field == field
    assert words in info.value.message
    assert "\n" not in str(info.value)


def test_missing_field_is_reported() -> None:
    data = read_scenario("paper-square")
    del data["controller"]["gamma"]
    with pytest.raises(ScenarioError, match=r"controller\.gamma: missing required field"):
        scenario_from_dict(data)
    data = read_scenario("paper-square")
    del data["current"]
    with pytest.raises(ScenarioError, match="current: missing"):
        scenario_from_dict(data)


def test_unknown_scenario_name_lists_bundled() -> None:
    with pytest.raises(ScenarioError, match="paper-square"):
        load_scenario("paper-circle")


def test_malformed_toml_is_a_scenario_error(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("name = \n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(str(path))


def test_override_through_a_leaf_is_an_error() -> None:
    with pytest.raises(ScenarioError, match="not a table"):
        load_scenario("paper-square", **{"duration.x": 1})


def test_the_crossing_scenario_swaps_two_groups_head_on() -> None:
    """crossing (issue 22): six USVs, and at each switch group A (1–3) takes group B's
    slots and B takes A's, so every vehicle's new slot lies across the other group."""
    crossing = load_scenario("crossing")
    f = crossing.formation
    assert crossing.vehicles.count == 6
    assert [(e.start, e.pattern) for e in f.schedule] == [
        (0.0, "A-ahead"),
        (40.0, "B-ahead"),
        (90.0, "A-ahead"),
    ]
    a, b = f.patterns["A-ahead"], f.patterns["B-ahead"]
    assert a[:3] == b[3:] and a[3:] == b[:3]
    for j in range(6):  # each move crosses the line between the groups (y = 0)
        assert a[j][1] * b[j][1] < 0 and a[j][0] != b[j][0]
