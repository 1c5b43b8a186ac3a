"""The gradient family (issue 23): sqp, fatrop, uno and ipopt-ms beside ipopt.

Every one solves the same NLP (or its multiple-shooting transcription) built from the one
problem, so at convergence they must agree with IPOPT, hold the same constraints and
report their limits as statuses."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rhc_toolbox import load_scenario, simulate, solvers
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.control.transcription import transcribe
from rhc_toolbox.solvers import SolveStatus
from tests.helpers import straight_params

GRADIENT = ("ipopt", "ipopt-ms", "sqp", "fatrop", "uno")
OTHERS = tuple(name for name in GRADIENT if name != "ipopt")


def parked(problem: RHCProblem) -> ProblemParameters:
    """A neighbour parked next to the end of the straight path: a collision constraint
    is active at the optimum."""
    params = straight_params(problem)
    others = params.others.copy()
    others[0] = [2.5, 0.3]
    return dataclasses.replace(params, others=others)


def small_problem(problem: RHCProblem) -> RHCProblem:
    """M = 7 and one other vehicle (N = 2): not the paper's sizes."""
    return RHCProblem(dataclasses.replace(problem.settings, horizon=7, n_others=1))


@pytest.mark.parametrize("name", OTHERS)
@pytest.mark.parametrize("case", ["free", "parked"])
def test_every_gradient_backend_reaches_ipopts_optimum(
    problem: RHCProblem, name: str, case: str
) -> None:
    params = straight_params(problem) if case == "free" else parked(problem)
    reference = solvers.make("ipopt", problem, tol=1e-9).solve(params)
    result = solvers.make(name, problem, tol=1e-9).solve(params)
    assert reference.status.ok and result.status.ok, result.status
    assert result.cost == pytest.approx(reference.cost, rel=1e-5, abs=1e-7)
    np.testing.assert_allclose(result.z, reference.z, atol=2e-3)


@pytest.mark.parametrize("name", GRADIENT)
def test_the_collision_constraint_holds_with_its_margin(problem: RHCProblem, name: str) -> None:
    params = parked(problem)
    solver = solvers.make(name, problem)
    result = solver.solve(params)
    p = problem.pack(params)
    margins = np.asarray(problem.collision_margins(result.z, p)).ravel()
    d = problem.settings.d_safe
    clearance = (d + solver.options.collision_margin) ** 2 - d**2
    assert clearance - 1e-6 <= margins.min() <= clearance + 1e-3  # active, and held
    # on the boundary, yet outside d_safe: the shared cost charges no collision penalty
    assert result.cost == pytest.approx(float(problem.tracking_cost(result.z, p)), abs=1e-12)


@pytest.mark.parametrize("name", GRADIENT)
def test_other_sizes_agree_too(problem: RHCProblem, name: str) -> None:
    small = small_problem(problem)
    params = parked(small)
    reference = solvers.make("ipopt", small, tol=1e-9).solve(params)
    result = solvers.make(name, small, tol=1e-9).solve(params)
    assert result.status.ok and result.z.shape == (14,)
    assert result.cost == pytest.approx(reference.cost, rel=1e-5, abs=1e-7)


def test_multiple_shooting_closes_its_gaps_at_the_answer(problem: RHCProblem) -> None:
    """The poses of ipopt-ms's NLP solution are the rollout of its plan (Eq. 1)."""
    solver = solvers.make("ipopt-ms", problem, tol=1e-10)
    params = parked(problem)
    p = problem.pack(params)
    nlp = solver.nlp
    x0 = nlp.initial(problem, problem.terminal_plan(params), p)
    out = solver._solver(  # the NLP's own solution, poses included
        x0=x0, p=p, lbx=nlp.bounds(problem)[0], ubx=nlp.bounds(problem)[1], lbg=nlp.lbg, ubg=nlp.ubg
    )
    x = np.asarray(out["x"]).ravel()
    poses = x[nlp.pose_index]
    np.testing.assert_allclose(poses, problem.trajectory(nlp.plan(x), p), atol=1e-8)
    np.testing.assert_allclose(poses[0], params.eta0, atol=1e-12)


