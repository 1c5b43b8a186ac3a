"""rhpso's heading repair at ω_max = 0.3 rad/s (issue 33, item 7): the study's cells, the
shift the repair makes, and how the report judges repair off against on — on hand-made
runs whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rhc_toolbox import load_scenario
from rhc_toolbox.experiments.heading_repair import cell_key, findings, repair_shift
from rhc_toolbox.experiments.runs import CellRuns
from rhc_toolbox.experiments.studyfile import read_study
from tests.helpers import hand_made_runs

SEEDS = list(range(10))


def test_the_repair_of_a_90_degree_corner_is_beyond_the_hulls_bound() -> None:
    """(π/2)/(M·δt) with M = 10, δt = 0.2 s: 0.785 rad/s, inside π/2, beyond 0.3."""
    shift = repair_shift(math.pi / 2, 10, 0.2)
    assert shift == pytest.approx(0.7853981634)
    assert 0.3 < shift < math.pi / 2


def test_the_repair_shifts_every_yaw_rate_by_that_and_clips_at_the_bound() -> None:
    """The compiled repair on a problem whose terminal heading error is known: straight
    inputs (u = 1, ω = 0) from heading 0 toward a desired terminal heading of π/2."""
    from rhc_toolbox.control.problem import RHCProblem
    from rhc_toolbox.solvers.rhpso import heading_repair_function
    from tests.helpers import straight_params

    for omega_max, expected in ((math.pi / 2, 0.785398), (0.3, 0.3)):
        scenario = load_scenario("paper-square", duration=0.4, **{"vehicles.omega_max": omega_max})
        problem = RHCProblem.from_scenario(scenario)
        params = straight_params(problem)
        eta_d = params.eta_d.copy()
        eta_d[-1, 2] = math.pi / 2
        p = problem.pack(type(params)(**{**params.__dict__, "eta_d": eta_d}))
        M = problem.horizon
        z = np.concatenate([np.ones(M), np.zeros(M)])
        repaired = np.asarray(heading_repair_function(problem)(z, p)).ravel()
        np.testing.assert_allclose(repaired[:M], 1.0)  # the speeds untouched
        np.testing.assert_allclose(repaired[M:], expected, rtol=1e-6)


def test_the_study_crosses_repair_with_both_plants_for_rhpso_at_the_hulls_bound() -> None:
    spec = read_study("heading-repair")
    assert spec.paired and spec.runs == 30 and spec.report == "heading-repair"
    keys = set()
    for cell in spec.cells(quick=False):
        scenario = cell.scenario
        assert scenario.solver.name == "rhpso" and scenario.vehicles.omega_max == 0.3
        assert scenario.current.speed == 0.4
        keys.add(cell_key(CellRuns(cell, 0, (), (), ())))
    assert keys == {(p, r) for p in ("kinematic", "dynamic") for r in (True, False)}


def test_off_lowering_the_steady_error_on_every_seed_is_reproduced_per_plant() -> None:
    """Off below on on all ten seeds: Wilcoxon's exact two-sided p = 2/2¹⁰ = 0.00195,
    Holm ×2 over the plants = 0.0039; runs colliding 0 vs 0: McNemar p = 1."""
    spec = read_study("heading-repair")
    cells = {cell_key(CellRuns(c, 0, (), (), ())): c for c in spec.cells(quick=True)}
    base = [0.5 + 0.01 * k for k in SEEDS]
    made = {
        key: hand_made_runs(c, [], [v - 0.4 for v in base] if not key[1] else base)
        for key, c in cells.items()
    }
    lines = findings(made)
    collide, steady = lines
    assert "fewer runs collide* — **not shown**" in collide
    assert "the steady error is lower* — **reproduced**" in steady
    assert steady.count("Wilcoxon p = 0.0039") == 2


def test_off_on_one_plant_only_is_judged_per_plant() -> None:
    """Off lowers the steady error on the kinematic plant only: the claim over both
    plants is not shown as a whole, and the dynamic pair's p is 1 (no difference)."""
    spec = read_study("heading-repair")
    cells = {cell_key(CellRuns(c, 0, (), (), ())): c for c in spec.cells(quick=True)}
    base = [0.5 + 0.01 * k for k in SEEDS]
    made = {
        key: hand_made_runs(
            c,
            [0, 1, 2] if key[1] else [],
            [v - 0.4 for v in base] if key == ("kinematic", False) else base,
        )
        for key, c in cells.items()
    }
    collide, steady = findings(made)
    assert "**reproduced**" not in steady
    assert "dynamic: " in steady and "Wilcoxon p = 1" in steady
    assert "3/10 vs 0/10" not in collide  # off is a, on is b: 0/10 vs 3/10
    assert "0/10 vs 3/10" in collide
