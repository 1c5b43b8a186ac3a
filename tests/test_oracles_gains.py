"""Independent oracles for the gain conditions (rhc_toolbox/stability/gains.py).

Eq. 21, the speed condition after Eq. 24 and Eq. 25 at asymmetric values (K_x ≠ K_ψ,
ω_jd ≠ 0, u_max ≠ 2 sup(u_jd + V_c)), worked by hand; the exact boundaries where ≤ and <
differ; the admissible intervals as the user reads them (``str``) and as ``--set`` takes
them (``parameter``); the report's table, failure line and JSON data for a report built by
hand, whose every line is written out here; the sampling bands of the empirical check; the
wiring of ``check_gains`` (defaults, seed, skipping) and the cache of ``warn_if_violated``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import types
import warnings
from typing import Any, cast

import pytest

from rhc_toolbox import load_scenario
from rhc_toolbox.config.scenario import ControllerConfig, Scenario, VehiclesConfig
from rhc_toolbox.control.desired_motion import MotionBounds, Transient
from rhc_toolbox.errors import StabilityWarning
from rhc_toolbox.stability import gains
from rhc_toolbox.stability.gains import (
    Condition,
    GainReport,
    Interval,
    check_gains,
    eq21_conditions,
    eq24_condition,
    eq25_condition,
    gain_interval,
    gamma_lower_bound,
    sampling_bands,
    warn_if_violated,
)
from rhc_toolbox.stability.lyapunov import EmpiricalCheck, SamplingBands, SymbolicCheck

INF = math.inf


def _motion(sup_u_d: float, sup_omega_d: float, top: float) -> MotionBounds:
    return MotionBounds(
        sup_u_d=sup_u_d, sup_u_d_raw=sup_u_d, sup_omega_d=sup_omega_d, top_current=top,
        transients=(), samples=1,
    )  # fmt: skip


def _vehicles(paper: Scenario, **change: Any) -> VehiclesConfig:
    return dataclasses.replace(paper.vehicles, **change)


def _controller(paper: Scenario, **change: Any) -> ControllerConfig:
    return dataclasses.replace(paper.controller, **change)


# -- Interval: membership at the ends and what the user reads ----------------------------


def test_interval_contains_respects_each_open_end() -> None:
    """Oracle: [1, 2] holds both ends, (1, 2) neither, [1, 2) only 1, (1, 2] only 2;
    every form holds 1.5 and none holds 0.5 or 2.5."""
    cases = {
        (False, False): (True, True),
        (True, True): (False, False),
        (False, True): (True, False),
        (True, False): (False, True),
    }
    for (low_open, high_open), (at_low, at_high) in cases.items():
        i = Interval("p", "K", 1.0, 2.0, low_open=low_open, high_open=high_open)
        assert (i.contains(1.0), i.contains(2.0)) == (at_low, at_high), (low_open, high_open)
        assert i.contains(1.5) and not i.contains(0.5) and not i.contains(2.5)


def test_interval_text_shows_brackets_and_signs() -> None:
    """Oracle: the printed form of each kind of interval, written out by hand."""
    assert str(Interval("p", "K", 1.0, 2.0)) == "K ∈ [1, 2]"
    assert str(Interval("p", "K", 1.0, 2.0, low_open=True)) == "K ∈ (1, 2]"
    assert str(Interval("p", "K", 1.0, 2.0, high_open=True)) == "K ∈ [1, 2)"
    assert str(Interval("p", "K", 1.0, 2.0, True, True)) == "K ∈ (1, 2)"
    assert str(Interval("p", "K", 0.25, INF)) == "K ≥ 0.25"
    assert str(Interval("p", "K", 0.0, INF, low_open=True)) == "K > 0"
    assert str(Interval("p", "K", 3.0, 3.0)) == "K ∈ [3, 3]"  # one point: not empty
    assert str(Interval("p", "K", 3.0, 3.0, high_open=True)) == "K ∈ ∅"


def test_empty_interval_keeps_its_names() -> None:
    """Oracle: the empty interval still says what it bounds: ``p``/``K``, low +inf, high
    −inf, no value in it."""
    empty = Interval.empty("controller.K_x", "K_x")
    assert (empty.parameter, empty.symbol) == ("controller.K_x", "K_x")
    assert (empty.low, empty.high) == (INF, -INF) and empty.is_empty
    assert not empty.contains(0.0) and str(empty) == "K_x ∈ ∅"


# -- Eq. 21 solved for K and for γ --------------------------------------------------------


def test_gain_interval_without_input_weight_is_linear() -> None:
    """Oracle: r = 0 leaves γK − q ≥ 0, i.e. K ≥ q/γ: γ = 2, q = 1 → K ≥ 0.5, closed
    (q = 1 ≠ 0); q = 0 → every K > 0 (Eq. 19), open at 0."""
    lin = gain_interval("controller.K_x", "K_x", gamma=2.0, q=1.0, r=0.0)
    assert (lin.parameter, lin.symbol, lin.low, lin.high) == ("controller.K_x", "K_x", 0.5, INF)
    assert lin.low_open is False and lin.contains(0.5) and str(lin) == "K_x ≥ 0.5"
    free = gain_interval("controller.K_psi", "K_ψ", gamma=2.0, q=0.0, r=0.0)
    assert free.low_open is True and not free.contains(0.0) and free.contains(1e-9)
    assert str(free) == "K_ψ > 0"


def test_gain_interval_with_a_double_root_is_one_point() -> None:
    """Oracle: γ = 2, q = 2, r = 0.5: rK² − γK + q = 0.5(K − 2)², discriminant exactly 0,
    so γK − q − rK² ≥ 0 holds at K = 2 only: [2, 2], not empty."""
    point = gain_interval("controller.K_x", "K_x", gamma=2.0, q=2.0, r=0.5)
    assert (point.low, point.high) == (2.0, 2.0) and not point.is_empty
    assert point.contains(2.0) and not point.contains(2.0001) and str(point) == "K_x ∈ [2, 2]"
    assert (point.parameter, point.symbol) == ("controller.K_x", "K_x")


def test_gain_interval_empty_when_the_quadratic_has_no_root() -> None:
    """Oracle: γ² = 1 < 4rq = 4: the quadratic is negative everywhere, no K."""
    empty = gain_interval("controller.K_psi", "K_ψ", gamma=1.0, q=1.0, r=1.0)
    assert empty.is_empty and (empty.parameter, empty.symbol) == ("controller.K_psi", "K_ψ")
    assert str(empty) == "K_ψ ∈ ∅"


def test_gamma_lower_bound_closed_and_open() -> None:
    """Oracle: γ ≥ q/K + rK: q = 0.5, r = 0.5, K = 1 → γ ≥ 1 (closed, although the bound
    is 1); q = r = 0 → any γ > 0 (open at 0)."""
    one = gamma_lower_bound(q=0.5, r=0.5, gain=1.0)
    assert (one.parameter, one.symbol, one.low, one.high) == ("controller.gamma", "γ", 1.0, INF)
    assert one.low_open is False and one.contains(1.0) and str(one) == "γ ≥ 1"
    free = gamma_lower_bound(q=0.0, r=0.0, gain=0.3)
    assert free.low == 0.0 and free.low_open is True and not free.contains(0.0)
    assert str(free) == "γ > 0"


def test_eq21_conditions_name_their_fields_and_inequalities(paper: Scenario) -> None:
    """Oracle: with γ = 1.7, Q = (0.3, 0.2, 0.05), R = (0.04, 0.07), K_x = 0.2,
    K_ψ = 0.35 the x_e row is 0.34 − 0.3 − 0.0016 = 0.0384 ≥ 0 and the ψ_e row
    0.595 − 0.05 − 0.008575 = 0.536425 ≥ 0, both against the bound 0; each names the
    paper's inequality and its gain's scenario field and symbol, and γ's."""
    controller = _controller(
        paper, gamma=1.7, Q=(0.3, 0.2, 0.05), R=(0.04, 0.07), K_x=0.2, K_psi=0.35
    )
    x, psi = eq21_conditions(controller)
    assert (x.name, x.equation, x.bound) == ("Eq. 21 (x_e)", "Eq. 21", 0.0)
    assert (psi.name, psi.equation, psi.bound) == ("Eq. 21 (ψ_e)", "Eq. 21", 0.0)
    assert x.requirement == "γK_x − q_x − r_uK_x² ≥ 0"
    assert psi.requirement == "γK_ψ − q_ψ − r_ωK_ψ² ≥ 0"
    assert x.margin == pytest.approx(0.0384, abs=1e-15) and x.holds
    assert psi.margin == pytest.approx(0.536425, abs=1e-15) and psi.holds
    (kx, gx), (kp, gp) = x.admissible, psi.admissible
    assert (kx.parameter, kx.symbol) == ("controller.K_x", "K_x")
    assert (kp.parameter, kp.symbol) == ("controller.K_psi", "K_ψ")
    assert (gx.parameter, gx.symbol) == (gp.parameter, gp.symbol) == ("controller.gamma", "γ")
    # γ ≥ q/K + rK: 0.3/0.2 + 0.04·0.2 = 1.508; 0.05/0.35 + 0.07·0.35 = 0.16736
    assert gx.low == pytest.approx(1.508, rel=1e-14)
    assert gp.low == pytest.approx(0.05 / 0.35 + 0.0245, rel=1e-14)


