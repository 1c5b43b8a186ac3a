"""safe-pso (issue 22): its search objective against numbers computed here, its
options' load-time checks, and that it is judged by the one cost like every backend."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rhc_toolbox import ScenarioError, load_scenario, simulate, solvers
from rhc_toolbox.config.options import CLEARANCE_PRIORITY, SafePSOOptions
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.safe_pso import safe_objective
from tests.helpers import run_cli, straight_params


def parked(problem: RHCProblem, where: tuple[float, float]) -> ProblemParameters:
    """The straight-line problem with other vehicle 0 parked at ``where``."""
    params = straight_params(problem)
    others = params.others.copy()
    others[0] = where
    return ProblemParameters(
        params.eta0, params.eta_d, params.u_d, params.omega_d, params.current, others
    )


def by_hand(problem: RHCProblem, z: np.ndarray, params: ProblemParameters,
            options: SafePSOOptions) -> float:  # fmt: skip
    """The search objective computed in numpy from the predicted poses."""
    s = problem.settings
    p = problem.pack(params)
    poses = problem.trajectory(z, p)
    margin = options.margin_steps * s.dt * s.u_max
    reach = options.starboard_range * s.d_safe
    clearance = starboard = deepest = 0.0
    for m in range(1, s.horizon + 1):
        x, y, psi = poses[m]
        for other in params.others:
            dx, dy = other[m] - (x, y)
            d = math.sqrt(dx * dx + dy * dy + 1e-12)  # as the objective (finite gradient at 0)
            depth = max(0.0, s.d_safe + margin - d) / margin
            clearance += depth**2
            deepest = max(deepest, depth)
            port = (math.cos(psi) * dy - math.sin(psi) * dx) / d
            starboard += max(0.0, -port) * max(0.0, reach - d) / reach
    first = CLEARANCE_PRIORITY * s.horizon * deepest**2 if options.clearance_first else 0.0
    extra = options.clearance_weight * (first + clearance) + options.starboard_weight * starboard
    return problem.evaluate_cost(z, p) + s.dt * s.collision_penalty * extra


@pytest.mark.parametrize(
    "options",
    [
        SafePSOOptions(),
        SafePSOOptions(margin_steps=2.5, clearance_weight=0.3),
        SafePSOOptions(clearance_first=False),
        SafePSOOptions(starboard_weight=0.7, starboard_range=2.0),
        SafePSOOptions(clearance_weight=0.0),
    ],
)
def test_the_search_objective_is_the_one_cost_plus_the_terms_by_hand(
    problem: RHCProblem, options: SafePSOOptions
) -> None:
    rng = np.random.default_rng(4)
    objective = safe_objective(problem, options)
    for where in [(1.5, 0.8), (2.0, -0.6), (0.9, 0.0), (30.0, 30.0)]:
        params = parked(problem, where)
        p = problem.pack(params)
        for _ in range(5):
            z = rng.uniform(problem.lower, problem.upper)
            expected = by_hand(problem, z, params, options)
            assert float(objective(z, p)) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_with_both_weights_zero_it_searches_on_the_one_cost(problem: RHCProblem) -> None:
    options = SafePSOOptions(clearance_weight=0.0, starboard_weight=0.0)
    objective = safe_objective(problem, options)
    params = parked(problem, (1.2, 0.3))
    p = problem.pack(params)
    z = problem.join(np.column_stack([np.full(problem.horizon, 1.0), np.zeros(problem.horizon)]))
    assert float(objective(z, p)) == problem.evaluate_cost(z, p)


def test_a_deeper_intrusion_costs_more_where_the_step_penalty_cannot_tell(
    problem: RHCProblem,
) -> None:
    """A neighbour that rides beside the plan at a constant gap y₀ < d_safe: every step
    is close, so the one cost charges M·δt·P whatever y₀ is; the graded term adds
    M·δt·P·((d_safe + δ − y₀)/δ)², more for the deeper gap."""
    M, s = problem.horizon, problem.settings
    z = problem.join(np.column_stack([np.full(M, 1.0), np.full(M, 0.1)]))
    base = straight_params(problem)
    path = problem.trajectory(z, problem.pack(base))[:, :2]
    objective = safe_objective(problem, SafePSOOptions())
    margin = s.dt * s.u_max
    extra = {}
    for gap in (0.9, 1.2):
        others = base.others.copy()
        others[0] = path + np.array([0.0, gap])
        params = ProblemParameters(
            base.eta0, base.eta_d, base.u_d, base.omega_d, base.current, others
        )
        p = problem.pack(params)
        assert float(problem.collision_count(z, p)) == M
        extra[gap] = float(objective(z, p)) - problem.evaluate_cost(z, p)
        depth = (s.d_safe + margin - gap) / margin  # the same at every step
        expected = (CLEARANCE_PRIORITY + 1) * M * s.dt * s.collision_penalty * depth**2
        assert extra[gap] == pytest.approx(expected, rel=1e-9)
    assert extra[0.9] > extra[1.2] > 0


def test_safe_pso_reports_the_one_cost_and_keeps_clear_of_a_parked_neighbour(
    problem: RHCProblem,
) -> None:
    params = parked(problem, (2.2, 0.0))
    solver = solvers.make("safe-pso", problem, particles=40, generations=40)
    result = solver.solve(params, None, np.random.default_rng(3), diagnostics=True)
    p = problem.pack(params)
    assert result.cost == pytest.approx(problem.evaluate_cost(result.z, p), rel=1e-12)
    assert result.diagnostics is not None and result.diagnostics.close_steps == 0
    margin = problem.settings.dt * problem.settings.u_max
    assert result.diagnostics.slack > 0.5 * margin  # kept clear of d_safe, not on it


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("margin_steps", 0, r"margin_steps: must be in \(0, 10\] steps"),
        ("margin_steps", 11, r"margin_steps: must be in \(0, 10\] steps"),
        ("clearance_weight", -1, r"clearance_weight: must be ≥ 0"),
        ("starboard_weight", -0.1, r"starboard_weight: must be ≥ 0"),
        ("starboard_range", 0.5, r"starboard_range: must be in \[1, 10\]"),
    ],
)
def test_bad_options_are_one_line_at_load_time(key: str, value: float, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        load_scenario("paper-square", **{"solver.name": "safe-pso", f"solver.{key}": value})
    result = run_cli(
        "run", "paper-square", "--solver", "safe-pso", "--set", f"solver.{key}={value}"
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1


def test_a_short_paper_run_with_safe_pso(tmp_path) -> None:  # type: ignore[no-untyped-def]
    scenario = load_scenario("paper-square", duration=4.0)
    run = simulate(scenario, solver="safe-pso", seed=1)
    assert np.isfinite(run.costs).all() and not run.fallbacks.any()


@pytest.mark.parametrize("compiled", [True, False])
def test_the_swarm_ranks_its_particles_by_that_objective(
    problem: RHCProblem, compiled: bool
) -> None:
    """In the compiled driver (lane code) and on the virtual machine alike, what the
    swarm ranks a particle by is :func:`safe_objective` of it."""
    options = SafePSOOptions(particles=16, generations=2, starboard_weight=0.5, compiled=compiled)
    solver = solvers.make("safe-pso", problem, options)
    objective = safe_objective(problem, options)
    rng = np.random.default_rng(8)
    params = parked(problem, (1.6, 0.4))
    p = problem.pack(params)
    X = rng.uniform(problem.lower, problem.upper, (16, problem.n_z))
    costs, ranked = solver.particle_costs(X, p)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(ranked, X)  # no repair
    expected = [float(objective(z, p)) for z in X]
    np.testing.assert_allclose(costs, expected, rtol=1e-12, atol=1e-12)


def test_the_tracking_objective_leaves_out_the_step_penalty_only(problem: RHCProblem) -> None:
    params = parked(problem, (1.2, 0.3))
    p = problem.pack(params)
    z = problem.join(np.column_stack([np.full(problem.horizon, 1.0), np.zeros(problem.horizon)]))
    s = problem.settings
    shared = float(safe_objective(problem, SafePSOOptions())(z, p))
    tracking = float(safe_objective(problem, SafePSOOptions(objective="tracking"))(z, p))
    steps = float(problem.collision_count(z, p))
    assert steps > 0
    assert shared - tracking == pytest.approx(s.dt * s.collision_penalty * steps, rel=1e-12)


def test_clearance_first_ranks_any_clear_plan_above_any_intruding_one(problem: RHCProblem) -> None:
    """With ``clearance_first`` a plan that keeps the margin beats one that intrudes by
    1 cm at one step, however much better the intruder tracks; without it, the better
    tracker may win."""
    M, s = problem.horizon, problem.settings
    base = straight_params(problem)
    z_track = problem.join(np.column_stack([np.full(M, 0.6), np.zeros(M)]))  # tracks well
    z_stop = problem.join(np.zeros((M, 2)))  # stands still: tracks badly
    path = problem.trajectory(z_track, problem.pack(base))[:, :2]
    margin = s.dt * s.u_max
    others = base.others.copy()
    others[0] = path[M] + np.array([0.0, s.d_safe + margin - 0.01])  # 1 cm into the margin at M
    params = ProblemParameters(base.eta0, base.eta_d, base.u_d, base.omega_d, base.current, others)
    p = problem.pack(params)
    stop_path = problem.trajectory(z_stop, p)[:, :2]
    assert np.linalg.norm(stop_path - others[0][None, :], axis=1).min() > s.d_safe + margin
    assert problem.evaluate_cost(z_track, p) < problem.evaluate_cost(z_stop, p)
    first = safe_objective(problem, SafePSOOptions())
    weighed = safe_objective(problem, SafePSOOptions(clearance_first=False))
    assert float(first(z_stop, p)) < float(first(z_track, p))
    assert float(weighed(z_track, p)) < float(weighed(z_stop, p))


def test_clearance_first_prefers_a_long_shallow_intrusion_to_a_brief_deep_one(
    problem: RHCProblem,
) -> None:
    """The deepest step ranks first: a plan 0.2 m inside the margin at every step beats
    one that dips 0.5 m inside it at one step and is clear elsewhere, although its
    summed squares are larger (10·0.25 = 2.5 against 1.56 in units of δ²)."""
    M, s = problem.horizon, problem.settings
    base = straight_params(problem)
    z = problem.join(np.column_stack([np.full(M, 1.0), np.zeros(M)]))
    path = problem.trajectory(z, problem.pack(base))[:, :2]
    margin = s.dt * s.u_max
    clear_to = s.d_safe + margin
    objective = safe_objective(problem, SafePSOOptions())
    values = {}
    for name, gaps in {
        "shallow": np.full(M + 1, clear_to - 0.2 * margin),
        "deep": np.r_[np.full(M, clear_to + 1.0), clear_to - 0.5 * margin],
    }.items():
        others = base.others.copy()
        others[0] = path + np.column_stack([np.zeros(M + 1), gaps])
        params = ProblemParameters(
            base.eta0, base.eta_d, base.u_d, base.omega_d, base.current, others
        )
        values[name] = float(objective(z, problem.pack(params)))
    assert values["shallow"] < values["deep"]


def test_the_safe_ablation_study_runs_quick(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from rhc_toolbox.experiments.study import run_study

    result = run_study("safe-ablation", tmp_path, quick=True, progress=False)
    assert result.failed == 0 and all(c.complete for c in result.cells)
    assert result.spec.paired and len(result.cells) == 8
    rows = [line for line in (tmp_path / "table.md").read_text().splitlines() if line[:2] == "| "]
    assert len(rows) == 1 + 8  # the header and one row per cell
