"""Stability conditions of Section 3.1 (Eq. 18–25): analytic answers and the paper's values."""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rhc_toolbox
from rhc_toolbox.config.scenario import ControllerConfig, Scenario
from rhc_toolbox.control.desired_motion import motion_bounds
from rhc_toolbox.errors import StabilityWarning
from rhc_toolbox.stability.gains import (
    GainReport,
    check_gains,
    eq21_conditions,
    gain_interval,
    warn_if_violated,
)
from rhc_toolbox.stability.lyapunov import closed_loop_derivatives, symbolic_check
from rhc_toolbox.world import model
from rhc_toolbox.world.formation import Formation
from rhc_toolbox.world.reference import PolylineReference

FloatArray = npt.NDArray[np.float64]


def _with(scenario: Scenario, **controller: float) -> Scenario:
    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, **controller)
    )


def _conditions(report: GainReport) -> dict[str, rhc_toolbox.stability.gains.Condition]:
    return {c.name: c for c in report.conditions}


@pytest.fixture(scope="module")
def paper_report(paper: Scenario) -> GainReport:
    return check_gains(paper, empirical_samples=2000)


def test_paper_parameters_pass_every_condition_with_their_margins(
    paper_report: GainReport,
) -> None:
    c = _conditions(paper_report)
    assert paper_report.holds and not paper_report.failures
    # γ = 2, q_x = 0.2, r_u = 0.04, K_x = 0.2: 2·0.2 − 0.2 − 0.04·0.2² = 0.1984
    assert c["Eq. 21 (x_e)"].margin == pytest.approx(0.1984, abs=1e-12)
    # q_ψ = 0.02, r_ω = 0.04, K_ψ = 0.2: 0.4 − 0.02 − 0.0016 = 0.3784
    assert c["Eq. 21 (ψ_e)"].margin == pytest.approx(0.3784, abs=1e-12)
    # u_max = 2 ≥ 2·(0.5 m/s path speed + 0.4·1.15 m/s top current) = 1.92
    assert c["Eq. 24"].bound == pytest.approx(1.92, abs=1e-9)
    assert c["Eq. 24"].margin == pytest.approx(0.08, abs=1e-9)
    # K_ψ = 0.2 ≤ ω_max/π = (π/2)/π = 0.5
    assert c["Eq. 25"].bound == pytest.approx(0.5, abs=1e-12)
    assert c["Eq. 25"].margin == pytest.approx(0.3, abs=1e-12)


def test_paper_admissible_intervals(paper_report: GainReport) -> None:
    c = _conditions(paper_report)
    k_x, gamma_x = c["Eq. 21 (x_e)"].admissible
    # roots of 0.04 K² − 2K + 0.2 = 0: (2 ∓ √3.968)/0.08, the paper's 0.1 ≤ K_x ≤ 49.9
    assert k_x.low == pytest.approx((2 - math.sqrt(3.968)) / 0.08, rel=1e-12)
    assert k_x.high == pytest.approx((2 + math.sqrt(3.968)) / 0.08, rel=1e-12)
    assert round(k_x.low, 1) == 0.1 and round(k_x.high, 1) == 49.9
    assert gamma_x.low == pytest.approx(0.2 / 0.2 + 0.04 * 0.2)  # γ ≥ q/K + rK = 1.008
    k_psi = c["Eq. 25"].admissible[0]
    assert (k_psi.low, k_psi.high, k_psi.low_open) == (0.0, pytest.approx(0.5), True)
    assert c["Eq. 24"].admissible[0].low == pytest.approx(1.92)


@pytest.mark.parametrize(("field", "value"), [("K_x", 60.0), ("K_x", 0.05), ("gamma", 0.1)])
def test_eq21_failures_are_named(paper: Scenario, field: str, value: float) -> None:
    report = check_gains(_with(paper, **{field: value}), symbolic_points=0, empirical_samples=0)
    assert not report.holds
    names = {c.name for c in report.failures}
    assert "Eq. 21 (x_e)" in names and all(c.equation == "Eq. 21" for c in report.failures)
    assert "Eq. 21" in report.failure_summary() and "FAILED" in report.table()