def test_admissible_parameters_are_settable_scenario_fields() -> None:
    """Oracle: the ``parameter`` of an interval is a ``--set`` key: loading the paper
    scenario with it set to a value puts that value into the named field."""
    paper = load_scenario("paper-square")
    report = check_gains(paper, symbolic_points=0, empirical_samples=0)
    keys = [
        i.parameter
        for c in report.conditions
        for i in c.admissible
        if i.parameter != "current.top_speed"  # V̄(1 + spread), not one field
    ]
    assert sorted(set(keys)) == [
        "controller.K_psi",
        "controller.K_x",
        "controller.gamma",
        "vehicles.omega_max",
        "vehicles.u_max",
    ]
    for key in set(keys):
        table, field = key.split(".")
        changed = load_scenario("paper-square", **{key: 1.23})
        assert getattr(getattr(changed, table), field) == 1.23, key


# -- the speed condition after Eq. 24 -----------------------------------------------------


def test_eq24_holding_band_and_admissible_top_current(paper: Scenario) -> None:
    """Oracle: sup u_jd = 0.55, top V_c = 0.4, u_max = 2.2, K_x = 0.25: bound
    2·0.95 = 1.9, margin 0.3; Eq. 24 itself 0.95 ≤ K_x x_e ≤ 2.2 − 0.95 = 1.25, x_e ∈
    [3.8, 5]; u_max ≥ 1.9 and top V_c ≤ u_max/2 − sup u_jd = 0.55."""
    c = eq24_condition(
        _controller(paper, K_x=0.25), _vehicles(paper, u_max=2.2), _motion(0.55, 0.3, 0.4)
    )
    assert (c.name, c.equation) == ("Eq. 24", "Eq. 24")
    assert c.requirement == "u_max ≥ 2·sup(u_jd + V_c)"
    assert (c.value, c.holds) == (2.2, True)
    assert c.bound == pytest.approx(1.9, abs=1e-15) and c.margin == pytest.approx(0.3, abs=1e-15)
    assert c.note == (
        "Eq. 24 itself: 0.95 ≤ K_x·x_e ≤ 1.25 m/s, i.e. x_e ∈ [3.8, 5] m for K_x = 0.25"
    )
    speed, top = c.admissible
    assert (speed.parameter, speed.symbol) == ("vehicles.u_max", "u_max")
    assert speed.low == pytest.approx(1.9, abs=1e-15) and speed.high == INF
    assert (top.parameter, top.symbol, top.low) == ("current.top_speed", "top V_c", 0.0)
    assert top.high == pytest.approx(0.55, abs=1e-15)
    assert [str(i) for i in c.admissible] == ["u_max ≥ 1.9", "top V_c ∈ [0, 0.55]"]


