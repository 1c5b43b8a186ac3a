"""Oracles for the forecast (``world/forecast.py``) and the reach pruning that uses its
speed bound (``control/reach.py``), at amplitudes, rotations, phases and errors other
than the defaults, with several error modes (so that a θ read in the wrong order shows),
and reach at a drift bound, a horizon of three steps and a moving centre, on its
boundary.

The oracles: F(p, t) = a·R(φ)·F₀(p, t + τ) + σ√(2/K)Σ_k a_k cos(κ_kᵀp + β_k) (the module
docstring) with F₀ the Lamb–Oseen vortex written out in numpy
(``tests.test_forecast.vortex_velocity``) or a double gyre; the bound's documented
formula a·|F₀|max + σ√(2/K)Σ_k|a_k| with |F₀|max the field's documented peak speed; and
reach's radius d_safe + mδt(u_max + drift bound) + SLACK, kept strictly inside, at m =
1..M only. Distances are exact in binary where a test sits on a boundary."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from rhc_toolbox import load_scenario
from rhc_toolbox.config.scenario import DoubleGyreConfig, ForecastConfig, GridConfig, VortexConfig
from rhc_toolbox.control import reach
from rhc_toolbox.control.problem import ProblemParameters
from rhc_toolbox.world.forecast import Forecast, resolve_forecast
from tests.helpers import asymmetric_settings
from tests.test_forecast import vortex_velocity
from tests.test_oracles_boundaries import below

FloatArray = npt.NDArray[np.float64]

VORTEX = VortexConfig(circulation=12.0, core_radius=2.5, centre=(1.0, -2.0), drift=(0.3, -0.4))
# |drift| = 0.5; swirl peak 0.638173·12/(2π·2.5) = 0.487528: |F₀|max = 0.987528 m/s
PEAK = 0.5 + 0.6381726863389515 * 12.0 / (2 * math.pi * 2.5)
SIGMA = 0.08
# three modes, stacked [κ_x, κ_y, β, a_x, a_y]; |a_k| = 1.0, 1.3, 0.5 (Σ = 2.8)
KX, KY, BETA = [0.11, -0.07, 0.05], [0.02, 0.09, -0.13], [0.4, 2.1, 5.0]
AX, AY = [0.6, -1.2, 0.3], [0.8, 0.5, -0.4]
THETA = np.array(KX + KY + BETA + AX + AY)


def modes(xy: FloatArray, theta: FloatArray = THETA, sigma: float = SIGMA) -> FloatArray:
    """e(p) = σ√(2/K) Σ_k (a_x,k, a_y,k) cos(κ_x,k x + κ_y,k y + β_k), by hand."""
    K = len(theta) // 5
    kx, ky, beta, ax, ay = (theta[i * K : (i + 1) * K] for i in range(5))
    total = np.zeros(2)
    for k in range(K):
        c = math.cos(kx[k] * xy[0] + ky[k] * xy[1] + beta[k])
        total += [ax[k] * c, ay[k] * c]
    return np.asarray(sigma * math.sqrt(2.0 / K) * total, dtype=float)


def rotate(v: FloatArray, degrees: float) -> FloatArray:
    phi = math.radians(degrees)
    c, s = math.cos(phi), math.sin(phi)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def config(**changes: float) -> ForecastConfig:
    return ForecastConfig(kind="vortex", vortex=VORTEX, **changes)  # type: ignore[arg-type]


# --- the speed bound ---------------------------------------------------------------------


def test_the_vortex_peak_speed_by_hand() -> None:
    """|drift| + 0.6381727·Γ/(2π r_c) = 0.5 + 0.6381727·0.7639437 = 0.9875280 m/s; the
    factor is the maximum of (1 − e^{−s²})/s (at s = 1.1209: its derivative vanishes)."""
    peak = PEAK
    assert peak == pytest.approx(0.9875280, abs=1e-7)
    assert VORTEX.peak_speed == pytest.approx(PEAK, rel=1e-15)
    s = 1.1209064
    assert (1 - math.exp(-(s**2))) / s == pytest.approx(0.6381726863389515, abs=1e-12)
    assert 2 * s * s * math.exp(-(s**2)) == pytest.approx(1 - math.exp(-(s**2)), abs=1e-6)


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        # a = 0.7, σ = 0.08, K = 3: 0.7·0.9875280 + 0.08·√(2/3)·2.8 = 0.6912696 + 0.1828952
        ({"amplitude": 0.7, "error_speed": SIGMA, "error_modes": 3}, 0.8741648),
        # rotation and phase change neither |F₀|max nor the error: the same bound
        (
            {"amplitude": 0.7, "rotation_deg": -35.0, "time_offset": 9.0, "error_speed": SIGMA},
            0.8741648,
        ),
        # a = 2.5 and no error: 2.5·0.9875280 (θ is then empty)
        ({"amplitude": 2.5, "rotation_deg": 120.0}, 2.4688201),
        # σ = 0.3, a = 1: 0.9875280 + 0.3·√(2/3)·2.8 = 0.9875280 + 0.6858571
        ({"error_speed": 0.3}, 1.6733851),
    ],
)
def test_the_bound_is_the_documented_formula(changes: dict[str, float], expected: float) -> None:
    """a·|F₀|max + σ√(2/K)Σ_k|a_k| with |a_k| the length of mode k's (a_x, a_y) — the last
    2K entries of θ — at amplitudes, rotations, phases and error speeds other than the
    defaults (K = 3 modes: ``error_modes`` is given the value 3 where the error is on)."""
    forecast = Forecast(config(**{"error_modes": 3, **changes}))
    theta = THETA if forecast.n_params else np.zeros(0)
    assert forecast.n_params == (15 if changes.get("error_speed") else 0)
    assert forecast.bound(theta) == pytest.approx(expected, abs=1e-7)


def test_the_bound_holds_everywhere_and_is_reached_without_an_error() -> None:
    """a = 0.6, φ = 50°, τ = 7 s at t = 3 s: the vortex's centre is then at (1, −2) +
    10·(0.3, −0.4) = (4, −6), and its swirl, 0.487528 m/s at r = 1.1209 r_c, is along the
    drift (0.6, −0.8) at the bearing (−0.8, −0.6) from the centre: |F| = a·0.9875280 =
    0.592517 there (a rotation keeps lengths), the bound; on a ring of 3600 points
    through it and a 60 × 60 grid, |F| never exceeds it. With σ = 0.08 and the three
    modes, every sampled |F| stays below the bound 0.6·0.9875280 + 0.1828952."""
    t = 3.0
    exact = Forecast(config(amplitude=0.6, rotation_deg=50.0, time_offset=7.0))
    bound = exact.bound(np.zeros(0))
    assert bound == pytest.approx(0.6 * PEAK, rel=1e-15)
    centre = np.array([4.0, -6.0])
    peak_point = centre + 1.1209064 * 2.5 * np.array([-0.8, -0.6])
    speed = float(np.hypot(*exact.velocity(peak_point[None], t, np.zeros(0))[0]))
    assert speed == pytest.approx(bound, rel=1e-9) and speed <= bound
    angles = np.linspace(0, 2 * math.pi, 3600, endpoint=False)
    ring = centre + 1.1209064 * 2.5 * np.column_stack([np.cos(angles), np.sin(angles)])
    grid = np.stack(np.meshgrid(np.linspace(-6, 14, 60), np.linspace(-16, 4, 60)), -1)
    points = np.vstack([ring, grid.reshape(-1, 2)])
    assert np.hypot(*exact.velocity(points, t, np.zeros(0)).T).max() <= bound
    noisy = Forecast(config(amplitude=0.6, rotation_deg=50.0, time_offset=7.0, error_speed=SIGMA,
                            error_modes=3))  # fmt: skip
    assert noisy.bound(THETA) == pytest.approx(0.6 * PEAK + 0.1828952, abs=1e-7)
    assert np.hypot(*noisy.velocity(points, t, THETA).T).max() <= noisy.bound(THETA)


def test_the_bound_of_a_double_gyre_and_of_a_grid(tmp_path: Path) -> None:
    """The double gyre's documented peak U√(1 + ((s_y/s_x)(1 + 2ε))²): U = 0.4, domain
    [0, 0] – [60, 20] (s_x = 30, s_y = 20), ε = 0.25: 0.4·√(1 + (2/3·1.5)²) = 0.4√2 =
    0.565685, times a = 1.5: 0.848528. A grid's is its largest |(u, v)| over every cell
    and time, NaN cells left out: (3, 4) at t = 10 s, 5 m/s, times a = 0.3: 1.5."""
    gyre = DoubleGyreConfig(amplitude=0.4, period=30.0, epsilon=0.25, domain=(0, 0, 60, 20))
    forecast = Forecast(ForecastConfig(kind="double-gyre", double_gyre=gyre, amplitude=1.5))
    assert forecast.bound(np.zeros(0)) == pytest.approx(1.5 * 0.4 * math.sqrt(2), rel=1e-14)
    u, v = np.zeros((2, 3, 4)), np.zeros((2, 3, 4))
    u[0, 1, 2], v[0, 1, 2] = 1.0, -2.0  # √5 at t = 0
    u[1, 2, 3], v[1, 2, 3] = -3.0, 4.0  # 5 at t = 10 s
    u[1, 0, 0] = v[1, 0, 0] = np.nan
    file = tmp_path / "forecast.npz"
    np.savez(file, x=np.arange(4.0), y=np.arange(3.0), t=np.array([0.0, 10.0]), u=u, v=v)
    grid = ForecastConfig(kind="grid", grid=GridConfig(file=str(file)), amplitude=0.3)
    assert Forecast(grid).bound(np.zeros(0)) == pytest.approx(1.5, rel=1e-15)


# --- the forecast's value ------------------------------------------------------------------


def test_the_forecast_at_two_points_by_hand() -> None:
    """a = 0.7, φ = −90°, τ = 6 s, σ = 0.08 with the three modes, at t = 4 s: F₀ is the
    vortex at t + τ = 10 s, centre (4, −6). At p₁ = (6.5, −6) (r = r_c along x):
    k = Γ/(2π)(1 − e^{−1})/r_c² = 0.193162, F₀ = (0.3, −0.4 + 2.5k) = (0.3, 0.082905);
    R(−90°)(v_x, v_y) = (v_y, −v_x), so a R F₀ = 0.7·(0.082905, −0.3) = (0.058033,
    −0.21). At p₂ = (4, −1) (r = 2r_c along y): k = Γ/(2π)(1 − e^{−4})/25 = 0.074995, F₀ =
    (0.3 − 5k, −0.4) = (−0.074976, −0.4), a R F₀ = 0.7·(−0.4, 0.074976) = (−0.28,
    0.052483). Each plus its error e(p) (:func:`modes`, written out)."""
    forecast = Forecast(
        config(amplitude=0.7, rotation_deg=-90.0, time_offset=6.0, error_speed=SIGMA,
               error_modes=3)
    )  # fmt: skip
    p = np.array([[6.5, -6.0], [4.0, -1.0]])
    base = np.array([[0.058033, -0.21], [-0.28, 0.052483]])
    got = forecast.velocity(p, 4.0, THETA)
    np.testing.assert_allclose(got - [modes(p[0]), modes(p[1])], base, rtol=0, atol=1e-6)
    want = [0.7 * rotate(vortex_velocity(q, 10.0, VORTEX), -90.0) + modes(q) for q in p]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    ("amplitude", "rotation", "offset", "sigma"),
    [(1.6, 30.0, -3.0, 0.0), (0.45, 150.0, 12.5, 0.2), (1.0, 0.0, 0.0, 0.2)],
)
def test_the_truth_forecast_is_the_scenarios_field_transformed(
    amplitude: float, rotation: float, offset: float, sigma: float
) -> None:
    """``kind = "truth"`` forecasts the scenario's own vortex: at five points and t = 7 s,
    F = a R(φ) V(p, t + τ) + e(p) with V the scenario's vortex written out, for amplitudes
    above and below 1, rotations of both halves, phases of both signs, with and without
    the error (σ = 0.2, the three modes)."""
    vortex = {"circulation": 12.0, "core_radius": 2.5, "centre": [1.0, -2.0], "drift": [0.3, -0.4]}
    scenario = load_scenario(
        "paper-square",
        **{"current.kind": "vortex", "current.vortex": vortex, "forecast.kind": "truth"},
        **{"forecast.amplitude": amplitude, "forecast.rotation_deg": rotation},
        **{"forecast.time_offset": offset, "forecast.error_speed": sigma},
        **{"forecast.error_modes": 3},
    )
    resolved = resolve_forecast(scenario)
    assert resolved is not None and resolved.vortex == VORTEX
    forecast = Forecast(resolved)
    theta = THETA if sigma else np.zeros(0)
    points = np.array([[0.0, 0.0], [3.0, -1.0], [-4.0, 2.5], [1.2, -2.1], [10.0, 10.0]])
    want = [
        amplitude * rotate(vortex_velocity(q, 7.0 + offset, VORTEX), rotation)
        + (modes(q, theta, sigma) if sigma else 0.0)
        for q in points
    ]
    np.testing.assert_allclose(forecast.velocity(points, 7.0, theta), want, rtol=0, atol=1e-14)


def test_the_error_length_scales_the_drawn_wavenumbers_only() -> None:
    """κ ~ N(0, I/ℓ²): from the same stream, ℓ = 20 m (the default) and ℓ = 5 m draw the
    same normal variates, so the wavenumbers at ℓ = 5 are exactly 4 times those at 20
    and β, a are equal; θ has 5K = 15 entries, β in [0, 2π)."""
    a = Forecast(config(error_speed=0.1, error_modes=3)).draw(np.random.default_rng(5))
    b = Forecast(config(error_speed=0.1, error_modes=3, error_length=5.0)).draw(
        np.random.default_rng(5)
    )
    assert a.shape == b.shape == (15,)
    np.testing.assert_allclose(b[:6], 4 * a[:6], rtol=1e-15, atol=0)
    np.testing.assert_array_equal(b[6:], a[6:])
    assert ((a[6:9] >= 0) & (a[6:9] < 2 * math.pi)).all()


# --- reach: pruning with a drift bound -----------------------------------------------------

D_SAFE, DT, U_MAX, DRIFT = 1.5, 0.5, 2.0, 0.25
SETTINGS = asymmetric_settings(
    horizon=3, n_others=6, dt=DT, d_safe=D_SAFE, u_min=0.5, u_max=U_MAX, omega_max=1.0
)
# the radii d_safe + mδt(u_max + 0.25) at m = 0..3: 1.5, 2.625, 3.75, 4.875 (+ SLACK)
RADII = [D_SAFE + m * DT * (U_MAX + DRIFT) + reach.SLACK for m in range(4)]
ETA0 = np.array([-0.5, 0.25, 0.3])
CURRENT = np.array([0.5, -0.25])  # centres p⁰ + mδtV̂_c: (−0.5, 0.25), (−0.25, 0.125), 0, …
CENTRES = np.array([[-0.5, 0.25], [-0.25, 0.125], [0.0, 0.0], [0.25, -0.125]])
FAR = np.array([60.0, 60.0])


def neighbours() -> FloatArray:
    """Six other vehicles (M + 1 = 4 points each), each far (FAR) but where stated:

    0. at m = 2 exactly on the radius 3.75 + SLACK (x = r, centre 0: exact): pruned;
    1. at m = 2 one ulp inside it: kept;
    2. at m = 0 on top of the vehicle (p⁰), far after: pruned (m = 0 is not a step);
    3. at m = 3 (the last step) 4.8 from its centre, inside 4.875: kept;
    4. at m = 1 2.6 from its centre: inside d_safe + δt(u_max + 0.25) = 2.625, outside
       the radius without the drift bound, 2.5: kept only with it;
    5. one point not finite: kept (no distance, no bound).
    """
    others = np.tile(FAR, (6, 4, 1)).astype(float)
    others[0, 2] = [RADII[2], 0.0]
    others[1, 2] = [below(RADII[2]), 0.0]
    others[2, 0] = ETA0[:2]
    others[3, 3] = CENTRES[3] + [0.0, 4.8]
    others[4, 1] = CENTRES[1] + [-2.6, 0.0]
    others[5, 2] = [np.nan, 0.0]
    return others


KEPT = [False, True, False, True, True, True]


def reach_params(others: FloatArray) -> ProblemParameters:
    return ProblemParameters(
        eta0=ETA0, eta_d=np.zeros((4, 3)), u_d=np.zeros(4), omega_d=np.zeros(3),
        current=CURRENT, others=others,
    )  # fmt: skip


def test_reach_radii_grow_by_the_drift_bound_per_step() -> None:
    """d_safe + mδt(max(|u_min|, |u_max|) + b) + SLACK: u_min = 0.5 does not enter (u_max
    = 2 is larger), b = 0.25: 1.5, 2.625, 3.75, 4.875 (+ 10⁻⁶); without b 1.5, 2.5, 3.5,
    4.5; the centres move by δtV̂_c = (0.25, −0.125) per step."""
    np.testing.assert_allclose(
        reach.reach_radii(SETTINGS, DRIFT), np.array([1.5, 2.625, 3.75, 4.875]) + 1e-6,
        rtol=0, atol=1e-15,
    )  # fmt: skip
    np.testing.assert_allclose(
        reach.reach_radii(SETTINGS), np.array([1.5, 2.5, 3.5, 4.5]) + 1e-6, rtol=0, atol=1e-15
    )
    np.testing.assert_array_equal(reach.drift_centres(ETA0, CURRENT, DT, 3), CENTRES)


def test_reach_keeps_exactly_the_vehicles_strictly_inside_at_some_step() -> None:
    """The six neighbours of :func:`neighbours` at b = 0.25: kept 1, 3, 4, 5; without the
    bound (radii 2.5, 3.5, 4.5 at m = 1, 2, 3) only vehicle 5 is: 1, 3 and 4 are within
    reach only by the drift. ``reachable_fleet`` gives vehicle 0 the same row, the
    others (for whom vehicle 0 is far) do not change it."""
    others = neighbours()
    params = reach_params(others)
    assert reach.reachable(params, SETTINGS, DRIFT).tolist() == KEPT
    assert reach.reachable(params, SETTINGS).tolist() == [False] * 5 + [True]
    positions = np.concatenate([np.tile(CENTRES, (1, 1, 1)), others])  # vehicle 0's own plan
    eta = np.vstack([ETA0, np.tile([30.0, -30.0, 0.0], (6, 1))])
    current = np.vstack([CURRENT, np.zeros((6, 2))])
    fleet = reach.reachable_fleet(eta, current, positions, SETTINGS, DRIFT)
    assert fleet.shape == (7, 6) and fleet[0].tolist() == KEPT


def test_prune_keeps_the_reachable_in_order_and_pads_with_the_sentinel() -> None:
    """Four reachable at b = 0.25: five slots hold vehicles 1, 3, 4, 5 in their order and
    one sentinel, the centres moved by 2·(4.875 + 10⁻⁶) + 1000 = 1009.750002 m along x;
    four slots hold them with no sentinel; three are too few (None: the full problem)."""
    others = neighbours()
    params = reach_params(others)
    pruned = reach.prune(params, SETTINGS, 5, drift_bound=DRIFT)
    assert pruned is not None and pruned.others.shape == (5, 4, 2)
    np.testing.assert_array_equal(pruned.others[:4], others[[1, 3, 4, 5]])
    ghost = CENTRES + np.array([2 * (4.875 + 1e-6) + 1e3, 0.0])
    np.testing.assert_allclose(pruned.others[4], ghost, rtol=0, atol=1e-12)
    exact = reach.prune(params, SETTINGS, 4, drift_bound=DRIFT)
    assert exact is not None
    np.testing.assert_array_equal(exact.others, others[[1, 3, 4, 5]])
    assert reach.prune(params, SETTINGS, 3, drift_bound=DRIFT) is None
    # the row of reachable_fleet given as ``keep`` is used as given
    keep = np.array([True, False, False, False, False, False])
    given = reach.prune(params, SETTINGS, 1, keep=keep, drift_bound=DRIFT)
    assert given is not None
    np.testing.assert_array_equal(given.others, others[[0]])


def test_reach_with_a_forecasts_bound() -> None:
    """The drift bound is the issued forecast's: a = 0.5, σ = 0.05, the three modes:
    0.5·0.9875280 + 0.05·√(2/3)·2.8 = 0.4937640 + 0.1143095 = 0.6080735 m/s. At M = 3
    the radius at m = 1 is then 1.5 + 0.5·2.6080735 = 2.8040368 (+ SLACK): a vehicle 2.8
    from the centre is kept, one at 2.81 pruned, and both without the forecast."""
    forecast = Forecast(config(amplitude=0.5, error_speed=0.05, error_modes=3))
    bound = forecast.bound(THETA)
    assert bound == pytest.approx(0.6080735, abs=1e-7)
    assert reach.reach_radii(SETTINGS, bound)[1] == pytest.approx(2.8040368 + 1e-6, abs=1e-7)
    others = np.tile(FAR, (2, 4, 1)).astype(float)
    others[0, 1] = CENTRES[1] + [0.0, 2.8]
    others[1, 1] = CENTRES[1] + [0.0, -2.81]
    params = reach_params(others)
    assert reach.reachable(params, SETTINGS, bound).tolist() == [True, False]
    assert reach.reachable(params, SETTINGS).tolist() == [False, False]


def test_the_double_gyres_bound_holds_on_its_domain_only() -> None:
    """The bound's scope. U = 0.4, domain [0, 0] – [60, 20], ε = 0.25: 0.4√2 = 0.565685 on
    the domain, where |∂f/∂x̂| = |2a x̂ + b| ≤ 1 + 2ε (a 41 × 41 grid over it at four
    times never exceeds it). The formula continues outside the domain, where ∂f/∂x̂ grows
    with x̂: at t = 7.5 s (sin ωt = 1: a = 0.25, b = 0.5), x̂ = √37 − 1 = 5.0828 (f = 9,
    cos πf = −1) and ŷ = 1/2 (u = 0), |v| = 0.4·(2/3)·(0.5·5.0828 + 0.5) = 0.811035 m/s,
    above the bound: it is a bound on the domain, not everywhere."""
    gyre = DoubleGyreConfig(amplitude=0.4, period=30.0, epsilon=0.25, domain=(0, 0, 60, 20))
    forecast = Forecast(ForecastConfig(kind="double-gyre", double_gyre=gyre))
    bound = forecast.bound(np.zeros(0))
    inside = np.stack(np.meshgrid(np.linspace(0, 60, 41), np.linspace(0, 20, 41)), -1)
    for t in (0.0, 7.5, 15.0, 22.5):
        speeds = np.hypot(*forecast.velocity(inside.reshape(-1, 2), t, np.zeros(0)).T)
        assert speeds.max() <= bound
    x_hat = math.sqrt(37.0) - 1.0
    outside = forecast.velocity(np.array([[30.0 * x_hat, 10.0]]), 7.5, np.zeros(0))[0]
    np.testing.assert_allclose(outside, [0.0, -0.4 * 2 / 3 * (0.5 * x_hat + 0.5)], atol=1e-12)
    assert np.hypot(*outside) == pytest.approx(0.811035, abs=1e-6) and np.hypot(*outside) > bound