def test_k_psi_above_omega_max_over_pi_fails_eq25(paper: Scenario) -> None:
    report = check_gains(_with(paper, K_psi=0.6), symbolic_points=0, empirical_samples=0)
    assert [c.name for c in report.failures] == ["Eq. 25"]
    assert report.failures[0].margin == pytest.approx(-0.1)


def test_top_current_breaks_the_speed_condition(paper: Scenario) -> None:
    # 2·(0.5 + 0.6·1.15) = 2.38 > 2
    current = dataclasses.replace(paper.current, speed=0.6)
    report = check_gains(
        dataclasses.replace(paper, current=current), symbolic_points=0, empirical_samples=0
    )
    assert [c.name for c in report.failures] == ["Eq. 24"]
    assert report.failures[0].bound == pytest.approx(2 * (0.5 + 0.69))


_weights = st.one_of(st.just(0.0), st.floats(1e-3, 5.0))  # no subnormal weights
_positive = st.floats(0.01, 20.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(gamma=_positive, q=_weights, r=_weights, k=_positive)
def test_eq21_intervals_are_consistent(gamma: float, q: float, r: float, k: float) -> None:
    controller = ControllerConfig(
        horizon=10, dt=0.2, gamma=gamma, Q=(q, 0.2, q), R=(r, r), collision_penalty=0.0,
        K_x=k, K_psi=k, d_safe=1.0,
    )  # fmt: skip
    cond = eq21_conditions(controller)[0]
    interval, gamma_bound = cond.admissible
    assert cond.holds == (gamma * k - q - r * k * k >= 0)
    eps = 1e-6

    def holds(**change: float) -> bool:
        return eq21_conditions(dataclasses.replace(controller, **change))[0].holds

    if interval.is_empty:
        assert gamma * gamma < 4 * r * q and not cond.holds
    else:
        assert holds(K_x=interval.low * (1 + eps) + 1e-12)
        if interval.low > 0:
            assert not holds(K_x=interval.low * (1 - eps))
        if math.isfinite(interval.high):
            assert holds(K_x=interval.high * (1 - eps))
            assert not holds(K_x=interval.high * (1 + eps))
    assert holds(gamma=gamma_bound.low * (1 + eps) + 1e-12)
    if gamma_bound.low * (1 - eps) > 0:
        assert not holds(gamma=gamma_bound.low * (1 - eps))


@settings(max_examples=40, deadline=None)
@given(u_max=st.floats(0.5, 4.0), omega_max=st.floats(0.2, 3.0), k_psi=st.floats(0.01, 1.0))
def test_eq24_eq25_intervals_are_consistent(
    paper: Scenario, u_max: float, omega_max: float, k_psi: float
) -> None:
    vehicles = dataclasses.replace(paper.vehicles, u_max=u_max, omega_max=omega_max)
    scenario = _with(dataclasses.replace(paper, vehicles=vehicles), K_psi=k_psi)
    c = _conditions(check_gains(scenario, symbolic_points=0, empirical_samples=0))
    speed, yaw = c["Eq. 24"].admissible[0], c["Eq. 25"].admissible[0]
    assert c["Eq. 24"].holds == speed.contains(u_max)
    assert c["Eq. 25"].holds == yaw.contains(k_psi)
    assert yaw.high == pytest.approx(omega_max / math.pi)  # the paper's square: ω_jd = 0
    eps = 1e-6

    def check(**change: float) -> dict[str, bool]:
        v = dataclasses.replace(vehicles, **change)
        report = check_gains(
            dataclasses.replace(scenario, vehicles=v), symbolic_points=0, empirical_samples=0
        )
        return {k.name: k.holds for k in report.conditions}

    if speed.low * (1 + eps) >= 0.5:  # u_max must stay above the path speed
        assert check(u_max=speed.low * (1 + eps))["Eq. 24"]
        assert not check(u_max=speed.low * (1 - eps))["Eq. 24"]
    assert check(omega_max=math.pi * k_psi * (1 + eps))["Eq. 25"]
    assert not check(omega_max=math.pi * k_psi * (1 - eps))["Eq. 25"]


def test_gain_interval_edge_cases() -> None:
    linear = gain_interval("controller.K_x", "K_x", gamma=2.0, q=0.5, r=0.0)  # K ≥ q/γ
    assert (linear.low, linear.high) == (0.25, math.inf)
    assert gain_interval("controller.K_x", "K_x", gamma=1.0, q=1.0, r=1.0).is_empty  # 1 < 4
    free = gain_interval("controller.K_x", "K_x", gamma=2.0, q=0.0, r=0.5)  # (0, γ/r]
    assert free.low_open and free.high == pytest.approx(4.0) and not free.contains(0.0)


def test_symbolic_derivation_matches_eq20_on_1000_points() -> None:
    check = symbolic_check(points=1000, seed=1)
    assert check.points == 1000
    assert check.eq20_max_error < 1e-9 and check.eq20_agrees
    assert check.eq6_max_error < 1e-9
    # Eq. 8's last line as printed keeps −ω x_e y_e; removing it restores agreement
    assert check.eq8_max_error > 1.0 and check.eq8_corrected_max_error < 1e-9


def test_derived_rate_on_omega_is_the_eq21_quadratic_form() -> None:
    """On Ω, ġ + L = −0.1984 x_e² − 0.3784 ψ_e² for the paper's weights and gains."""
    f = closed_loop_derivatives()
    x_e, psi_e, psi = 1.5, 0.7, 0.3
    eta = [2.0, -1.0, psi]
    eta_d = [2.0 + x_e * math.cos(psi), -1.0 + x_e * math.sin(psi), psi + psi_e]
    out = f(eta, eta_d, 0.5, 0.1, 0.4, 0.8, 2.0, [0.2, 0.2, 0.02], [0.04, 0.04], [0.2, 0.2])
    assert float(out[5]) == pytest.approx(-0.1984 * x_e**2 - 0.3784 * psi_e**2, abs=1e-12)


def test_derived_rate_matches_a_simulated_trajectory() -> None:
    """ġ + L from CasADi equals a finite difference of g along an RK4-simulated loop."""
    f = closed_loop_derivatives()
    gamma, Q, R, K = 2.0, (0.2, 0.2, 0.02), (0.04, 0.04), (0.3, 0.4)
    eta = np.array([1.0, 2.0, 0.4])
    eta_d = np.array([3.0, 1.0, -0.5])
    u_d, omega_d, speed, direction = 0.6, 0.2, 0.4, 0.9
    current = np.array([speed * math.cos(direction), speed * math.sin(direction)])

    def g_and_l(e: FloatArray, e_d: FloatArray) -> tuple[float, float]:
        err = np.asarray(model.body_error(e, e_d), dtype=float).ravel()
        inputs = model.terminal_control(err, e[2], u_d, omega_d, current, *K)
        u_e = np.asarray(
            model.control_split(inputs, e[2], err[2], u_d, omega_d, current), dtype=float
        ).ravel()
        return 0.5 * gamma * err @ err, float(err @ (np.array(Q) * err) + u_e @ (np.array(R) * u_e))

    h = 1e-5
    derivative = []
    for sign in (1.0, -1.0):  # central difference of g along the continuous loop
        e, e_d = eta.copy(), eta_d.copy()
        err = np.asarray(model.body_error(e, e_d), dtype=float).ravel()
        inputs = np.asarray(model.terminal_control(err, e[2], u_d, omega_d, current, *K))
        e = np.asarray(model.rk4_step(e, inputs, current, sign * h), dtype=float).ravel()
        e_d = np.asarray(
            model.rk4_step(e_d, [u_d, omega_d], [0.0, 0.0], sign * h), dtype=float
        ).ravel()
        derivative.append(g_and_l(e, e_d)[0])
    g_dot = (derivative[0] - derivative[1]) / (2 * h)
    expected = g_dot + g_and_l(eta, eta_d)[1]
    out = f(eta, eta_d, u_d, omega_d, speed, direction, gamma, Q, R, K)
    assert float(out[5]) == pytest.approx(expected, abs=1e-6)


def test_empirical_check_on_the_paper(paper_report: GainReport) -> None:
    e = paper_report.empirical
    assert e is not None and e.samples == 2000 and e.steps == 10
    assert e.instant_rate == 0.0  # Eq. 21 holds: ġ + L ≤ 0 everywhere on Ω
    assert 0.0 <= e.first_step_rate < 0.05  # a δt-step leaves Ω; small discrete excess
    assert e.first_step_rate <= e.any_step_rate <= 1.0


def test_empirical_check_when_eq21_fails(paper: Scenario) -> None:
    """γ = 0.1 makes both quadratics of Eq. 21 negative: ġ + L > 0 on all of Ω but x = ψ = 0."""
    report = check_gains(_with(paper, gamma=0.1), symbolic_points=0, empirical_samples=500)
    assert report.empirical is not None and report.empirical.instant_rate == 1.0


def test_paper_desired_motion_and_transients(paper_report: GainReport) -> None:
    m = paper_report.motion
    assert m.sup_u_d == pytest.approx(0.5, abs=1e-9)  # rigid formation on straight sides
    assert m.sup_omega_d == pytest.approx(0.0, abs=1e-9)
    assert m.top_current == pytest.approx(0.46)
    by_event = {(t.time, t.quantity): t for t in m.transients}
    assert sorted({t for t, _ in by_event}) == [40.0, 80.0, 120.0]
    assert by_event[(40.0, "u_jd")].cause == "corner"
    assert by_event[(80.0, "u_jd")].cause == "corner + pattern switch"
    # 40 s: vehicle 4 (offset [−7.5, 0]) jumps from (12.4, 0) to (20, −7.5) in one step
    corner = by_event[(40.0, "u_jd")]
    assert corner.vehicle == 4 and corner.raw == pytest.approx(math.hypot(7.6, 7.5) / 0.2)
    # 80 s: vehicle 4 goes from (20, 12.4) (P1 heading +y) to (20, 27.5) (P2 heading −x)
    switch = by_event[(80.0, "u_jd")]
    assert switch.vehicle == 4 and switch.raw == pytest.approx(15.1 / 0.2)
    assert switch.saturated == 2.0  # u_max
    assert by_event[(80.0, "omega_jd")].saturated == pytest.approx(math.pi / 2)
    assert "warning: one-step transients" in paper_report.table()


@dataclass(frozen=True)
class _CircleReference(PolylineReference):
    """A circle of radius ``radius`` traversed counter-clockwise at ``speed``."""

    radius: float = 10.0

    def pose(self, times: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        t = np.atleast_1d(np.asarray(times, dtype=float))
        angle = self.speed * t / self.radius
        positions = self.radius * np.column_stack([np.sin(angle), 1 - np.cos(angle)])
        return positions, angle


def test_arcs_are_picked_up_through_the_reference_pose(paper: Scenario) -> None:
    """On a circle of radius ρ, an offset y_p (left) moves at v(1 − y_p/ρ) and turns at v/ρ."""
    reference = _CircleReference(np.array([[0.0, 0.0], [1e6, 0.0]]), 0.5, radius=10.0)
    offsets = np.array([[[0.0, 2.0], [0.0, -2.0], [0.0, 4.0], [0.0, -4.0]]])
    formation = Formation(
        reference=reference,
        pattern_offsets=offsets,
        starts=np.array([0.0]),
        pattern_names=("P2",),
        mu=(1, 1, 1, 1),
        neighbors=((), (0,), (0,), (1,)),
    )
    scenario = dataclasses.replace(paper, duration=20.0)
    m = motion_bounds(scenario, formation)
    assert m.sup_u_d == pytest.approx(0.5 * (1 + 4 / 10), rel=1e-4)  # outer vehicle 4
    assert m.sup_omega_d == pytest.approx(0.5 / 10, rel=1e-4)
    assert m.transients == ()


def test_warn_if_violated_warns_once_naming_the_failures(paper: Scenario) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = warn_if_violated(paper)
    assert report.holds and not caught
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = warn_if_violated(_with(paper, K_x=60.0, K_psi=0.6))
    assert isinstance(report, GainReport) and not report.holds
    assert len(caught) == 1 and caught[0].category is StabilityWarning
    text = str(caught[0].message)
    assert "Eq. 21 (x_e)" in text and "Eq. 25" in text and "Eq. 24" not in text


def test_report_is_frozen_and_exported(paper_report: GainReport) -> None:
    assert rhc_toolbox.check_gains is check_gains and rhc_toolbox.GainReport is GainReport
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_report.scenario = "x"  # type: ignore[misc]
    data = paper_report.to_dict()
    assert data["holds"] is True and len(data["conditions"]) == 4