def test_eq24_at_its_bound_still_has_a_band(paper: Scenario) -> None:
    """Oracle: sup u_jd = 0.5, top V_c = 0.25, u_max = 1.5 = 2·0.75 exactly: the
    condition holds with equality, and Eq. 24's band shrinks to K_x x_e = 0.75, x_e = 3."""
    c = eq24_condition(
        _controller(paper, K_x=0.25), _vehicles(paper, u_max=1.5), _motion(0.5, 0.0, 0.25)
    )
    assert (c.bound, c.margin, c.holds) == (1.5, 0.0, True)
    assert c.note == "Eq. 24 itself: 0.75 ≤ K_x·x_e ≤ 0.75 m/s, i.e. x_e ∈ [3, 3] m for K_x = 0.25"


def test_eq24_failing_has_no_band_and_no_top_current(paper: Scenario) -> None:
    """Oracle: u_max = 1 < 2·(0.55 + 0.4) = 1.9: fails by 0.9, no K_x x_e satisfies
    Eq. 24, and u_max/2 = 0.5 < sup u_jd = 0.55 leaves no top current (empty)."""
    c = eq24_condition(paper.controller, _vehicles(paper, u_max=1.0), _motion(0.55, 0.0, 0.4))
    assert not c.holds and c.margin == pytest.approx(-0.9, abs=1e-15)
    assert c.note == "Eq. 24 admits no K_x·x_e"
    top = c.admissible[1]
    assert (top.parameter, top.symbol) == ("current.top_speed", "top V_c")
    assert (top.low, top.high) == (INF, -INF) and str(top) == "top V_c ∈ ∅"