@pytest.mark.parametrize("sizes", [(10, 3), (7, 1), (1, 2)])
def test_fatrop_reads_one_stage_per_step(problem: RHCProblem, sizes: tuple[int, int]) -> None:
    """The transcription's stage order is what fatrop's structure detection reads: M
    stages of 3 states and 2 inputs, and the final pose."""
    M, n_o = sizes
    sized = RHCProblem(dataclasses.replace(problem.settings, horizon=M, n_others=n_o))
    solver = solvers.make("fatrop", sized)
    result = solver.solve(straight_params(sized))
    stats = solver._solver.stats()
    assert result.status.ok
    assert stats["N"] == M
    assert list(stats["nx"]) == [3] * (M + 1)
    assert list(stats["nu"]) == [2] * M + [0]
    # stage 0: the initial pose (3 equalities); stages 1..M: the margins at step m
    assert list(stats["ng"]) == [3] + [n_o] * M


def test_transcriptions_shift_by_one_step(problem: RHCProblem) -> None:
    M = problem.horizon
    single = transcribe(problem, "single")
    np.testing.assert_array_equal(single.shift_x, problem.shift(np.arange(2 * M)))
    multiple = transcribe(problem, "multiple")
    index = np.arange(multiple.n_x, dtype=float)
    shifted = index[multiple.shift_x]
    # the plan shifts as the simulator shifts it, the poses move one step, the last kept
    np.testing.assert_array_equal(multiple.plan(shifted), problem.shift(multiple.plan(index)))
    poses = multiple.pose_index
    np.testing.assert_array_equal(shifted[poses[:-1]], index[poses[1:]])
    np.testing.assert_array_equal(shifted[poses[-1]], index[poses[-1]])


@pytest.mark.parametrize("kind", ["single", "multiple"])
def test_the_transcriptions_start_feasible_on_a_rollout(problem: RHCProblem, kind: str) -> None:
    """From a plan's rollout the gaps are closed: only collision rows can be violated."""
    nlp = transcribe(problem, kind)
    params = straight_params(problem)
    p = problem.pack(params)
    x0 = nlp.initial(problem, problem.terminal_plan(params), p)
    import casadi as ca

    g = np.asarray(ca.Function("g", [nlp.x, nlp.p], [nlp.g])(x0, p)).ravel()
    assert np.all(g >= nlp.lbg - 1e-12) and np.all(g <= nlp.ubg + 1e-12)
    assert sum(nlp.equality) == (0 if kind == "single" else 3 * problem.horizon + 3)


@pytest.mark.parametrize("name", GRADIENT)
def test_an_iteration_limit_is_a_status(problem: RHCProblem, name: str) -> None:
    result = solvers.make(name, problem, max_iter=1).solve(parked(problem))
    assert result.status in (SolveStatus.MAX_ITERATIONS, SolveStatus.FAILED)
    assert not result.status.ok and np.isfinite(result.inputs).all()


@pytest.mark.parametrize("name", ["ipopt-ms", "sqp", "uno"])
def test_a_time_limit_is_a_status(problem: RHCProblem, name: str) -> None:
    result = solvers.make(name, problem, max_cpu_time=1e-9).solve(parked(problem))
    assert result.status is SolveStatus.TIME_LIMIT and np.isfinite(result.inputs).all()


@pytest.mark.parametrize("name", OTHERS)
def test_the_hard_terminal_region_holds(problem: RHCProblem, name: str) -> None:
    params = straight_params(problem)
    result = solvers.make(name, problem, terminal_region="hard").solve(params)
    y_e, x_e = np.asarray(problem.terminal_residuals(result.z, problem.pack(params))).ravel()
    assert result.status.ok and abs(y_e) <= 1e-6 and x_e >= -1e-6


