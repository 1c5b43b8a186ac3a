"""Independent oracles for the Lyapunov checks of Section 3.1 (``stability/lyapunov.py``).

Issue 26. The module's own tests compared the CasADi derivation with the printed closed
forms at random points; what the checks *report* (the fields of :class:`SymbolicCheck`
and :class:`EmpiricalCheck`), where they sample, and the discrete Eq. 18 step were
checked only loosely. Here:

- (a) one δt of the clipped Eq. 19 loop (``_closed_loop_step``) at hand-picked states
  where the motion is exact in closed form (straight surge, turn on the spot, standing
  still), with asymmetric γ, Q, R, K_x ≠ K_ψ and ω_jd ≠ 0, and the clip flag at states
  clipped in u only, in ω only by 0.05 rad/s, and not at all;
- (b) ġ + L, V̇, η̇_e and u_e of ``closed_loop_derivatives`` at one state off Ω
  against Eq. 6, the corrected Eq. 8 and Eq. 20 written out by hand;
- (c) the points both checks draw, against the bands their docstrings state (recorded
  by wrapping the functions the checks evaluate, the real ones underneath);
- (d) the counting of ``empirical_check`` (rates, the 1e-12 tolerance edge taken
  exactly, the step-to-step state hand-over) with a scripted step function whose
  decreases and clip flags are chosen here, so every rate is a hand count;
- (e) the SymbolicCheck fields under a planted discrepancy δ in the printed Eq. 20, and
  Eq. 8's reported error as max |ω x_e y_e| (the term the printed line keeps).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import pytest

from rhc_toolbox.config.scenario import ControllerConfig, Scenario, VehiclesConfig
from rhc_toolbox.stability import lyapunov
from rhc_toolbox.stability.lyapunov import (
    SamplingBands,
    _closed_loop_step,
    closed_loop_derivatives,
    empirical_check,
    symbolic_check,
)

GAMMA, Q, R, K_X, K_PSI, DT = 1.5, (0.3, 0.5, 0.07), (0.04, 0.09), 0.3, 0.4, 0.2


@pytest.fixture(scope="module")
def configs(paper: Scenario) -> tuple[ControllerConfig, VehiclesConfig]:
    """Asymmetric weights and gains; bounds u ∈ [0, 2] m/s, |ω| ≤ 1 rad/s."""
    controller = dataclasses.replace(
        paper.controller, dt=DT, gamma=GAMMA, Q=Q, R=R, K_x=K_X, K_psi=K_PSI, horizon=10
    )
    vehicles = dataclasses.replace(paper.vehicles, u_min=0.0, u_max=2.0, omega_max=1.0)
    return controller, vehicles


def _step(
    configs: tuple[ControllerConfig, VehiclesConfig],
    eta: list[float],
    eta_d: list[float],
    u_d: float,
    omega_d: float,
    current: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray, float, float]:
    out = _closed_loop_step(*configs)(eta, eta_d, u_d, omega_d, list(current))
    return (
        np.asarray(out[0], dtype=float).ravel(),
        np.asarray(out[1], dtype=float).ravel(),
        float(out[2]),
        float(out[3]),
    )


# (a) one δt of the clipped Eq. 19 loop ---------------------------------------------------


def test_step_straight_surge_is_eq18_by_hand(configs: Any) -> None:
    """η = 0, η_d = (1.5, 0, 0), u_jd = 0.5, ω_jd = 0, no current.

    Eq. 19: u = K_x x_e + u_jd cos 0 = 0.45 + 0.5 = 0.95 (inside [0, 2]), ω = 0: no clip.
    Both move along x at constant speed (RK4 exact): x⁺ = 0.19, x_d⁺ = 1.6, so
    x_e⁺ = 1.41 = x_e(1 − K_x δt). u_e = K_x x_e = 0.45, ω_e = 0. Eq. 18:
    (γ/2)(1.41² − 1.5²) + δt(q_x 1.5² + r_u 0.45²) = 0.75·(−0.2619) + 0.2·0.6831 = −0.059805.
    """
    eta_next, eta_d_next, decrease, clipped = _step(configs, [0, 0, 0], [1.5, 0, 0], 0.5, 0.0)
    np.testing.assert_allclose(eta_next, [0.19, 0.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(eta_d_next, [1.6, 0.0, 0.0], atol=1e-14)
    assert decrease == pytest.approx(-0.059805, abs=1e-13)
    assert clipped == 0.0


def test_step_turn_on_the_spot_with_omega_d(configs: Any) -> None:
    """η = (0, 0, 0.3), η_d = (0, 0, 0.8): ψ_e = 0.5; u_jd = 0, ω_jd = 0.2, no current.

    Eq. 19: u = 0 (= u_min: no clip), ω = K_ψ ψ_e + ω_jd = 0.4 (inside ±1). Both turn on
    the spot: ψ⁺ = 0.38, ψ_d⁺ = 0.84, ψ_e⁺ = 0.46 = ψ_e(1 − K_ψ δt). u_e = (0, 0.2).
    Eq. 18: 0.75·(0.46² − 0.5²) + 0.2·(q_ψ 0.25 + r_ω 0.04) = −0.0288 + 0.00422 = −0.02458.
    """
    eta_next, eta_d_next, decrease, clipped = _step(configs, [0, 0, 0.3], [0, 0, 0.8], 0.0, 0.2)
    np.testing.assert_allclose(eta_next, [0.0, 0.0, 0.38], atol=1e-14)
    np.testing.assert_allclose(eta_d_next, [0.0, 0.0, 0.84], atol=1e-14)
    assert decrease == pytest.approx(-0.02458, abs=1e-13)
    assert clipped == 0.0


def test_step_standing_still_weighs_y_by_q_y(configs: Any) -> None:
    """η = (1, 2, 0), η_d = (1, 2.7, 0): y_e = 0.7 only; u_jd = ω_jd = 0, no current.

    Eq. 19 gives u = ω = 0: nothing moves, η_e⁺ = η_e, u_e = 0, so Eq. 18 is δt q_y y_e²
    = 0.2·0.5·0.49 = 0.049 (the middle weight: a swapped Q would read 0.3 or 0.07).
    """
    eta_next, eta_d_next, decrease, clipped = _step(configs, [1, 2, 0], [1, 2.7, 0], 0.0, 0.0)
    np.testing.assert_allclose(eta_next, [1.0, 2.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(eta_d_next, [1.0, 2.7, 0.0], atol=1e-14)
    assert decrease == pytest.approx(0.049, abs=1e-14)
    assert clipped == 0.0


def test_step_clips_omega_alone_by_a_small_excess(configs: Any) -> None:
    """ψ_e = 0.5, ω_jd = 0.85: raw ω = 0.4·0.5 + 0.85 = 1.05 > ω_max = 1 by 0.05; u = 0.

    Clipped (an excess < 1 rad/s in ω only counts); the vehicle turns at 1 rad/s:
    ψ⁺ = 0.2; the desired point turns at 0.85: ψ_d⁺ = 0.5 + 0.17 = 0.67.
    """
    eta_next, eta_d_next, _, clipped = _step(configs, [0, 0, 0], [0, 0, 0.5], 0.0, 0.85)
    np.testing.assert_allclose(eta_next, [0.0, 0.0, 0.2], atol=1e-14)
    np.testing.assert_allclose(eta_d_next, [0.0, 0.0, 0.67], atol=1e-14)
    assert clipped == 1.0


def test_step_clips_negative_surge_to_u_min(configs: Any) -> None:
    """η_d behind: x_e = −1, u_jd = 0.2: raw u = −0.3 + 0.2 = −0.1 < u_min = 0 → u = 0.

    Clipped in u only (ω = 0); the vehicle stands still, the desired point moves 0.04 m.
    """
    eta_next, eta_d_next, _, clipped = _step(configs, [0, 0, 0], [-1, 0, 0], 0.2, 0.0)
    np.testing.assert_allclose(eta_next, [0.0, 0.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(eta_d_next, [-0.96, 0.0, 0.0], atol=1e-14)
    assert clipped == 1.0


def test_step_function_names_its_inputs(configs: Any) -> None:
    """What a user reads printing the step (f.sx_in, f.disp(True)): its name and inputs."""
    f = _closed_loop_step(*configs)
    assert f.name() == "closed_loop_step"
    names = [str(f.sx_in(i)) for i in range(f.n_in())]
    assert names == [
        "[eta_0, eta_1, eta_2]",
        "[eta_d_0, eta_d_1, eta_d_2]",
        "u_d",
        "omega_d",
        "[current_0, current_1]",
    ]


# (b) the continuous-time derivation at one state off Ω -----------------------------------


def test_derivatives_off_omega_against_eq6_eq8_eq20_by_hand() -> None:
    """η = 0 (ψ = 0), η_d = (1.2, −0.8, 0.6): x_e = 1.2, y_e = −0.8, ψ_e = 0.6; u_jd = 0.7,
    ω_jd = 0.25, V_c = 0.4 at ψ_c = 0.9; γ = 1.5, Q = (0.3, 0.5, 0.07), R = (0.04, 0.09),
    K = (0.3, 0.4).

    Eq. 19: u_e = K_x x_e = 0.36, ω_e = K_ψ ψ_e = 0.24, ω = ω_e + ω_jd = 0.49.
    With c = u_jd sin ψ_e − V sin(ψ_c − ψ): Eq. 6 η̇_e = [ω y − u_e, −ω x + c, −ω_e];
    Eq. 8 corrected V̇ = −u_e x − ω_e ψ_e + y c; Eq. 20 ġ + L = −(γK_x − q_x − r_u K_x²)x²
    − (γK_ψ − q_ψ − r_ω K_ψ²)ψ² + q_y y² + γ y c.
    """
    x, y, pe, u_d, w_d, v, pc = 1.2, -0.8, 0.6, 0.7, 0.25, 0.4, 0.9
    out = closed_loop_derivatives()(
        [0, 0, 0], [x, y, pe], u_d, w_d, v, pc, GAMMA, list(Q), list(R), [K_X, K_PSI]
    )
    eta_e, eta_e_dot, omega, u_e, v_dot, total = (np.asarray(o, dtype=float).ravel() for o in out)
    c = u_d * math.sin(pe) - v * math.sin(pc)
    u_e_hand, w_e_hand, w = K_X * x, K_PSI * pe, K_PSI * pe + w_d
    np.testing.assert_allclose(eta_e, [x, y, pe], atol=1e-15)
    np.testing.assert_allclose(u_e, [u_e_hand, w_e_hand], atol=1e-15)
    assert float(omega[0]) == pytest.approx(w, abs=1e-15)
    np.testing.assert_allclose(eta_e_dot, [w * y - u_e_hand, -w * x + c, -w_e_hand], atol=1e-14)
    assert float(v_dot[0]) == pytest.approx(-u_e_hand * x - w_e_hand * pe + y * c, abs=1e-14)
    a = GAMMA * K_X - Q[0] - R[0] * K_X**2
    b = GAMMA * K_PSI - Q[2] - R[1] * K_PSI**2
    expected = -a * x**2 - b * pe**2 + Q[1] * y**2 + GAMMA * y * c
    assert float(total[0]) == pytest.approx(expected, abs=1e-14)


def test_derivatives_function_names_its_inputs() -> None:
    """The inputs in the docstring's order and names (what f.sx_in / f.disp(True) show)."""
    f = closed_loop_derivatives()
    assert f.name() == "derived"
    assert [str(f.sx_in(i)) for i in range(f.n_in())] == [
        "[eta_0, eta_1, eta_2]",
        "[eta_d_0, eta_d_1, eta_d_2]",
        "u_d",
        "omega_d",
        "V",
        "psi_c",
        "gamma",
        "[Q_0, Q_1, Q_2]",
        "[R_0, R_1]",
        "[K_0, K_1]",
    ]


