"""The hull's speed–turn-rate envelope and the ``hull-speed`` study (issue 33, item 7):
the envelope against the hull's analytic limits, the study's cells, and how the report
judges its contrasts — on hand-made runs whose answers are known."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox.experiments.hull_speed import cell_key, envelope_table, findings
from rhc_toolbox.experiments.runs import CellRuns
from rhc_toolbox.experiments.studyfile import read_study
from rhc_toolbox.world import hull
from rhc_toolbox.world.hull_control import steady_turn, turn_rate_envelope
from tests.helpers import hand_made_runs, run_cli

SEEDS = list(range(10))


def test_on_the_spot_the_envelope_is_the_spin_rate_limit() -> None:
    """u_c = 0: the moment balance of :func:`hull.spin_rate_limit` (the controller's
    zero-surge demand leaves a few mm/s of surge, hence 3e-3)."""
    turn = steady_turn(0.0, math.pi / 2)
    assert turn.r == pytest.approx(hull.spin_rate_limit(hull.OTTER), rel=3e-3)
    assert turn.settled < 1e-9 and abs(turn.u) < 0.01


def test_at_full_thrust_no_yaw_moment_is_left() -> None:
    """u_c above 2 T_max/|X_u|: both propellers at T_max, no differential, no turn; the
    hull runs straight at max_speed."""
    turn = steady_turn(1.1 * hull.max_speed(hull.OTTER), math.pi / 2)
    assert abs(turn.r) < 1e-9 and abs(turn.v) < 1e-9
    assert turn.u == pytest.approx(hull.max_speed(hull.OTTER), rel=1e-9)


def test_the_turn_rate_falls_with_speed_beyond_half_a_metre_per_second() -> None:
    turns = turn_rate_envelope([0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    rates = [t.r for t in turns]
    assert all(a > b for a, b in itertools.pairwise(rates))
    assert all(t.settled < 1e-6 for t in turns)
    # the paper's u_max = 2 m/s turns at barely more than half of what 1 m/s turns at
    assert 0.5 < rates[3] / rates[1] < 0.65


def test_a_left_turn_mirrors_a_right_one() -> None:
    left, right = steady_turn(1.0, 1.0), steady_turn(1.0, -1.0)
    assert right.r == pytest.approx(-left.r, abs=1e-12)
    assert right.v == pytest.approx(-left.v, abs=1e-12)
    assert right.u == pytest.approx(left.u, abs=1e-12)
    assert left.r > 0 and left.v < 0  # slipping outward


def test_a_command_inside_the_envelope_is_followed_near_its_rate() -> None:
    """ω_c = 0.1 rad/s at 1 m/s, a third of what the hull can turn there: the yaw loop is
    not saturated and settles below the command by the offset of its proportional
    feedback (the feedforward is the on-the-spot damping, not the damping at speed), far
    less than the saturated π/2 command's shortfall (0.28 of 1.57)."""
    turn = steady_turn(1.0, 0.1)
    assert 0.85 * 0.1 < turn.r < 0.1
    assert steady_turn(1.0, math.pi / 2).r < 0.2 * math.pi / 2


def test_the_envelope_table_has_a_row_per_speed() -> None:
    lines = envelope_table(turn_rate_envelope([0.0, 2.0]))
    assert len(lines) == 4 and lines[3].startswith("| 2 | 1.96")


def test_the_study_crosses_backends_plants_and_speed_bounds() -> None:
    spec = read_study("hull-speed")
    assert spec.paired and spec.report == "hull-speed" and spec.runs >= 20
    keys = {cell_key(CellRuns(c, 0, (), (), ())) for c in spec.cells(quick=False)}
    backends = {name for name, _, _ in keys}
    assert len(backends) >= 3 and {"sqp", "smc-pso"} <= backends
    plants = ("kinematic", "dynamic")
    assert keys == {(b, p, u) for b in backends for p in plants for u in (2.0, 1.0)}


def test_slowing_that_lowers_every_seeds_error_under_the_hull_is_reproduced() -> None:
    """Under the hull the error at u_max = 1 is below u_max = 2's on all ten seeds for
    every backend: Wilcoxon's exact p = 2/2¹⁰ each, Holm × the backends; the hull is
    above Eq. 1 at u_max = 2 on every seed, and equal to it at u_max = 1."""
    spec = read_study("hull-speed")
    cells = {cell_key(CellRuns(c, 0, (), (), ())): c for c in spec.cells(quick=True)}
    n_backends = len({name for name, _, _ in cells})
    base = np.array([0.1 + 0.01 * k for k in SEEDS])
    steady = {
        ("kinematic", 2.0): base,
        ("kinematic", 1.0): base + 0.2,
        ("dynamic", 2.0): 3 * base + 0.7,
        ("dynamic", 1.0): base + 0.2,
    }
    made = {key: hand_made_runs(c, [], list(steady[key[1:]])) for key, c in cells.items()}
    lines = findings(made, 2.0, 1.0)
    assert len(lines) == 6
    slower, faster_hull, slower_hull = lines[1], lines[3], lines[5]
    p = f"Wilcoxon p = {min(1.0, n_backends * 2 / 2**10):.2g}"
    assert "u_max = 1 against 2: the steady error is lower* — **reproduced**" in slower
    assert slower.count(p) == n_backends
    assert "at u_max = 2: the steady error is higher* — **reproduced**" in faster_hull
    assert "**reproduced**" not in slower_hull and "Wilcoxon p = 1" in slower_hull
    assert "at u_max = 2: more runs collide* — **not shown**" in lines[2]


def test_the_quick_study_writes_its_envelope_table_and_findings(tmp_path: Path) -> None:
    out = tmp_path / "hull-speed"
    done = run_cli("study", "hull-speed", "--quick", "--quiet", "--out", str(out))
    assert done.returncode == 0, done.stderr
    text = (out / "report.md").read_text()
    assert text.startswith("# hull-speed (quick): the hull's envelope and speed")
    assert "| 2 | 1.963 | -0.349 | 0.166 |" in text  # the envelope at the paper's u_max
    assert "- u_max = 1 m/s: breaks Eq. 24" in text
    assert text.count("\n- *") == 6 and (out / "hull_envelope.png").stat().st_size > 0