def test_eq24_top_current_edges(paper: Scenario) -> None:
    """Oracle: top V_c ∈ [0, u_max/2 − sup u_jd]: u_max = 1, sup u_jd = 0.5 → [0, 0]
    (the one current 0, not empty); u_max = 1.2, sup u_jd = 0.55 → [0, 0.05]."""
    c = eq24_condition(paper.controller, _vehicles(paper, u_max=1.0), _motion(0.5, 0.0, 0.1))
    top = c.admissible[1]
    assert (top.low, top.high) == (0.0, 0.0) and top.contains(0.0) and not top.is_empty
    c = eq24_condition(paper.controller, _vehicles(paper, u_max=1.2), _motion(0.55, 0.0, 0.1))
    top = c.admissible[1]
    assert top.low == 0.0 and top.high == pytest.approx(0.05, abs=1e-15)


# -- Eq. 25 with a desired yaw rate ------------------------------------------------------


def test_eq25_with_a_desired_yaw_rate(paper: Scenario) -> None:
    """Oracle: ω_max = 1.5, sup|ω_jd| = 0.25, K_ψ = 0.3: bound 1.25/π = 0.3979, margin
    0.3979 − 0.3; K_ψ ∈ (0, 0.3979]; ω_max ≥ 0.3π + 0.25 = 1.192; the note gives the
    derived bound and the printed ω_max/π = 1.5/π = 0.4775."""
    c = eq25_condition(
        _controller(paper, K_psi=0.3), _vehicles(paper, omega_max=1.5), _motion(0.5, 0.25, 0.4)
    )
    assert (c.name, c.equation, c.value, c.holds) == ("Eq. 25", "Eq. 25", 0.3, True)
    assert c.requirement == "0 < K_ψ ≤ (ω_max − sup|ω_jd|)/π"
    assert c.bound == pytest.approx(1.25 / math.pi, rel=1e-15)
    assert c.note == (
        "bound (ω_max − sup|ω_jd|)/π = 0.3979 derived from Eq. 23b; the printed "
        "ω_max/π = 0.4775 ignores ω_jd"
    )
    gain, rate = c.admissible
    assert (gain.parameter, gain.symbol, gain.low) == ("controller.K_psi", "K_ψ", 0.0)
    assert gain.low_open is True and not gain.contains(0.0) and str(gain) == "K_ψ ∈ (0, 0.3979]"
    assert (rate.parameter, rate.symbol) == ("vehicles.omega_max", "ω_max")
    assert rate.low == pytest.approx(0.3 * math.pi + 0.25, rel=1e-15) and rate.high == INF
    assert str(rate) == "ω_max ≥ 1.192"