# (c) where the checks sample --------------------------------------------------------------


class _Recorder:
    """Wraps a factory of CasADi Functions; records the arguments and outputs of every
    call of the mapped Function (the real Function computes them)."""

    def __init__(self, factory: Callable[..., ca.Function], total: float | None = None) -> None:
        self.factory = factory
        self.total = total  # if set, output 5 (ġ + L) is replaced by this value everywhere
        self.calls: list[tuple[list[np.ndarray], list[np.ndarray]]] = []

    def __call__(self, *args: Any) -> Any:
        real = self.factory(*args)
        recorder = self

        class _Mappable:
            def map(self, n: int) -> Callable[..., Any]:
                mapped = real.map(n)

                def call(*inputs: Any) -> Any:
                    out = list(mapped(*inputs))
                    if recorder.total is not None:
                        out[5] = ca.DM.ones(1, n) * recorder.total
                    recorder.calls.append(
                        (
                            [np.asarray(a, dtype=float) for a in inputs],
                            [np.asarray(o, dtype=float) for o in out],
                        )
                    )
                    return out

                return call

        return _Mappable()


def _assert_band(values: np.ndarray, low: float, high: float, n: int) -> None:
    """n distinct draws inside [low, high] reaching within 5 % of the band's width of
    both ends (for n ≥ 500 uniform draws, missing an end has probability < 1e-11)."""
    values = np.asarray(values, dtype=float)
    assert values.shape == (n,)
    assert len(np.unique(values)) == n
    assert low <= values.min() and values.max() <= high
    width = high - low
    assert values.min() < low + 0.05 * width and values.max() > high - 0.05 * width


