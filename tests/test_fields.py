"""Current fields V_c(x, y, t) (``current.kind``): the seam, the analytic fields, grids.

That the default Gauss–Markov field behind the seam reproduces the recorded golden runs
bit for bit is checked in ``tests/test_golden.py``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io
from scipy.integrate import solve_ivp

from rhc_toolbox import ScenarioError, cli, load_scenario
from rhc_toolbox.config.scenario import (
    CurrentBand,
    DoubleGyreConfig,
    GridConfig,
    Scenario,
    VortexConfig,
)
from rhc_toolbox.control.desired_motion import motion_bounds
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.errors import FieldExtentError
from rhc_toolbox.estimation.estimators import EstimatorSetup
from rhc_toolbox.scenarios import scenario_from_dict
from rhc_toolbox.sim.loop import simulate
from rhc_toolbox.solvers import SolveResult, SolveStatus
from rhc_toolbox.stability.gains import sampling_bands
from rhc_toolbox.world import model
from rhc_toolbox.world.checks import current_peak_speed
from rhc_toolbox.world.currents import CurrentField, GaussMarkovCurrent, GaussMarkovField
from rhc_toolbox.world.fields import DoubleGyreField, GridField, VortexField, make_field
from tests.helpers import assert_one_line_error, run_cli

# --- helpers ---------------------------------------------------------------------------

GYRE = {"amplitude": 0.15, "period": 20.0, "epsilon": 0.25, "domain": [-20.0, -15.0, 40.0, 35.0]}
VORTEX = {"circulation": 6.0, "core_radius": 3.0, "centre": [10.0, 10.0], "drift": [0.1, -0.05]}
SHORT = {"duration": 2.0, "solver.particles": 10, "solver.generations": 4}


def kind_scenario(kind: str, table: dict[str, Any], **overrides: Any) -> Scenario:
    """The paper scenario with ``current.kind = kind`` and its sub-table."""
    key = kind.replace("-", "_")
    return load_scenario(
        "paper-square", **{"current.kind": kind, f"current.{key}": table}, **overrides
    )


def ready(field: CurrentField, n: int = 1) -> CurrentField:
    field.reset(n, np.random.default_rng(0))
    return field


def gyre_field(**changes: Any) -> DoubleGyreField:
    config = DoubleGyreConfig(**{**GYRE, "domain": tuple(GYRE["domain"]), **changes})
    field = DoubleGyreField(config)
    ready(field)
    return field


def sample(field: CurrentField, x: np.ndarray, y: np.ndarray, t: float) -> np.ndarray:
    """V_c at the points (x, y) (any equal shapes) → shape (*x.shape, 2)."""
    points = np.column_stack([np.ravel(x), np.ravel(y)])
    return field.velocity(points, t).reshape(*np.shape(x), 2)


def gyre_grid(tmp_path: Path, nx: int, ny: int, times: np.ndarray, **changes: Any) -> Path:
    """The double gyre sampled on a grid over its domain, saved as .npz."""
    field = gyre_field(**changes)
    x0, y0, x1, y1 = GYRE["domain"]
    x, y = np.linspace(x0, x1, nx), np.linspace(y0, y1, ny)
    X, Y = np.meshgrid(x, y)  # (y, x)
    uv = np.stack([sample(field, X, Y, float(t)) for t in times])  # (t, y, x, 2)
    path = tmp_path / "gyre.npz"
    np.savez(path, x=x, y=y, t=times, u=uv[..., 0], v=uv[..., 1])
    return path


# --- gauss-markov -------------------------------------------------------------------


def test_gauss_markov_field_is_the_process_and_ignores_position(paper: Scenario) -> None:
    field = make_field(paper.current)
    assert isinstance(field, GaussMarkovField) and isinstance(field, CurrentField)
    field.reset(4, np.random.default_rng(7))
    process = GaussMarkovCurrent(paper.current, 4, np.random.default_rng(7))
    far = np.array([[1e3, -1e3]] * 4)
    assert np.array_equal(field.velocity(far, 123.0), process.velocity())
    assert np.array_equal(field.parameters(), process.velocity())
    field.advance()
    process.step()
    assert np.array_equal(field.velocity(np.zeros((4, 2)), 0.0), process.velocity())


# --- double gyre ----------------------------------------------------------------------


def test_double_gyre_is_divergence_free_in_metres_and_periodic() -> None:
    field = gyre_field()
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-20, 40, 200), rng.uniform(-15, 35, 200)
    h = 1e-4
    for t in (0.0, 3.7, 11.0):
        du = sample(field, x + h, y, t)[:, 0] - sample(field, x - h, y, t)[:, 0]
        dv = sample(field, x, y + h, t)[:, 1] - sample(field, x, y - h, t)[:, 1]
        divergence = (du + dv) / (2 * h)
        scale = np.abs(du / (2 * h)).max()
        assert scale > 1e-3  # the terms themselves are not zero
        assert np.abs(divergence).max() < 1e-7 * max(scale, 1.0)
        period = GYRE["period"]
        np.testing.assert_allclose(
            sample(field, x, y, t + period), sample(field, x, y, t), atol=1e-12
        )
        np.testing.assert_allclose(
            sample(field, x, y, t + 3 * period), sample(field, x, y, t), atol=1e-12
        )
    # half a period later the gyre has moved: it does vary in time
    assert np.abs(sample(field, x, y, 5.0) - sample(field, x, y, 15.0)).max() > 0.05


def test_double_gyre_amplitude_is_the_peak_x_speed() -> None:
    field = gyre_field(epsilon=0.0)
    x0, y0, x1, y1 = GYRE["domain"]
    X, Y = np.meshgrid(np.linspace(x0, x1, 121), np.linspace(y0, y1, 61))
    uv = sample(field, X, Y, 0.0)
    assert np.abs(uv[..., 0]).max() == pytest.approx(GYRE["amplitude"], rel=1e-9)
    # the walls y = y0, y1 and x = x0, x1 (x̂ = 0, 2) are streamlines
    np.testing.assert_allclose(uv[[0, -1], :, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(uv[:, [0, -1], 0], 0.0, atol=1e-12)
    assert np.hypot(uv[..., 0], uv[..., 1]).max() <= field.config.peak_speed


# --- vortex ---------------------------------------------------------------------------


def test_vortex_speed_profile_centre_and_drift() -> None:
    config = VortexConfig(6.0, 3.0, (10.0, 10.0), (0.1, -0.05))
    field = VortexField(config)
    t = 4.0
    cx, cy = 10.0 + 0.1 * t, 10.0 - 0.05 * t
    r = np.linspace(0.01, 4.0, 4001) * config.core_radius
    for angle in (0.0, 2.0):
        x, y = cx + r * np.cos(angle), cy + r * np.sin(angle)
        swirl = sample(field, x, y, t) - np.array(config.drift)
        speed = np.hypot(swirl[:, 0], swirl[:, 1])
        k = int(np.argmax(speed))
        assert r[k] / config.core_radius == pytest.approx(1.1209, abs=1e-3)
        Gamma, rc = config.circulation, config.core_radius
        assert speed[k] == pytest.approx(0.6382 * Gamma / (2 * np.pi * rc), rel=1e-4)
        # counter-clockwise: the swirl is perpendicular to the radius, to its left
        radial = np.column_stack([np.cos(angle) * np.ones_like(r), np.sin(angle) * np.ones_like(r)])
        np.testing.assert_allclose((swirl * radial).sum(axis=1), 0.0, atol=1e-12)
        assert (radial[:, 0] * swirl[:, 1] - radial[:, 1] * swirl[:, 0] > 0).all()
        # far away: a point vortex Γ/(2π r)
        far = sample(field, np.array([cx + 50.0]), np.array([cy]), t)[0] - config.drift
        assert np.hypot(*far) == pytest.approx(Gamma / (2 * np.pi * 50.0), rel=1e-12)
    centre = sample(field, np.array([cx]), np.array([cy]), t)[0]
    assert np.isfinite(centre).all()
    np.testing.assert_allclose(centre, config.drift, atol=1e-15)
    assert config.peak_speed == pytest.approx(np.hypot(0.1, 0.05) + speed.max(), rel=1e-6)


# --- grid -----------------------------------------------------------------------------


def test_grid_reproduces_an_analytic_field_at_and_between_the_nodes(tmp_path: Path) -> None:
    times = np.array([0.0, 5.0, 10.0])
    path = gyre_grid(tmp_path, 31, 21, times)
    grid = GridField(GridConfig(str(path)))
    gyre = gyre_field()
    x0, y0, x1, y1 = GYRE["domain"]
    data = grid.data
    X, Y = np.meshgrid(data.x, data.y)
    for t in times:  # exactly the sampled values at the nodes
        np.testing.assert_allclose(sample(grid, X, Y, t), sample(gyre, X, Y, t), rtol=0, atol=1e-15)
    # between the nodes of a steady gyre (ε = 0): the bilinear error bound
    steady = gyre_grid(tmp_path, 31, 21, np.array([0.0]), epsilon=0.0)
    grid = GridField(GridConfig(str(steady)))
    gyre = gyre_field(epsilon=0.0)
    U, sx, sy = GYRE["amplitude"], (x1 - x0) / 2, y1 - y0
    hx, hy = (x1 - x0) / 30, (y1 - y0) / 20
    # u = −U sin(πx̂) cos(πŷ), v = U (s_y/s_x) cos(πx̂) sin(πŷ); |∂²/∂x²| ≤ amplitude·π²/s_x²
    bound_u = hx**2 / 8 * U * np.pi**2 / sx**2 + hy**2 / 8 * U * np.pi**2 / sy**2
    bound_v = (sy / sx) * bound_u
    rng = np.random.default_rng(3)
    x, y = rng.uniform(x0, x1, 5000), rng.uniform(y0, y1, 5000)
    error = np.abs(sample(grid, x, y, 7.0) - sample(gyre, x, y, 7.0))
    assert error[:, 0].max() <= bound_u and error[:, 1].max() <= bound_v
    assert error[:, 0].max() > 0.2 * bound_u  # the bound is not vacuous: it is nearly met
    # linear in time between slices: a quarter of the way from t = 0 to t = 5
    grid = GridField(GridConfig(str(path)))
    x, y = x[:50], y[:50]
    quarter = 0.75 * sample(grid, x, y, 0.0) + 0.25 * sample(grid, x, y, 5.0)
    np.testing.assert_allclose(sample(grid, x, y, 1.25), quarter, rtol=0, atol=1e-15)


def test_grid_from_netcdf_equals_the_npz(tmp_path: Path) -> None:
    npz = gyre_grid(tmp_path, 13, 9, np.array([0.0, 10.0]))
    nc = tmp_path / "gyre.nc"
    write_netcdf(nc, **dict(np.load(npz)))
    a, b = GridField(GridConfig(str(npz))), GridField(GridConfig(str(nc)))
    rng = np.random.default_rng(4)
    x, y = rng.uniform(-20, 40, 100), rng.uniform(-15, 35, 100)
    np.testing.assert_array_equal(sample(a, x, y, 3.0), sample(b, x, y, 3.0))


def write_netcdf(path: Path, dims: tuple[str, str, str] = ("t", "y", "x"), **arrays: Any) -> None:
    """A netCDF3 file through scipy (no netCDF4 package needed to read it back); an
    array given as None is left out (its dimension stays)."""
    sizes = dict(zip(dims, np.shape(arrays["u"]), strict=True))
    with scipy.io.netcdf_file(path, "w") as f:
        for name in ("x", "y", "t"):
            f.createDimension(name, sizes[name])
            if arrays.get(name) is not None:
                f.createVariable(name, "d", (name,))[:] = arrays[name]
        for name in ("u", "v"):
            if arrays.get(name) is not None:
                f.createVariable(name, "d", dims)[:] = arrays[name]


def test_grid_edge_policies(tmp_path: Path) -> None:
    path = gyre_grid(tmp_path, 13, 9, np.array([0.0, 10.0]))
    error = GridField(GridConfig(str(path)))
    clamp = GridField(GridConfig(str(path), edge="clamp"))
    inside = np.array([[0.0, 0.0], [39.0, 30.0]])
    outside = np.array([[0.0, 0.0], [45.0, 30.0]])
    for field in (error, clamp):
        ready(field, 2)
    np.testing.assert_array_equal(error.velocity(inside, 5.0), clamp.velocity(inside, 5.0))
    with pytest.raises(FieldExtentError) as info:
        error.velocity(outside, 5.0)
    message = str(info.value)
    assert message.startswith("current.grid: vehicle 2 at (x, y) = (45, 30) m, t = 5 s")
    assert "x ∈ [-20, 40] m, y ∈ [-15, 35] m, t ∈ [0, 10] s" in message
    assert "\n" not in message
    with pytest.raises(FieldExtentError, match=r"vehicle 1 .* t = 12 s"):
        error.velocity(inside, 12.0)
    # clamp holds the edge values, in space and in time
    edge = np.array([[0.0, 0.0], [40.0, 30.0]])
    np.testing.assert_array_equal(clamp.velocity(outside, 5.0), clamp.velocity(edge, 5.0))
    np.testing.assert_array_equal(clamp.velocity(inside, 99.0), clamp.velocity(inside, 10.0))
    # NaN (say land) where a vehicle is: an error under either policy
    data = dict(np.load(path))
    data["u"][:, -1, -1] = np.nan
    np.savez(tmp_path / "land.npz", **data)
    land = ready(GridField(GridConfig(str(tmp_path / "land.npz"), edge="clamp")), 2)
    with pytest.raises(FieldExtentError, match=r"vehicle 2 at \(x, y\) = \(45, 40\) m.*NaN"):
        land.velocity(np.array([[0.0, 0.0], [45.0, 40.0]]), 5.0)


# --- the plant samples the field inside every RK4 stage ------------------------------


@dataclasses.dataclass
class Constant:
    """A backend that always plans the same inputs."""

    problem: RHCProblem
    u: float = 1.0
    omega: float = 0.2
    name: str = "constant"

    def solve(self, params: ProblemParameters, warm_start: Any = None, rng: Any = None) -> Any:
        M = self.problem.horizon
        return SolveResult(
            inputs=np.column_stack([np.full(M, self.u), np.full(M, self.omega)]),
            cost=0.0,
            status=SolveStatus.SUCCESS,
            iterations=0,
            evaluations=0,
            wall_time_s=0.0,
        )


def one_vehicle(**overrides: Any) -> Scenario:
    return load_scenario(
        "paper-square",
        **{
            "vehicles.initial": [[6.0, 10.0, 0.3]],
            "formation.patterns": {"P1": [[0.0, 0.0]], "P2": [[0.0, 0.0]], "P3": [[0.0, 0.0]]},
            "formation.graph": {"mu": [1], "neighbors": [[]]},
        },
        **overrides,
    )


def test_plant_samples_the_field_in_every_rk4_stage() -> None:
    vortex = {"circulation": 8.0, "core_radius": 2.0, "centre": [8.0, 10.0], "drift": [0.05, 0.0]}
    scenario = one_vehicle(
        duration=6.0, **{"current.kind": "vortex", "current.vortex": vortex, "controller.dt": 0.5}
    )
    result = simulate(scenario, solver=Constant, seed=0)
    u, omega = 1.0, 0.2
    field = make_field(scenario.current)
    ready(field)

    def rhs(t: float, eta: np.ndarray) -> np.ndarray:
        current = field.velocity(eta[None, :2], t)[0]
        return np.array([u * np.cos(eta[2]) + current[0], u * np.sin(eta[2]) + current[1], omega])

    time = result.time
    reference = solve_ivp(
        rhs, (0.0, time[-1]), result.states[0, 0], t_eval=time, rtol=1e-11, atol=1e-12
    ).y.T
    # the same RK4, with the current sampled at the start of each step only
    start_only = [result.states[0, 0]]
    step = model.plant_step_function(scenario.controller.dt, 1)
    for t in time[:-1]:
        eta = start_only[-1]
        current = field.velocity(eta[None, :2], float(t))[0]
        start_only.append(np.asarray(step(eta, [u, omega], current)).ravel())
    start_only_error = np.abs(np.array(start_only) - reference)[:, :2].max()
    stage_error = np.abs(result.states[:, 0] - reference)[:, :2].max()
    assert np.abs(result.inputs - [u, omega]).max() == 0.0
    assert stage_error < 1e-3 < start_only_error
    assert stage_error < start_only_error / 50
    # what the loop records as the true current is the field at the true pose and time
    expected = np.array(
        [field.velocity(s[:, :2], float(t)) for s, t in zip(result.states, time, strict=True)]
    )
    np.testing.assert_allclose(result.current_true, expected, rtol=0, atol=1e-15)


# --- scenarios: every kind runs, and bad input is one line at load time ---------------


def grid_file(tmp_path: Path, name: str = "grid.npz", **changes: Any) -> Path:
    """A steady-ish grid over [-30, 50]² m, t ∈ [0, 200] s, saved as .npz (or changed)."""
    x, y, t = np.linspace(-30, 50, 17), np.linspace(-30, 50, 21), np.array([0.0, 200.0])
    X, Y = np.meshgrid(x, y)
    u = np.stack([0.2 * np.sin(Y / 10), 0.2 * np.sin(Y / 10) + 0.05])
    v = np.stack([0.1 * np.cos(X / 10)] * 2)
    arrays = {"x": x, "y": y, "t": t, "u": u, "v": v, **changes}
    path = tmp_path / name
    if name.endswith(".nc"):
        write_netcdf(path, **arrays)
    else:
        np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


@pytest.mark.parametrize("kind", ["gauss-markov", "double-gyre", "vortex", "grid"])
def test_a_short_closed_loop_runs_under_every_kind(kind: str, tmp_path: Path) -> None:
    tables = {"double-gyre": GYRE, "vortex": VORTEX, "grid": {"file": "grid.npz"}}
    if kind == "gauss-markov":
        scenario = load_scenario("paper-square", **SHORT)
    else:
        grid_file(tmp_path)
        path = tmp_path / "s.toml"
        path.write_text(scenario_text(kind, tables[kind]))
        scenario = load_scenario(path, **SHORT)
    assert scenario.current.kind == kind
    result = simulate(scenario, solver="pso", seed=2)
    assert np.isfinite(result.states).all() and result.states.shape == (11, 4, 2 + 1)
    # the recorded truth is the field at the true positions (per vehicle, varying)
    if kind != "gauss-markov":
        field = make_field(scenario.current)
        ready(field, 4)
        np.testing.assert_allclose(
            result.current_true[-1], field.velocity(result.states[-1, :, :2], 2.0), atol=1e-15
        )
        assert np.ptp(result.current_true[-1], axis=0).max() > 1e-3


def scenario_text(kind: str, table: dict[str, Any]) -> str:
    """The paper scenario's TOML with ``current.kind`` and the kind's sub-table."""
    text = (Path(__file__).parents[1] / "scenarios" / "paper_square.toml").read_text()
    text = text.replace("[current]\n", f'[current]\nkind = "{kind}"\n', 1)
    lines = [f"\n[current.{kind.replace('-', '_')}]"]
    for key, value in table.items():
        lines.append(f"{key} = {value!r}".replace("'", '"'))
    return text + "\n".join(lines) + "\n"


def test_a_relative_grid_file_is_found_beside_the_scenario(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "data").mkdir()
    grid_file(tmp_path / "data")
    path = tmp_path / "s.toml"
    path.write_text(scenario_text("grid", {"file": "data/grid.npz", "edge": "clamp"}))
    monkeypatch.chdir(tmp_path.parent)
    scenario = load_scenario(path)
    assert scenario.current.grid is not None
    assert scenario.current.grid.file == str(tmp_path / "data" / "grid.npz")
    assert scenario_from_dict(scenario.to_dict()) == scenario  # absolute: reloads anywhere


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"amplitude": 0.0}, "current.double_gyre.amplitude", "must be > 0 m/s"),
        ({"period": -1.0}, "current.double_gyre.period", "must be > 0 s"),
        ({"epsilon": 0.5}, "current.double_gyre.epsilon", "must be in [0, 0.5)"),
        ({"domain": [0.0, 0.0, -1.0, 5.0]}, "current.double_gyre.domain", "needs x1 > x0"),
        ({"domain": [0.0, 5.0, 10.0, 5.0]}, "current.double_gyre.domain", "needs y1 > y0"),
        ({"amplitude": 0.8}, "current.double_gyre.amplitude", "below vehicles.u_max = 2"),
        ({"speed": 1.0}, "current.double_gyre.speed", "unknown key; allowed keys here: amp"),
    ],
)
def test_bad_double_gyre_keys_name_the_field(
    change: dict[str, Any], field: str, words: str
) -> None:
    with pytest.raises(ScenarioError) as info:
        kind_scenario("double-gyre", {**GYRE, **change})
    assert info.value.field == field and words in info.value.message


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"circulation": -1.0}, "current.vortex.circulation", "must be > 0"),
        ({"core_radius": 0.0}, "current.vortex.core_radius", "must be > 0 m"),
        ({"circulation": 60.0}, "current.vortex.circulation", "below vehicles.u_max"),
        ({"drift": [2.0, 0.0]}, "current.vortex.circulation", "0.6382"),
        ({"centre": [1.0]}, "current.vortex.centre", "exactly 2 entries"),
    ],
)
def test_bad_vortex_keys_name_the_field(change: dict[str, Any], field: str, words: str) -> None:
    with pytest.raises(ScenarioError) as info:
        kind_scenario("vortex", {**VORTEX, **change})
    assert info.value.field == field and words in info.value.message


def test_kind_and_sub_tables_must_agree() -> None:
    with pytest.raises(ScenarioError, match=r"current\.kind: must be one of gauss-markov"):
        load_scenario("paper-square", **{"current.kind": "gyre"})
    with pytest.raises(ScenarioError, match=r"current\.vortex: required with kind = 'vortex'"):
        load_scenario("paper-square", **{"current.kind": "vortex"})
    with pytest.raises(ScenarioError, match=r"current\.vortex: only allowed with kind = 'vortex'"):
        load_scenario("paper-square", **{"current.vortex": VORTEX})
    with pytest.raises(
        ScenarioError, match=r"current\.grid\.edge: must be one of 'error', 'clamp'"
    ):
        kind_scenario("grid", {"file": "x.npz", "edge": "wrap"})


def test_estimators_are_given_the_band_only() -> None:
    scenario = kind_scenario("vortex", VORTEX)
    setup = EstimatorSetup(0, 0.2, scenario.current, scenario.measurement)
    assert type(setup.current) is CurrentBand
    assert not hasattr(setup.current, "vortex")


ZEROS_TXY = np.zeros((2, 17, 21))
NAN_U = np.full((2, 21, 17), 0.1)
NAN_U[1, 10, 8] = np.nan


@pytest.mark.parametrize(
    ("name", "changes", "words"),
    [
        ("none.npz", None, "no such file"),
        ("grid.npz", {"v": None}, "has no array 'v'"),
        ("grid.npz", {"u": np.zeros((2, 17, 21))}, "'u' has shape (2, 17, 21); must be (t, y, x)"),
        ("grid.npz", {"x": np.linspace(-30, 50, 17)[::-1]}, "'x' must be strictly increasing"),
        ("grid.npz", {"y": np.linspace(-30, 50, 21)[None]}, "'y' must be 1-D"),
        ("grid.npz", {"u": NAN_U}, "u is not finite (NaN) at x = 10 m, y = 10 m, t = 200 s"),
        ("grid.npz", {"x": np.linspace(-30, 20, 17)}, "the grid covers x ∈ [-30, 20] m"),
        ("grid.npz", {"t": np.array([0.0, 100.0])}, "must cover the run [0, 160] s"),
        ("grid.npz", {"u": np.full((2, 21, 17), 2.5)}, "peak speed in the used region, 2.5"),
        ("grid.nc", {"v": None}, "has no variable 'v'"),
        ("grid.nc", {"t": None}, "has no variable 't'"),
        ("grid.nc", {"dims": ("t", "x", "y"), "u": ZEROS_TXY, "v": ZEROS_TXY}, "dimensions"),
        ("grid.nc", {"x": np.r_[np.linspace(-30, 40, 16), 40.0]}, "'x' must be strictly"),
        ("bad.nc", "junk", "is not a readable netCDF file"),
        ("grid.txt", "junk", "must be a netCDF (.nc) or numpy (.npz) file"),
    ],
)
def test_a_bad_grid_file_is_one_line_and_exit_2(
    name: str, changes: Any, words: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if isinstance(changes, dict):
        dims = changes.pop("dims", None)
        if dims is not None:
            write_netcdf(tmp_path / name, dims, **{**arrays_of(grid_file(tmp_path)), **changes})
        else:
            grid_file(tmp_path, name, **changes)
    elif changes == "junk":
        (tmp_path / name).write_bytes(b"not a grid\n")
    path = tmp_path / "s.toml"
    path.write_text(scenario_text("grid", {"file": name}))
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rhc-toolbox: error: current.grid"), lines
    assert words in lines[0]
    assert not (tmp_path / "out").exists()


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def test_the_console_script_reports_a_bad_grid_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(scenario_text("grid", {"file": "missing.nc"}))
    line = assert_one_line_error(run_cli("run", str(path), "--out", str(tmp_path / "o")))
    assert f"current.grid.file: no such file: {tmp_path / 'missing.nc'}" in line


def test_a_vehicle_leaving_the_grid_stops_the_run_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # One vehicle at the corner (-4, -6) of the used region (no offsets, no margin), the
    # grid exactly that region, a current of 0.4 m/s towards -x: out in the first step.
    x, y, t = np.linspace(-4, 20, 7), np.linspace(-6, 20, 5), np.array([0.0, 10.0])
    u, v = np.full((2, 5, 7), -0.4), np.zeros((2, 5, 7))
    np.savez(tmp_path / "edge.npz", x=x, y=y, t=t, u=u, v=v)
    path = tmp_path / "s.toml"
    path.write_text(scenario_text("grid", {"file": "edge.npz", "margin": 0.0}))
    sets = {
        "duration": "2.0",
        "vehicles.initial": "[[-4.0, -6.0, 1.5707963267948966]]",
        "formation.patterns": "{P1 = [[0.0, 0.0]], P2 = [[0.0, 0.0]], P3 = [[0.0, 0.0]]}",
        "formation.graph": "{mu = [1], neighbors = [[]]}",
        "solver.particles": "6",
        "solver.generations": "2",
    }
    args = ["run", str(path), "--solver", "pso", "--out", str(tmp_path / "out"), "--quiet"]
    for key, value in sets.items():
        args += ["--set", f"{key}={value}"]
    assert cli.main(args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("rhc-toolbox: error: current.grid: vehicle 1 at (x, y) = (-4.0")
    assert "t = 0.2 s is outside the grid's extent x ∈ [-4, 20] m" in lines[0]
    assert not (tmp_path / "out").exists()
    # with edge = "clamp" the same run completes
    clamp = [*args, "--set", "current.grid.edge=clamp"]
    assert cli.main(clamp) == 0


def test_stability_bounds_use_the_field_peak_speed() -> None:
    scenario = kind_scenario("vortex", VORTEX)
    assert scenario.current.vortex is not None
    bounds = motion_bounds(scenario)
    assert bounds.top_current == scenario.current.vortex.peak_speed
    bands = sampling_bands(scenario, bounds)
    assert bands.current_direction == (-np.pi, np.pi)
    assert bands.current_speed == (0.0, scenario.current.vortex.peak_speed)


def test_the_guides_examples_load(tmp_path: Path) -> None:
    readme = (Path(__file__).parents[1] / "docs" / "guide.md").read_text()
    section = readme.split("## Current fields", 1)[1].split("\n## ", 1)[0]
    blocks = [b.split("```", 1)[0] for b in section.split("```toml\n")[1:]]
    assert len(blocks) == 3
    grid = grid_file(tmp_path, "currents.nc")
    assert grid.exists()
    paper = (Path(__file__).parents[1] / "scenarios" / "paper_square.toml").read_text()
    kinds = []
    for block in blocks:
        kind_line, rest = block.split("\n", 2)[1:]
        kinds.append(kind_line.split('"')[1])
        path = tmp_path / "readme.toml"
        path.write_text(paper.replace("[current]\n", f"[current]\n{kind_line}\n", 1) + rest)
        scenario = load_scenario(path)
        assert scenario.current.kind == kinds[-1]
        assert current_peak_speed(scenario) < 0.45
    assert kinds == ["double-gyre", "vortex", "grid"]


def test_the_summary_names_the_kind() -> None:
    result = simulate(kind_scenario("vortex", VORTEX, **SHORT), solver="pso", seed=0)
    assert result.summary()["current_kind"] == "vortex"