def test_eq25_note_without_and_with_a_unit_yaw_rate(paper: Scenario) -> None:
    """Oracle: with ω_jd = 0 the note says the derived bound is the printed ω_max/π; with
    sup|ω_jd| = 1 (ω_max = 1.5) it gives 0.5/π = 0.1592 against the printed 0.4775."""
    c = eq25_condition(paper.controller, _vehicles(paper, omega_max=1.5), _motion(0.5, 0.0, 0.4))
    assert c.note == (
        "bound (ω_max − sup|ω_jd|)/π derived from Eq. 23b; equals the printed ω_max/π "
        "since the steady ω_jd is 0"
    )
    c = eq25_condition(paper.controller, _vehicles(paper, omega_max=1.5), _motion(0.5, 1.0, 0.4))
    assert c.note == (
        "bound (ω_max − sup|ω_jd|)/π = 0.1592 derived from Eq. 23b; the printed "
        "ω_max/π = 0.4775 ignores ω_jd"
    )


def test_eq25_with_no_room_for_yaw_is_empty(paper: Scenario) -> None:
    """Oracle: sup|ω_jd| = ω_max = 0.25 (saturated desired turn): bound (0.25 − 0.25)/π = 0,
    no K_ψ > 0 is admissible: the empty interval (low +inf), and K_ψ = 0.2 fails."""
    c = eq25_condition(paper.controller, _vehicles(paper, omega_max=0.25), _motion(0.5, 0.25, 0.4))
    assert c.bound == 0.0 and not c.holds
    gain = c.admissible[0]
    assert (gain.parameter, gain.symbol) == ("controller.K_psi", "K_ψ")
    assert (gain.low, gain.high) == (INF, -INF) and str(gain) == "K_ψ ∈ ∅"


def test_eq25_lower_end_is_strict(paper: Scenario) -> None:
    """Oracle: Eq. 25 asks 0 < K_ψ: K_ψ = 0 fails although 0 ≤ bound (the [controller]
    table refuses 0, so a stand-in with only ``K_psi`` is passed)."""
    stand_in = cast(ControllerConfig, types.SimpleNamespace(K_psi=0.0))
    c = eq25_condition(stand_in, paper.vehicles, _motion(0.5, 0.0, 0.4))
    assert c.bound == pytest.approx(0.5) and not c.holds


# -- the empirical check's bands ---------------------------------------------------------


def test_sampling_bands_of_a_gauss_markov_current(paper: Scenario) -> None:
    """Oracle: V̄ = 0.3, spread 0.25, ψ̄_c = 60°, relative spread 0.2: speeds from
    0.3·0.75 = 0.225 to the top current; directions π/3 ∓ 0.2·π/3 = [4π/15, 6π/15]."""
    current = dataclasses.replace(
        paper.current, speed=0.3, speed_spread=0.25, direction_deg=60.0, direction_spread=0.2
    )
    bands = sampling_bands(dataclasses.replace(paper, current=current), _motion(0.6, 0.1, 0.375))
    assert bands.u_d == (0.0, 0.6) and bands.omega_d == 0.1
    assert bands.current_speed[0] == pytest.approx(0.225, abs=1e-15)
    assert bands.current_speed[1] == 0.375
    low, high = bands.current_direction
    assert low == pytest.approx(4 * math.pi / 15, rel=1e-14)
    assert high == pytest.approx(6 * math.pi / 15, rel=1e-14)


def test_sampling_bands_of_a_field_cover_every_direction() -> None:
    """Oracle: a field current (double gyre): speeds from 0 up to the field's peak (the
    motion's top current), every direction (−π, π]; u_jd from 0 to its sup."""
    gyre = load_scenario("swarm16-gyre")
    assert gyre.current.kind == "double-gyre"
    bands = sampling_bands(gyre, _motion(0.7, 0.05, 0.42))
    assert bands == SamplingBands(
        u_d=(0.0, 0.7), omega_d=0.05, current_speed=(0.0, 0.42),
        current_direction=(-math.pi, math.pi),
    )  # fmt: skip


# -- check_gains wiring ------------------------------------------------------------------


def test_check_gains_defaults_are_the_documented_checks() -> None:
    """Oracle: the docs (how-to/check-gains, guide): by default Eq. 20 is compared at
    1,000 random points and Eq. 18 sampled at 2,000 terminal states, seed 0; the report
    carries the scenario's name."""
    report = check_gains("paper-square")
    assert report.scenario == "paper-square"
    assert report.symbolic is not None and report.symbolic.points == 1000
    assert report.empirical is not None and report.empirical.samples == 2000
    assert report.empirical.seed == 0