def test_symbolic_check_samples_the_documented_bands(monkeypatch: pytest.MonkeyPatch) -> None:
    """The docstring: poses in ±20 m, headings in ±π, the heading error inside ±0.99π
    (away from the wrap), u_jd in [0, 3], ω_jd in ±2, V_c in [0, 1.5], ψ_c in ±π,
    γ in (0, 10], Q, R in [0, 2], gains in (0, 10]; one draw per point and entry."""
    recorder = _Recorder(closed_loop_derivatives)
    monkeypatch.setattr(lyapunov, "closed_loop_derivatives", recorder)
    n = 1000
    check = symbolic_check(points=n, seed=3)
    assert check.points == n
    ((args, _),) = recorder.calls
    eta, eta_d, u_d, omega_d, speed, direction, gamma, q, r, k = args
    assert eta.shape == eta_d.shape == (3, n) and q.shape == (3, n) and r.shape == (2, n)
    for row in (*eta[:2], *eta_d[:2]):
        _assert_band(row, -20, 20, n)
    _assert_band(eta[2], -math.pi, math.pi, n)
    _assert_band(eta_d[2] - eta[2], -0.99 * math.pi, 0.99 * math.pi, n)
    _assert_band(u_d, 0, 3, n)
    _assert_band(omega_d, -2, 2, n)
    _assert_band(speed, 0, 1.5, n)
    _assert_band(direction, -math.pi, math.pi, n)
    _assert_band(gamma, 0, 10, n)
    assert gamma.min() > 0
    for row in (*q, *r):
        _assert_band(row, 0, 2, n)
    assert k.shape == (2, n)
    for row in k:
        _assert_band(row, 0, 10, n)
        assert row.min() > 0