def test_sqp_with_qrqp_and_bfgs_reach_the_optimum_on_the_free_problem(problem: RHCProblem) -> None:
    params = straight_params(problem)
    reference = solvers.make("ipopt", problem, tol=1e-9).solve(params)
    for options in ({"qpsol": "qrqp"}, {"hessian": "limited-memory"}):
        result = solvers.make("sqp", problem, **options).solve(params)
        assert result.status.ok, options
        assert result.cost == pytest.approx(reference.cost, rel=1e-4), options


def test_ipopt_ms_warm_starts_its_duals(problem: RHCProblem) -> None:
    params = parked(problem)
    warm = solvers.make("ipopt-ms", problem)
    cold = solvers.make("ipopt-ms", problem, warm_start_duals=False)
    first = warm.solve(params)
    start = problem.shift(first.z)
    again = warm.solve(params, start)
    assert warm.dual_warm_starts == 1 and again.status.ok
    assert again.cost == pytest.approx(cold.solve(params, start).cost, rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("name", ["sqp", "fatrop", "uno"])
def test_histories_start_at_the_warm_start_and_end_at_the_answer(
    problem: RHCProblem, name: str
) -> None:
    params = parked(problem)
    solver = solvers.make(name, problem)
    result = solver.solve(params, diagnostics=True)
    assert result.diagnostics is not None
    history = result.diagnostics.history
    p = problem.pack(params)
    assert history.size >= 2
    assert history[0] == pytest.approx(
        float(problem.tracking_cost(problem.terminal_plan(params), p))
    )
    assert history[-1] == pytest.approx(float(problem.tracking_cost(result.z, p)), rel=1e-6)


def test_building_sqp_prints_nothing(
    problem: RHCProblem, capfd: pytest.CaptureFixture[str]
) -> None:
    solvers.make("sqp", problem).solve(straight_params(problem))
    out, _ = capfd.readouterr()
    assert "qpOASES" not in out and out == ""


@pytest.mark.parametrize("name", OTHERS)
def test_an_iteration_limit_falls_back_in_closed_loop(name: str) -> None:
    """A solve that stops at its limit is not applied: the run goes on, on the fallback
    plan, and records each fallback."""
    scenario = load_scenario("paper-square", duration=1.0, **{"solver.max_iter": 1})
    result = simulate(scenario, solver=name, seed=0)
    assert result.fallbacks.sum() > 0
    assert np.isfinite(result.states).all()
    assert result.summary()["fallbacks"] == int(result.fallbacks.sum())


def test_sqp_forgets_its_qp_state_after_a_failure_and_at_a_reset(problem: RHCProblem) -> None:
    """qpOASES hot-starts from its last working set; after a failed solve, and at a
    run's start, sqp answers as a fresh solver does (bit for bit)."""
    params = parked(problem)
    fresh = solvers.make("sqp", problem).solve(params)
    used = solvers.make("sqp", problem)
    failed = used.solve(straight_params(problem, others_far=False))  # others on the vehicle
    assert not failed.status.ok
    np.testing.assert_array_equal(used.solve(params).z, fresh.z)
    for _ in range(3):  # successful solves of other problems, then a new run
        used.solve(straight_params(problem))
    used.reset()
    np.testing.assert_array_equal(used.solve(params).z, fresh.z)


@pytest.mark.parametrize("name", GRADIENT)
def test_a_reset_solver_answers_as_a_fresh_one(problem: RHCProblem, name: str) -> None:
    """What the loop promises (the same seed, the same run, however many runs the loop
    made before): after other solves, a failed one among them, and a reset, every
    gradient backend answers bit for bit as a fresh one does."""
    params = parked(problem)
    fresh = solvers.make(name, problem).solve(params)
    used = solvers.make(name, problem)
    for other in (straight_params(problem), straight_params(problem, others_far=False)):
        used.solve(other)
    used.solve(params, problem.shift(fresh.z))
    used.reset()
    np.testing.assert_array_equal(used.solve(params).z, fresh.z)