def test_check_gains_passes_its_seed_to_both_checks(paper: Scenario) -> None:
    """Oracle: one sample/point each still runs both checks (only 0 skips); the seed is
    the empirical check's, and the symbolic draw is reproducible under it and changes
    with it (the printed Eq. 8 error is a max over the drawn points)."""

    def run(seed: int) -> GainReport:
        return check_gains(paper, symbolic_points=1, empirical_samples=1, seed=seed)

    a, b, other = run(5), run(5), run(6)
    assert a.symbolic is not None and a.symbolic.points == 1
    assert a.empirical is not None and a.empirical.samples == 1 and a.empirical.seed == 5
    assert a.symbolic == b.symbolic and a.empirical == b.empirical
    assert other.symbolic is not None and other.symbolic.eq8_max_error != a.symbolic.eq8_max_error
    skipped = check_gains(paper, symbolic_points=0, empirical_samples=0)
    assert skipped.symbolic is None and skipped.empirical is None


# -- the report a user reads: a report built by hand -------------------------------------

_X = Condition(
    name="Eq. 21 (x_e)", equation="Eq. 21", requirement="γK_x − q_x − r_uK_x² ≥ 0",
    value=0.0384, bound=0.0, margin=0.0384, holds=True,
    admissible=(Interval("controller.K_x", "K_x", 0.1, 20.0),
                Interval("controller.gamma", "γ", 1.5, INF)),
)  # fmt: skip
_SPEED = Condition(
    name="Eq. 24", equation="Eq. 24", requirement="u_max ≥ 2·sup(u_jd + V_c)",
    value=1.8, bound=1.9, margin=-0.1, holds=False,
    admissible=(Interval("vehicles.u_max", "u_max", 1.9, INF),
                Interval("current.top_speed", "top V_c", 0.0, 0.35)),
    note="Eq. 24 admits no K_x·x_e",
)  # fmt: skip
_YAW = Condition(
    name="Eq. 25", equation="Eq. 25", requirement="0 < K_ψ ≤ (ω_max − sup|ω_jd|)/π",
    value=0.45, bound=0.4, margin=-0.05, holds=False,
    admissible=(Interval("controller.K_psi", "K_ψ", 0.0, 0.4, low_open=True),
                Interval("vehicles.omega_max", "ω_max", 1.5, INF)),
    note="derived bound 0.4",
)  # fmt: skip
_MOTION = MotionBounds(
    sup_u_d=0.55, sup_u_d_raw=0.6, sup_omega_d=0.25, top_current=0.4, samples=813,
    transients=(
        Transient(time=40.0, cause="corner", quantity="u_jd", vehicle=4, raw=53.45,
                  saturated=2.0),
        Transient(time=80.5, cause="pattern switch", quantity="omega_jd", vehicle=2,
                  raw=3.5, saturated=1.5),
    ),
)  # fmt: skip
_DISAGREES = SymbolicCheck(
    points=50, eq6_max_error=1e-12, eq8_max_error=2.5, eq8_corrected_max_error=3e-13,
    eq20_max_error=0.5, eq20_max_relative_error=0.25, tolerance=1e-9,
)  # fmt: skip
_EMPIRICAL = EmpiricalCheck(
    samples=400, steps=10, x_max=5.0, seed=7, first_step_rate=0.125, any_step_rate=0.5,
    step_rate=0.0625, instant_rate=0.25, clipped_rate=0.75,
)  # fmt: skip
_FAILING = GainReport("demo", (_X, _SPEED, _YAW), _MOTION, _DISAGREES, _EMPIRICAL)

_SUMMARY = (
    "Eq. 24: u_max ≥ 2·sup(u_jd + V_c) fails (1.8 vs 1.9, margin -0.1; u_max ≥ 1.9, "
    "top V_c ∈ [0, 0.35]); Eq. 25: 0 < K_ψ ≤ (ω_max − sup|ω_jd|)/π fails (0.45 vs 0.4, "
    "margin -0.05; K_ψ ∈ (0, 0.4], ω_max ≥ 1.5)"
)


