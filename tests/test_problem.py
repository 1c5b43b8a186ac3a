"""The symbolic RHC problem: hand-computed cost, closed-form rollout, batching, residuals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rhc_toolbox.config.scenario import ControllerConfig, Scenario, VehiclesConfig
from rhc_toolbox.control.problem import ProblemParameters, ProblemSettings, RHCProblem
from rhc_toolbox.world import model
from tests.helpers import straight_params


def tiny(n_others: int = 0, d_safe: float = 1.4) -> RHCProblem:
    return RHCProblem(
        ProblemSettings(
            horizon=1,
            dt=0.5,
            gamma=2.0,
            Q=(0.2, 0.2, 0.02),
            R=(0.04, 0.04),
            collision_penalty=50.0,
            d_safe=d_safe,
            u_min=0.0,
            u_max=2.0,
            omega_max=1.0,
            K_x=0.2,
            K_psi=0.2,
            n_others=n_others,
        )
    )


def tiny_params(others: np.ndarray) -> ProblemParameters:
    return ProblemParameters(
        eta0=np.zeros(3),
        eta_d=np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
        u_d=np.array([0.5, 0.5]),
        omega_d=np.zeros(1),
        current=np.zeros(2),
        others=others,
    )


def test_settings_are_the_scenario_tables_fields(paper: Scenario) -> None:
    """Every setting but n_others and forecast is one field of [controller] or
    [vehicles], of the same type, copied by from_scenario; settings compare and hash by
    value; the paper scenario has no forecast."""
    settings = ProblemSettings.from_scenario(paper)
    assert settings.forecast is None
    tables = {ControllerConfig: paper.controller, VehiclesConfig: paper.vehicles}
    for f in dataclasses.fields(ProblemSettings):
        if f.name in ("n_others", "forecast"):
            continue
        sources = [(t, g) for t in tables for g in dataclasses.fields(t) if g.name == f.name]
        assert len(sources) == 1, f.name
        table, source = sources[0]
        assert source.type == f.type, f.name
        assert getattr(settings, f.name) == getattr(tables[table], f.name)
    assert settings.n_others == paper.vehicles.count - 1
    again = ProblemSettings.from_scenario(paper)
    assert again == settings and hash(again) == hash(settings)
    pruned = dataclasses.replace(settings, n_others=1)
    assert pruned != settings and dataclasses.replace(pruned, n_others=3) == settings


def test_cost_of_hand_computable_case() -> None:
    # M = 1, δt = 0.5, z = [u0 = 1, ω0 = 0]: η¹ = [0.5, 0, 0]
    # η_e⁰ = [1, 0, 0], η_e¹ = [0.5, 0, 0], u_e⁰ = 1 − 0.5·cos 0 + 0 = 0.5, ω_e⁰ = 0
    # J = (2/2)·0.25 + 0.5·(0.2·1² + 0.04·0.5²) = 0.25 + 0.105 = 0.355
    problem = tiny()
    p = problem.pack(tiny_params(np.zeros((0, 2, 2))))
    z = np.array([1.0, 0.0])
    assert problem.evaluate_cost(z, p) == pytest.approx(0.355, abs=1e-12)
    assert float(problem.tracking_cost(z, p)) == pytest.approx(0.355, abs=1e-12)
    np.testing.assert_allclose(problem.trajectory(z, p), [[0, 0, 0], [0.5, 0, 0]])


def test_collision_penalty_adds_dt_times_P_per_close_step() -> None:
    problem = tiny(n_others=2)  # M = 1: step 1 is the last step M, η¹ = [0.5, 0, 0]
    z = np.array([1.0, 0.0])
    # both others within d_safe of η¹ at step M: one indicator for the step, + δt·P = 25
    close = np.array([[[9.0, 9.0], [0.5, 0.3]], [[9.0, 9.0], [0.0, 1.0]]])
    p = problem.pack(tiny_params(close))
    assert problem.evaluate_cost(z, p) == pytest.approx(0.355 + 25.0, abs=1e-12)
    np.testing.assert_array_equal(np.asarray(problem.collision_indicator(z, p)).ravel(), [1.0])
    J, n = (float(v) for v in problem.cost_and_count(z, p))
    assert (J, n) == (problem.evaluate_cost(z, p), 1.0)
    # margins at step 1: |η¹ − o¹|² − d_safe²
    margins = np.asarray(problem.collision_margins(z, p)).ravel()
    expected = [np.sum((np.array([0.5, 0.0]) - o) ** 2) - 1.4**2 for o in close[:, 1]]
    np.testing.assert_allclose(margins, expected)


def test_step_zero_is_not_charged() -> None:
    """The measured pose (step 0) cannot be moved by any input: a neighbour there costs 0."""
    problem = tiny(n_others=2)
    at_start = np.array([[[0.0, 0.3], [9.0, 9.0]], [[0.2, 0.0], [9.0, 9.0]]])
    p = problem.pack(tiny_params(at_start))
    assert problem.evaluate_cost(np.array([1.0, 0.0]), p) == pytest.approx(0.355, abs=1e-12)


def test_straight_line_rollout_closed_form(problem: RHCProblem) -> None:
    params = straight_params(problem)
    M, dt = problem.horizon, problem.settings.dt
    u = np.full(M, 1.2)
    z = problem.join(np.column_stack([u, np.zeros(M)]))
    traj = problem.trajectory(z, problem.pack(params))
    m = np.arange(M + 1)[:, None]
    expected = m * dt * (np.array([1.2, 0.0]) + params.current)
    np.testing.assert_allclose(traj[:, :2], expected, atol=1e-12)
    np.testing.assert_allclose(traj[:, 2], 0.0)


def test_terminal_residuals_are_y_and_x_errors(problem: RHCProblem) -> None:
    params = straight_params(problem)
    p = problem.pack(params)
    z = problem.join(np.column_stack([np.full(problem.horizon, 0.5), np.zeros(problem.horizon)]))
    E = np.asarray(problem.errors(z, p))
    r = np.asarray(problem.terminal_residuals(z, p)).ravel()
    np.testing.assert_allclose(r, [E[1, -1], E[0, -1]])


def test_join_and_split_follow_eq17(problem: RHCProblem) -> None:
    M = problem.horizon
    inputs = np.column_stack([np.arange(M), -np.arange(M)])
    z = problem.join(inputs)
    np.testing.assert_array_equal(z[:M], np.arange(M))
    np.testing.assert_array_equal(z[M:], -np.arange(M))
    np.testing.assert_array_equal(problem.split(z), inputs)


def test_batch_matches_single_evaluation(problem: RHCProblem) -> None:
    rng = np.random.default_rng(3)
    p = problem.pack(straight_params(problem, others_far=False))
    Z = problem.lower + (problem.upper - problem.lower) * rng.random((7, problem.n_z))
    batch = problem.batch("cost", 7)
    assert problem.batch("cost", 7) is batch  # built once
    values = batch(Z, p)
    np.testing.assert_allclose(values, [problem.evaluate_cost(z, p) for z in Z], rtol=1e-13)


def test_pack_rejects_wrong_shapes(problem: RHCProblem) -> None:
    params = straight_params(problem)
    bad = ProblemParameters(**{**params.__dict__, "others": np.zeros((1, 3, 2))})
    with pytest.raises(ValueError, match="others"):
        problem.pack(bad)


def test_shift_drops_the_first_step_of_each_block(problem: RHCProblem) -> None:
    M = problem.horizon
    z = np.arange(2.0 * M)
    shifted = problem.shift(z)
    np.testing.assert_array_equal(shifted[: M - 1], z[1:M])
    np.testing.assert_array_equal(shifted[M - 1 : M + 1], [z[M - 1], z[M + 1]])
    assert shifted[-1] == z[-1]


def test_terminal_plan_holds_eq19_and_stays_finite(problem: RHCProblem) -> None:
    params = straight_params(problem)
    plan = problem.split(problem.terminal_plan(params))
    s = problem.settings
    first = np.asarray(
        model.terminal_control_function(s.K_x, s.K_psi)(
            params.eta0, params.eta_d[0], params.u_d[0], params.omega_d[0], params.current
        )
    ).ravel()
    np.testing.assert_allclose(
        plan,
        np.tile(
            np.clip(first, problem.lower[[0, -1]], problem.upper[[0, -1]]), (problem.horizon, 1)
        ),
    )
    broken = ProblemParameters(**{**params.__dict__, "current": np.array([np.nan, 0.0])})
    z = problem.terminal_plan(broken)
    assert np.isfinite(z).all() and np.all(z >= problem.lower) and np.all(z <= problem.upper)


def random_params(problem: RHCProblem, rng: np.random.Generator) -> ProblemParameters:
    M, n_o = problem.horizon, problem.settings.n_others
    return ProblemParameters(
        eta0=rng.normal(size=3),
        eta_d=rng.normal(size=(M + 1, 3)),
        u_d=rng.normal(size=M + 1),
        omega_d=rng.normal(size=M),
        current=rng.normal(size=2),
        others=rng.normal(size=(n_o, M + 1, 2)),
    )


def test_pack_fleet_rows_are_pack_and_views_read_back(problem: RHCProblem) -> None:
    rng = np.random.default_rng(3)
    fleet = [random_params(problem, rng) for _ in range(5)]
    fields = ("eta0", "eta_d", "u_d", "omega_d", "current", "others")
    stacked = [np.stack([getattr(q, f) for q in fleet]) for f in fields]
    P, views = problem.pack_fleet(*stacked)
    for row, view, params in zip(P, views, fleet, strict=True):
        np.testing.assert_array_equal(row, problem.pack(params))
        np.testing.assert_array_equal(problem.pack(view), row)
        for f in fields:
            np.testing.assert_array_equal(getattr(view, f), getattr(params, f))
    assert not P.flags.writeable and not views[0].others.flags.writeable
    with pytest.raises(ValueError, match="pack_fleet: u_d"):
        problem.pack_fleet(*stacked[:2], stacked[2][:, :-1], *stacked[3:])


def test_rollout_reads_only_the_pose_and_current(problem: RHCProblem) -> None:
    rng = np.random.default_rng(4)
    params = random_params(problem, rng)
    z = problem.clip(rng.normal(size=problem.n_z))
    (p,) = problem.rollout_parameters(params.eta0[None], params.current[None])
    np.testing.assert_array_equal(
        problem.trajectory(z, p), problem.trajectory(z, problem.pack(params))
    )


def test_buffered_function_is_the_function_call() -> None:
    import casadi as ca

    from rhc_toolbox.control.problem import BufferedFunction

    x, y = ca.SX.sym("x", 3, 4), ca.SX.sym("y", 2, 4)
    f = ca.Function("f", [x, y], [ca.vertcat(ca.sin(x) * 2, y), ca.sum1(x)])
    call = BufferedFunction(f)
    rng = np.random.default_rng(5)
    for _ in range(3):  # the buffers are reused between calls
        X, Y = rng.normal(size=(3, 4)), rng.normal(size=(2, 4))
        for got, want in zip(call(X, Y), f(X, Y), strict=True):
            np.testing.assert_array_equal(got, np.asarray(want))
    sparse = ca.Function("s", [x], [ca.SX(ca.Sparsity.diag(3))])
    with pytest.raises(ValueError, match="not dense"):
        BufferedFunction(sparse)


def test_batch_cache_never_serves_another_function(problem: RHCProblem) -> None:
    """Functions of the same name built one after another (each dropped before the next,
    as the SMC tests build the candidate function per option set) are each evaluated as
    themselves: a collected Function's id must not hit the cache."""
    import casadi as ca

    z, p = problem.symbols.z, problem.symbols.p
    Z, P = np.ones((3, problem.n_z)), np.zeros(problem.n_p)
    for scale in range(1, 30):
        f = ca.Function("same_name", [z, p], [scale * ca.sum1(z)])
        np.testing.assert_allclose(problem.batch(f, 3)(Z, P), scale * problem.n_z)
        del f