def test_empirical_check_samples_omega_and_the_bands(
    configs: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The docstring: x_e ~ U[0, x_max], y_e = 0, ψ_e ~ U(−π, π], heading ~ U(−π, π],
    the vehicle at the origin; u_jd, ω_jd (±omega_d), V_c, ψ_c in the bands (asymmetric
    here), and the step fed V_c = V[cos ψ_c, sin ψ_c] (Eq. 1)."""
    derived = _Recorder(closed_loop_derivatives)
    step = _Recorder(_closed_loop_step)
    monkeypatch.setattr(lyapunov, "closed_loop_derivatives", derived)
    monkeypatch.setattr(lyapunov, "_closed_loop_step", step)
    bands = SamplingBands(
        u_d=(0.1, 0.9), omega_d=0.3, current_speed=(0.1, 0.5), current_direction=(0.2, 1.0)
    )
    n, x_max = 600, 2.5
    empirical_check(*configs, bands, samples=n, seed=4, x_max=x_max)
    ((args, _),) = derived.calls
    eta, eta_d, u_d, omega_d, speed, direction = args[:6]
    psi = eta[2]
    np.testing.assert_array_equal(eta[:2], np.zeros((2, n)))
    _assert_band(psi, -math.pi, math.pi, n)
    x_e = eta_d[0] * np.cos(psi) + eta_d[1] * np.sin(psi)
    y_e = -eta_d[0] * np.sin(psi) + eta_d[1] * np.cos(psi)
    np.testing.assert_allclose(y_e, 0.0, atol=1e-12)
    _assert_band(x_e, 0.0, x_max, n)
    _assert_band(eta_d[2] - psi, -math.pi, math.pi, n)
    _assert_band(u_d, 0.1, 0.9, n)
    _assert_band(omega_d, -0.3, 0.3, n)
    _assert_band(speed, 0.1, 0.5, n)
    _assert_band(direction, 0.2, 1.0, n)
    assert len(step.calls) == configs[0].horizon
    current = step.calls[0][0][4]
    np.testing.assert_allclose(current[0], speed * np.cos(direction), atol=1e-15)
    np.testing.assert_allclose(current[1], speed * np.sin(direction), atol=1e-15)


# (d) the counting of empirical_check, with a scripted step --------------------------------

TOL = 1e-12
ABOVE = float(np.nextafter(TOL, 1.0))
# decrease of Eq. 18 per step (rows) and sample (columns); a violation is > 1e-12
DECREASE = np.array(
    [
        [TOL, ABOVE, 0.0, -1.0],  # step 0: sample 1 only (sample 0 sits on the edge)
        [0.0, 0.0, 5.0, 7.0],  # step 1: samples 2, 3
        [0.0, 1.0, 0.0, 3.0],  # step 2: samples 1, 3
    ]
)
CLIP = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 0.0]])
INSTANT = np.array([TOL, ABOVE, -3.0, 0.0])  # ġ + L at the sampled states


class _ScriptedStep:
    """Stands in for ``_closed_loop_step``: returns DECREASE and CLIP of the step whose
    index it reads from η's x (η⁺ = η + [1, 0, 0], η_d⁺ = η_d + 1), records its inputs."""

    def __init__(self) -> None:
        self.inputs: list[list[np.ndarray]] = []
        self.outputs: list[tuple[np.ndarray, np.ndarray]] = []

    def __call__(self, controller: Any, vehicles: Any) -> Any:
        script = self

        class _Mappable:
            def map(self, n: int) -> Callable[..., Any]:
                assert n == DECREASE.shape[1]

                def call(*inputs: Any) -> Any:
                    arrays = [np.asarray(a, dtype=float) for a in inputs]
                    script.inputs.append(arrays)
                    m = round(float(arrays[0][0, 0]))
                    eta_next = arrays[0] + np.array([[1.0], [0.0], [0.0]])
                    eta_d_next = arrays[1] + 1.0
                    script.outputs.append((eta_next, eta_d_next))
                    return eta_next, eta_d_next, DECREASE[m][None, :], CLIP[m][None, :]

                return call

        return _Mappable()


class _ScriptedDerivatives:
    """Stands in for ``closed_loop_derivatives``: output 5 (ġ + L) is INSTANT."""

    def map(self, n: int) -> Callable[..., Any]:
        return lambda *inputs: [None] * 5 + [INSTANT[None, :]]


def test_empirical_rates_are_hand_counts_at_the_tolerance_edge(
    configs: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Violations are decreases > 1e-12 (exactly 1e-12 is not one), over M = 3 steps and
    4 samples: step 0 has 1 (sample 1), step 1 has 2, step 2 has 2, samples 1, 2, 3
    violate somewhere. So first_step_rate = 1/4, any_step_rate = 3/4, step_rate = 5/12;
    clip flags 1 + 0 + 3 of 12: clipped_rate = 1/3; ġ + L > 1e-12 at sample 1 only:
    instant_rate = 1/4. Each step gets the previous step's η⁺, η_d⁺ and the same
    u_jd, ω_jd, V_c."""
    assert lyapunov._VIOLATION_TOL == TOL
    script = _ScriptedStep()
    monkeypatch.setattr(lyapunov, "_closed_loop_step", script)
    monkeypatch.setattr(lyapunov, "closed_loop_derivatives", lambda: _ScriptedDerivatives())
    controller = dataclasses.replace(configs[0], horizon=3)
    bands = SamplingBands(
        u_d=(0.1, 0.9), omega_d=0.3, current_speed=(0.1, 0.5), current_direction=(0.2, 1.0)
    )
    check = empirical_check(controller, configs[1], bands, samples=4, seed=7, x_max=2.5)
    assert (check.samples, check.steps, check.x_max, check.seed) == (4, 3, 2.5, 7)
    assert check.first_step_rate == 0.25
    assert check.any_step_rate == 0.75
    assert check.step_rate == pytest.approx(5 / 12, abs=1e-15)
    assert check.clipped_rate == pytest.approx(1 / 3, abs=1e-15)
    assert check.instant_rate == 0.25
    assert len(script.inputs) == 3
    for m in (1, 2):
        np.testing.assert_array_equal(script.inputs[m][0], script.outputs[m - 1][0])
        np.testing.assert_array_equal(script.inputs[m][1], script.outputs[m - 1][1])
        for i in (2, 3, 4):
            np.testing.assert_array_equal(script.inputs[m][i], script.inputs[0][i])


def test_empirical_check_defaults_and_seed(configs: Any) -> None:
    """The signature's defaults (2000 samples, seed 0, x_max = 5 m) are what the check
    reports, and the same seed draws the same samples (every rate repeats)."""
    bands = SamplingBands(
        u_d=(0.1, 0.9), omega_d=0.3, current_speed=(0.1, 0.5), current_direction=(0.2, 1.0)
    )
    default = empirical_check(*configs, bands)
    assert (default.samples, default.seed, default.x_max, default.steps) == (2000, 0, 5.0, 10)
    again = empirical_check(*configs, bands, samples=300, seed=5)
    assert again == empirical_check(*configs, bands, samples=300, seed=5)
    assert 0.0 < again.any_step_rate < 1.0 and 0.0 < again.clipped_rate < 1.0


def test_empirical_check_tiny_gamma_violates_everywhere(configs: Any) -> None:
    """γ = 1e-3 with δt = 0.2, Q = (0.3, 0.5, 0.07): every decrease of Eq. 18 is
    (γ/2)(|η_e⁺|² − |η_e|²) + δt L ≥ Σ_i (δt q_i − γ/2) e_i² ≥ 0.0135 |η_e|² > 1e-12 (L ≥ ηᵀQη),
    so every step of every sample violates; and Eq. 21 fails in both terms, so ġ + L > 0
    at every sampled state. All rates are 1 (the state is handed on step after step)."""
    controller = dataclasses.replace(configs[0], gamma=1e-3)
    bands = SamplingBands(
        u_d=(0.1, 0.9), omega_d=0.3, current_speed=(0.1, 0.5), current_direction=(0.2, 1.0)
    )
    check = empirical_check(controller, configs[1], bands, samples=300, seed=2)
    assert check.first_step_rate == check.any_step_rate == check.step_rate == 1.0
    assert check.instant_rate == 1.0


def test_empirical_check_one_step_horizon(configs: Any) -> None:
    """With M = 1 the first step is the only one: first, any and all-step rates coincide."""
    controller = dataclasses.replace(configs[0], horizon=1)
    bands = SamplingBands(
        u_d=(0.1, 0.9), omega_d=0.3, current_speed=(0.1, 0.5), current_direction=(0.2, 1.0)
    )
    check = empirical_check(controller, configs[1], bands, samples=300, seed=1)
    assert check.steps == 1
    assert check.first_step_rate == check.any_step_rate == check.step_rate


# (e) the SymbolicCheck fields --------------------------------------------------------------


def test_symbolic_check_defaults_and_seed() -> None:
    """Defaults: 1000 points, seed 0, tolerance 1e-9; the same seed repeats every field."""
    default = symbolic_check()
    assert default.points == 1000 and default.tolerance == 1e-9
    assert default == symbolic_check(points=1000, seed=0, tolerance=1e-9)
    assert symbolic_check(points=200, seed=9) == symbolic_check(points=200, seed=9)


def test_symbolic_check_eq8_error_is_the_dropped_term(monkeypatch: pytest.MonkeyPatch) -> None:
    """The printed Eq. 8 is off by −ω x_e y_e exactly, so its reported error is
    max |ω x_e y_e| over the points (ω, η_e read from the derivation's own outputs)."""
    recorder = _Recorder(closed_loop_derivatives)
    monkeypatch.setattr(lyapunov, "closed_loop_derivatives", recorder)
    check = symbolic_check(points=500, seed=6)
    ((_, out),) = recorder.calls
    eta_e, omega = out[0], out[2].ravel()
    expected = float(np.max(np.abs(omega * eta_e[0] * eta_e[1])))
    assert expected > 1.0
    assert check.eq8_max_error == pytest.approx(expected, rel=1e-9)
    assert check.eq8_corrected_max_error < 1e-9


def test_symbolic_check_reports_a_planted_eq20_discrepancy(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Printed Eq. 20 shifted by δ = 0.5: the absolute error is δ at every point, the
    relative error δ / max(1, |ġ + L|) has its max δ / max(1, min |ġ + L|); 0.5 > 1e-9, so
    Eq. 20 no longer agrees, while at tolerance equal to the relative error it does (≤)."""
    recorder = _Recorder(closed_loop_derivatives)
    real = lyapunov.eq20_printed
    monkeypatch.setattr(lyapunov, "closed_loop_derivatives", recorder)
    monkeypatch.setattr(lyapunov, "eq20_printed", lambda *a: real(*a) + 0.5)
    check = symbolic_check(points=500, seed=8)
    smallest = float(np.min(np.abs(recorder.calls[0][1][5])))
    assert check.eq20_max_error == pytest.approx(0.5, abs=1e-9)
    assert check.eq20_max_relative_error == pytest.approx(0.5 / max(1.0, smallest), rel=1e-9)
    assert not check.eq20_agrees
    at_edge = dataclasses.replace(check, tolerance=check.eq20_max_relative_error)
    assert at_edge.eq20_agrees


def test_symbolic_check_relative_error_floors_the_scale_at_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A derivation reporting ġ + L = 0.5 everywhere (|ġ + L| < 1): the relative error
    divides by max(1, 0.5) = 1, so it equals the absolute error (both far from 0, since
    the printed Eq. 20 is then compared with 0.5)."""
    monkeypatch.setattr(
        lyapunov, "closed_loop_derivatives", _Recorder(closed_loop_derivatives, 0.5)
    )
    check = symbolic_check(points=200, seed=10)
    assert check.eq20_max_error > 1.0
    assert check.eq20_max_relative_error == check.eq20_max_error