def test_failure_summary_names_every_failure_with_its_intervals() -> None:
    """Oracle: the summary written out by hand: each failing condition, its numbers
    (.4g), its admissible intervals joined by ", ", the failures joined by "; "."""
    assert _FAILING.failure_summary() == _SUMMARY
    assert [c.name for c in _FAILING.failures] == ["Eq. 24", "Eq. 25"]
    assert not _FAILING.holds


def test_table_of_a_failing_report_line_by_line() -> None:
    """Oracle: every line of the table written out by hand. Columns: the widest cell of
    each (31, 12, 6, 7, 32 characters) left-justified, two spaces between; then the
    notes, the transients (|ω_jd| in rad/s), the symbolic verdict DISAGREES (relative
    0.25 > 1e-9), the rates in per cent (0.25 → 25.00 %) and the FAILED line."""
    lines = _FAILING.table().split("\n")
    expected = [
        "Stability conditions (Section 3.1) for demo",
        "desired motion: sup u_jd = 0.55 m/s, sup |ω_jd| = 0.25 rad/s (steady, saturated; "
        "813 samples); top current V_c = 0.4 m/s",
        "",
        "condition                        equation      value   margin   admissible",
        "-------------------------------  ------------  ------  -------  "
        "--------------------------------",
        "γK_x − q_x − r_uK_x² ≥ 0         Eq. 21 (x_e)  0.0384  +0.0384  K_x ∈ [0.1, 20]; γ ≥ 1.5",
        "u_max ≥ 2·sup(u_jd + V_c)        Eq. 24        1.8     -0.1     "
        "u_max ≥ 1.9; top V_c ∈ [0, 0.35]",
        "0 < K_ψ ≤ (ω_max − sup|ω_jd|)/π  Eq. 25        0.45    -0.05    "
        "K_ψ ∈ (0, 0.4]; ω_max ≥ 1.5",
        "",
        "notes:",
        "  Eq. 24: Eq. 24 admits no K_x·x_e",
        "  Eq. 25: derived bound 0.4",
        "",
        "warning: one-step transients before saturation (not failures):",
        "  t = 40 s (corner): u_jd = 53.45 m/s (vehicle 4), saturated to 2",
        "  t = 80.5 s (pattern switch): |ω_jd| = 3.5 rad/s (vehicle 2), saturated to 1.5",
        "",
        "symbolic check (CasADi, 50 random points): ġ + L vs Eq. 20 max |Δ| = 0.5 "
        "(relative 0.25): DISAGREES; Eq. 6 max |Δ| = 1e-12; Eq. 8 last line as printed "
        "max |Δ| = 2.5 (a −ω x_e y_e typo; corrected 3e-13)",
        "",
        "empirical check (Eq. 18, 400 terminal states in Ω, x_e ≤ 5 m, seed 7; Eq. 19 "
        "clipped to Eq. 12b–c, RK4 plant, 10 steps): ġ + L > 0 at the state 25.00 %, "
        "decrease violated on the first step 12.50 %, on any step 50.00 % (6.25 % of "
        "steps; inputs clipped on 75.00 % of steps)",
        "",
        "FAILED: Eq. 24, Eq. 25 — " + _SUMMARY,
    ]
    assert [line.rstrip() for line in lines] == expected
    # the header, rule and rows are padded to the same width: 31+12+6+7+32 + 4·2 = 96
    assert {len(line) for line in lines[3:8]} == {96}


def test_table_of_a_holding_report_has_no_notes_or_warnings() -> None:
    """Oracle: a report whose one condition holds, with no notes, no transients, an
    agreeing symbolic check (1e-13 ≤ 1e-9) and no empirical check ends "all conditions
    hold" and prints neither notes, warnings nor an empirical line."""
    agrees = dataclasses.replace(_DISAGREES, eq20_max_error=1e-13, eq20_max_relative_error=1e-13)
    motion = dataclasses.replace(_MOTION, transients=())
    report = GainReport("calm", (_X,), motion, agrees, None)
    text = report.table()
    lines = text.split("\n")
    assert lines[0] == "Stability conditions (Section 3.1) for calm"
    assert lines[-1] == "all conditions hold" and lines[-2] == ""
    assert "notes:" not in text and "warning" not in text and "empirical" not in text
    assert ": agrees; Eq. 6" in lines[-3] and lines[-3].startswith("symbolic check")


def test_to_dict_is_strict_json_of_the_report() -> None:
    """Oracle: the keys of the JSON report, the failing names, the conditions as plain
    lists and dicts with +inf as null, and a skipped check as null."""
    data = _FAILING.to_dict()
    assert set(data) == {
        "scenario", "holds", "failures", "motion", "conditions", "symbolic", "empirical"
    }  # fmt: skip
    assert (data["scenario"], data["holds"], data["failures"]) == (
        "demo", False, ["Eq. 24", "Eq. 25"]
    )  # fmt: skip
    assert [c["name"] for c in data["conditions"]] == ["Eq. 21 (x_e)", "Eq. 24", "Eq. 25"]
    assert data["conditions"][1]["admissible"][0] == {
        "parameter": "vehicles.u_max", "symbol": "u_max", "low": 1.9, "high": None,
        "low_open": False, "high_open": False,
    }  # fmt: skip
    assert data["motion"]["transients"][1]["quantity"] == "omega_jd"
    assert data["symbolic"]["points"] == 50 and data["empirical"]["seed"] == 7
    json.dumps(data, allow_nan=False)  # strict JSON
    assert dataclasses.replace(_FAILING, symbolic=None).to_dict()["symbolic"] is None
    assert dataclasses.replace(_FAILING, empirical=None).to_dict()["empirical"] is None


# -- warn_if_violated: the warning's origin and the cache --------------------------------


def test_warning_points_at_the_caller(paper: Scenario) -> None:
    """Oracle: ``stacklevel=2``: the StabilityWarning is attributed to the caller of
    warn_if_violated (this file), not to gains.py itself nor to the caller's caller
    (pytest). (Under mutmut a trampoline frame sits in between, so only "not gains.py,
    not pytest" is asserted, which holds there too.)"""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warn_if_violated(dataclasses.replace(paper, controller=_controller(paper, K_x=60.0)))
    assert len(caught) == 1 and caught[0].category is StabilityWarning
    origin = caught[0].filename
    assert os.path.basename(origin) != "gains.py" and "_pytest" not in origin, origin


def test_report_cache_keys_on_the_condition_tables(paper: Scenario) -> None:
    """Oracle: the check runs once per scenario up to its seed (and order of the pattern
    table): from an empty cache, the same report object comes back for another seed or
    the patterns listed in another order, a new one for another K_x."""
    gains._deterministic_report.cache_clear()
    first = warn_if_violated(paper)
    assert first.holds and first.scenario == "paper-square"
    assert warn_if_violated(dataclasses.replace(paper, seed=paper.seed + 1)) is first
    patterns = dict(reversed(list(paper.formation.patterns.items())))
    assert list(patterns) != list(paper.formation.patterns)
    reordered = dataclasses.replace(
        paper, formation=dataclasses.replace(paper.formation, patterns=patterns)
    )
    assert warn_if_violated(reordered) is first
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        other = warn_if_violated(
            dataclasses.replace(paper, controller=_controller(paper, K_x=60.0))
        )
    assert other is not first and not other.holds


def test_condition_key_equality(paper: Scenario) -> None:
    """Oracle: two scenarios that differ only in their seed are the same key; another
    K_x is another key; a key is never equal to something that is not a key."""
    key = gains._ByConditions(paper)
    assert key == gains._ByConditions(dataclasses.replace(paper, seed=paper.seed + 3))
    assert key != gains._ByConditions(
        dataclasses.replace(paper, controller=_controller(paper, K_x=0.3))
    )
    assert key != "paper-square" and key.scenario is paper


def test_condition_keys_hash_by_content(paper: Scenario) -> None:
    """Oracle: equal keys hash equal (seed only differs) and keys of different gains hash
    apart (four K_x: four hashes; a coincidence of 64-bit string hashes is ~2⁻⁶⁴), so the
    cache finds a scenario by its hash rather than by comparing every entry."""
    key = gains._ByConditions(paper)
    assert hash(key) == hash(gains._ByConditions(dataclasses.replace(paper, seed=paper.seed + 3)))
    hashes = {
        hash(gains._ByConditions(dataclasses.replace(paper, controller=_controller(paper, K_x=k))))
        for k in (0.2, 0.3, 0.4, 0.5)
    }
    assert len(hashes) == 4
