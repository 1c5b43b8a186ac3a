"""Independent oracles for Alg. 2 (solvers/smc.py) and the collision repair (Alg. 3).

Each expected value is computed here by hand from the paper's equations or the
docstrings' conventions: Eq. 26's kernel centre one desired step back, Eq. 27's test
with a current at its exact thresholds, the normalisation and Knuth's selection rule on
small hand cases, the compiled solve's (``CompiledSMC.run``) documented contract
(one particle: the PSO cannot move it; ``warm`` replaces particle 0; the history and
timings), the refusals naming the call and the argument, and Alg. 3 / Eq. 28 on
hand-built geometry whose distances and speeds are exact in binary.
"""

from __future__ import annotations

import dataclasses
import math
import time
from types import SimpleNamespace

import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.config.options import PSOOptions, SMCPSOOptions
from rhc_toolbox.config.scenario import ForecastConfig, VortexConfig
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import REPAIR_STATS
from rhc_toolbox.solvers.collision import collision_repair_function
from rhc_toolbox.solvers.smc import (
    CompiledSMC,
    SMCRandoms,
    free_inputs,
    kernel_centre,
    normalised_weights,
    penultimate_function,
    selection_sample,
)
from rhc_toolbox.solvers.smc_pso import SMCPSOSolver
from tests.helpers import asymmetric_settings, straight_params


def below(x: float) -> float:
    """The largest double below ``x``."""
    return float(np.nextafter(x, -np.inf))


def above(x: float) -> float:
    """The smallest double above ``x``."""
    return float(np.nextafter(x, np.inf))


# -- pure helpers of Alg. 2 -------------------------------------------------------------


def test_kernel_centre_reads_the_last_desired_pose_and_speed() -> None:
    """Oracle: Eq. 26's η_μ = η_jd(T) − u_jd(T)δt(cos ψ_jd(T), sin ψ_jd(T)), M = 3, with
    every u_d different so a neighbouring entry would show: η_jd(T) = (2.9, 1.5, 0.75),
    u_jd(T) = 0.8, δt = 0.5 → (2.9 − 0.4 cos 0.75, 1.5 − 0.4 sin 0.75)."""
    params = ProblemParameters(
        eta0=np.zeros(3),
        eta_d=np.array([[0.5, 0.1, 0.2], [1.0, 0.3, 0.3], [1.4, 0.6, 0.5], [2.9, 1.5, 0.75]]),
        u_d=np.array([0.5, 0.6, 0.7, 0.8]),
        omega_d=np.zeros(3),
        current=np.zeros(2),
        others=np.zeros((0, 4, 2)),
    )
    expected = [2.9 - 0.4 * math.cos(0.75), 1.5 - 0.4 * math.sin(0.75)]
    np.testing.assert_allclose(kernel_centre(params, 0.5), expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize(("horizon", "expected"), [(1, []), (2, [0, 2]), (4, [0, 1, 2, 4, 5, 6])])
def test_free_inputs_leave_out_the_last_speed_and_rate(horizon: int, expected: list[int]) -> None:
    """Oracle: z = [u_0..u_{M−1}, ω_0..ω_{M−1}]; Alg. 2 samples all but u_{M−1} (column
    M−1) and ω_{M−1} (column 2M−1), which Eq. 19 sets: at M = 1 nothing is free."""
    got = free_inputs(horizon)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, expected)


def test_normalised_weights_by_hand() -> None:
    """Oracle: w_i / Σw (1, 3 → 0.25, 0.75, exact); a zero, negative or non-finite sum
    gives the uniform 1/n; the result is float64 even for float32 weights."""
    np.testing.assert_array_equal(normalised_weights(np.array([1.0, 3.0])), [0.25, 0.75])
    got = normalised_weights(np.array([1.0, 3.0], dtype=np.float32))
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, [0.25, 0.75])
    for raw in ([0.0, 0.0, 0.0, 0.0], [1.0, -2.0, 0.5, 0.5], [1.0, np.inf, 0.0, 0.0]):
        np.testing.assert_array_equal(normalised_weights(np.array(raw)), np.full(4, 0.25))
    np.testing.assert_array_equal(normalised_weights(np.array([2.0])), [1.0])


def test_normalised_weights_of_no_candidates_is_an_error() -> None:
    """No weights is a clear error naming the function, not a division by the count 0
    of the uniform rule or an IndexError of the sum."""
    with pytest.raises(
        ValueError, match=r"^normalised_weights: no candidate weights \(an empty array\)$"
    ):
        normalised_weights(np.zeros(0))


def test_selection_sample_by_hand() -> None:
    """Oracle: Knuth's Algorithm S takes index i when u_i·(n − i) < needed (strict), and
    unconditionally once the remaining indices are just enough. By hand:
    u = (0.5, 0.9), k = 1: at i = 0, 0.5·2 = 1 is not < 1, so index 1 is taken (it is
    the last one left); u = (0.49, 0.9) takes index 0; u = 1 (even outside [0, 1)) still
    yields exactly k; k = 0 takes nothing whatever the numbers; the indices are int64
    also when none is taken."""
    np.testing.assert_array_equal(selection_sample(np.array([0.5, 0.9]), 1), [1])
    np.testing.assert_array_equal(selection_sample(np.array([0.49, 0.9]), 1), [0])
    np.testing.assert_array_equal(selection_sample(np.array([1.0]), 1), [0])
    np.testing.assert_array_equal(selection_sample(np.array([1.0, 1.0, 1.0]), 2), [1, 2])
    for k in (0, 3):
        got = selection_sample(np.array([-1.0, 0.0, -0.5]), k)
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, np.arange(3)[:k])
    # u·remaining vs needed in the middle: u = (0.3, 0.5, 0.1, 0.9), k = 2:
    # i=0: 0.3·4 = 1.2 < 2 take; i=1: 0.5·3 = 1.5 ≥ 1 skip; i=2: 0.1·2 = 0.2 < 1 take
    np.testing.assert_array_equal(selection_sample(np.array([0.3, 0.5, 0.1, 0.9]), 2), [0, 2])


def test_smc_randoms_are_drawn_in_the_documented_order() -> None:
    """Oracle: SMCRandoms.draw's docstring: box (C × 2M uniforms), seeds (R integers in
    [0, 2³²)), select (C uniforms), normals (R × C × 2(M−1)) from one Generator in that
    order; the seeds span the whole range (64 draws all below 2³¹ has probability
    2⁻⁶⁴); offsets are the first legacy uniform of each seed, float64."""
    C, M, R = 5, 3, 64
    got = SMCRandoms.draw(np.random.default_rng(11), C, M, R)
    rng = np.random.default_rng(11)
    np.testing.assert_array_equal(got.box, rng.random((C, 2 * M)))
    np.testing.assert_array_equal(got.seeds, rng.integers(0, 2**32, size=R))
    np.testing.assert_array_equal(got.select, rng.random(C))
    np.testing.assert_array_equal(got.normals, rng.standard_normal((R, C, 2 * (M - 1))))
    assert got.seeds.dtype == np.int64
    assert got.seeds.min() >= 0 and got.seeds.max() < 2**32 and got.seeds.max() >= 2**31
    offsets = got.offsets()
    assert offsets.dtype == np.float64 and offsets.shape == (R,)
    assert offsets[0] == np.random.RandomState(int(got.seeds[0])).random_sample()


# -- the compiled front (CompiledSMC) ------------------------------------------------------


@pytest.fixture(scope="module")
def smc_solver(problem: RHCProblem) -> SMCPSOSolver:
    solver = solvers.make("smc-pso", problem)
    assert isinstance(solver, SMCPSOSolver) and solver.library is not None
    return solver


def compiled(solver: SMCPSOSolver, **changes: float) -> CompiledSMC:
    assert solver.library is not None
    options = dataclasses.replace(SMCPSOOptions(), **changes)
    return CompiledSMC(solver.library, solver.problem, options)


def one_cost(problem: RHCProblem, z: np.ndarray, p: np.ndarray) -> float:
    return float(problem.batch("cost", 1)(z[None], p)[0])


@pytest.mark.parametrize("generations", [1, 3])
def test_compiled_run_of_a_frozen_swarm_returns_its_best_initial_particle(
    smc_solver: SMCPSOSolver, generations: int
) -> None:
    """Oracle: Eq. 13 with c1 = c2 = 0 and w = 0: v = 0, no particle ever moves. The
    solve's best is then the cheaper of the two Alg. 2 particles (the same seed gives
    the same xoshiro256** stream as ``initialise``), bit for bit, or of ``warm`` (which
    replaces particle 0) and particle 1; best_cost its Eq. 10 cost (the others are 50 m
    away: no penalty, no repair); the history L + 1 copies of it; generations L and
    evaluations (L + 1)·2."""
    problem = smc_solver.problem
    p = problem.pack(straight_params(problem))
    smc = compiled(smc_solver, particles=2, candidates=7)
    L = generations
    options = PSOOptions(particles=2, generations=L, c1=0.0, c2=0.0, w_start=0.0, w_end=0.0)
    X0 = smc.initialise(p, 5)
    assert X0.shape == (2, problem.n_z)
    costs = [one_cost(problem, x, p) for x in X0]
    assert abs(costs[0] - costs[1]) > 1e-6
    history = np.full(L + 1 + REPAIR_STATS, np.nan)
    outcome, _ = smc.run(p, None, options, 5, True, history)
    np.testing.assert_array_equal(outcome.best, X0[int(np.argmin(costs))])
    assert outcome.best_cost == pytest.approx(min(costs), rel=1e-12)
    np.testing.assert_array_equal(history[: L + 1], np.full(L + 1, outcome.best_cost))
    assert (outcome.generations, outcome.evaluations) == (L, 2 * (L + 1))
    for warm in (problem.lower.copy(), X0[1].copy()):
        # a poor warm particle (all inputs at their lower bounds) and particle 1 itself
        warm_cost = one_cost(problem, warm, p)
        outcome, _ = smc.run(p, warm, options, 5, False)
        expected = warm if warm_cost < costs[1] else X0[1]
        np.testing.assert_array_equal(outcome.best, expected)
        assert outcome.best_cost == pytest.approx(min(warm_cost, costs[1]), rel=1e-12)


def test_compiled_run_of_a_swarm(smc_solver: SMCPSOSolver) -> None:
    """Oracle: the solve's contract with n = 6, L = 2: the best is inside the bounds and
    costs best_cost (Eq. 10, no penalty with the others far); the history holds the best
    cost after the initial evaluation and each generation (non-increasing, the last one
    best_cost) and then the repair statistics (no repair: zero counts); evaluations (L + 1)·n
    as an int; the seconds are three non-negative times within the call's wall time,
    reset at each call (a second call does not add up)."""
    problem = smc_solver.problem
    p = problem.pack(straight_params(problem))
    smc = compiled(smc_solver, particles=6, candidates=9, smc_iterations=2)
    options = PSOOptions(particles=6, generations=2)
    history = np.full(3 + REPAIR_STATS, np.nan)
    for _ in range(2):
        start = time.perf_counter()
        outcome, seconds = smc.run(p, None, options, 3, True, history)
        wall = time.perf_counter() - start
        assert seconds.shape == (3,) and np.all(seconds >= 0) and np.all(seconds <= wall)
    assert np.all(outcome.best >= problem.lower) and np.all(outcome.best <= problem.upper)
    assert outcome.best_cost == pytest.approx(one_cost(problem, outcome.best, p), rel=1e-12)
    assert np.all(np.diff(history[:3]) <= 0) and history[2] == outcome.best_cost
    np.testing.assert_array_equal(history[3:-3], np.zeros(REPAIR_STATS - 3))  # no repair
    assert outcome.generations == 2
    assert outcome.evaluations == 18 and isinstance(outcome.evaluations, int)
    again, _ = smc.run(p, None, options, 3, True)
    np.testing.assert_array_equal(again.best, outcome.best)


def test_compiled_run_refuses_what_it_cannot_take(smc_solver: SMCPSOSolver) -> None:
    """Oracle: ``run``'s docstring: p and warm must be C-contiguous float64 of their
    exact shapes, history writeable of L + 1 + REPAIR_STATS, each refusal a ValueError
    naming the call and the argument; a swarm size changed after construction is
    refused at the swarm buffer; C's size check (candidates < particles) is a
    ValueError naming the C entry point."""
    problem = smc_solver.problem
    p = problem.pack(straight_params(problem))
    smc = compiled(smc_solver, particles=4, candidates=5)
    options = PSOOptions(particles=4, generations=1)
    good = np.zeros(2 + REPAIR_STATS)
    with pytest.raises(ValueError, match=r"^CompiledSMC\.run: p: "):
        smc.run(p[:-1], None, options, 0, True)
    with pytest.raises(ValueError, match=r"^CompiledSMC\.run: p: "):
        smc.run(p.astype(np.float32), None, options, 0, True)
    with pytest.raises(ValueError, match=r"^CompiledSMC\.run: warm: "):
        smc.run(p, np.zeros(problem.n_z + 1), options, 0, True)
    with pytest.raises(ValueError, match=r"^CompiledSMC\.run: history: "):
        smc.run(p, None, options, 0, True, np.zeros(3 + REPAIR_STATS))
    frozen = good.copy()
    frozen.flags.writeable = False
    with pytest.raises(ValueError, match=r"^CompiledSMC\.run: history: .*writeable"):
        smc.run(p, None, options, 0, True, frozen)
    smc.options = dataclasses.replace(smc.options, particles=5)
    with pytest.raises(ValueError, match=r"^CompiledSMC\.run: X \(the swarm buffer\): "):
        smc.run(p, None, options, 0, True)
    # the options validate candidates ≥ particles: a stand-in reaches C's own check
    smc.options = SimpleNamespace(particles=4, candidates=3, smc_iterations=1, jitter=0.05)  # type: ignore[assignment]
    with pytest.raises(ValueError, match=r"^rhc_smc_pso_run: the SMC sizes"):
        smc.run(p, None, options, 0, True, good)


def proxy(problem: RHCProblem, **bad: object) -> SimpleNamespace:
    """The sizes and bounds CompiledSMC reads from a problem, with ``bad`` replaced."""
    fields = {
        "horizon": problem.horizon,
        "n_z": problem.n_z,
        "n_p": problem.n_p,
        "lower": problem.lower,
        "upper": problem.upper,
    }
    return SimpleNamespace(**{**fields, **bad})


@pytest.mark.parametrize("name", ["lower", "upper"])
def test_compiled_entry_points_name_a_refused_bound(smc_solver: SMCPSOSolver, name: str) -> None:
    """Oracle: the bounds cross into C unconverted (DESIGN.md §5): a float32 bound is a
    ValueError naming the call and the bound, in ``initialise`` and ``run``."""
    problem = smc_solver.problem
    assert smc_solver.library is not None
    p = problem.pack(straight_params(problem))
    bad = proxy(problem, **{name: getattr(problem, name).astype(np.float32)})
    smc = CompiledSMC(smc_solver.library, bad, SMCPSOOptions(particles=4, candidates=5))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=rf"^CompiledSMC\.initialise: {name}: "):
        smc.initialise(p, 0)
    with pytest.raises(ValueError, match=rf"^CompiledSMC\.run: {name}: "):
        smc.run(p, None, PSOOptions(particles=4, generations=1), 0, True)


def test_compiled_initialise_names_each_refused_argument(smc_solver: SMCPSOSolver) -> None:
    """Oracle: ``initialise``'s docstring: p and the arrays of ``randoms`` (the shapes
    SMCRandoms.draw gives) are converted where safe, a wrong shape is a ValueError
    naming the call and the argument; C's size check is a ValueError naming
    rhc_smc_initialise; ``systematic_resample`` refuses a 2-D weight array by name."""
    problem = smc_solver.problem
    p = problem.pack(straight_params(problem))
    smc = compiled(smc_solver, particles=4, candidates=5, smc_iterations=2)
    randoms = SMCRandoms.draw(np.random.default_rng(0), 5, problem.horizon, 2)
    np.testing.assert_array_equal(
        smc.initialise(list(p), 1, randoms), smc.initialise(p, 1, randoms)
    )
    with pytest.raises(ValueError, match=r"^CompiledSMC\.initialise: p: "):
        smc.initialise(p[:-1], 0)
    wrong = {
        "randoms.box": {"box": randoms.box[:, :-1]},
        r"randoms.offsets\(\)": {"seeds": randoms.seeds[:-1]},
        "randoms.select": {"select": randoms.select[:-1]},
        "randoms.normals": {"normals": randoms.normals[:, :-1]},
    }
    for name, change in wrong.items():
        with pytest.raises(ValueError, match=rf"^CompiledSMC\.initialise: {name}: "):
            smc.initialise(p, 0, dataclasses.replace(randoms, **change))
    smc.options = SimpleNamespace(particles=4, candidates=3, smc_iterations=1, jitter=0.05)  # type: ignore[assignment]
    with pytest.raises(ValueError, match=r"^rhc_smc_initialise: the SMC sizes"):
        smc.initialise(p, 0)
    with pytest.raises(ValueError, match=r"^CompiledSMC\.systematic_resample: weights: "):
        smc.systematic_resample(np.full((2, 2), 0.25), 0.5)


# -- the collision repair (Alg. 3 / Eq. 28) -----------------------------------------------

D_SAFE, DT, MARGIN = 1.5, 0.5, 0.05
FAR = 40.0


def repair_case(
    others: np.ndarray,
    eta0: tuple[float, float, float] = (0.1, -0.2, 0.3),
    current: tuple[float, float] = (0.3, -0.1),
    margin: float = MARGIN,
    **bounds: float,
) -> tuple[RHCProblem, np.ndarray, object]:
    """A problem of horizon len(others[0]) − 1 with the vehicles ``others`` (n × (M+1) × 2),
    its p and its repair function; d_safe 1.5, δt 0.5, generous bounds unless given."""
    M = others.shape[1] - 1
    limits = {"u_min": 0.0, "u_max": 3.0, "omega_max": 3.0, **bounds}
    s = asymmetric_settings(horizon=M, dt=DT, d_safe=D_SAFE, n_others=others.shape[0], **limits)
    problem = RHCProblem(s)
    params = ProblemParameters(
        eta0=np.array(eta0, dtype=float),
        eta_d=np.zeros((M + 1, 3)),
        u_d=np.zeros(M + 1),
        omega_d=np.zeros(M),
        current=np.array(current, dtype=float),
        others=others,
    )
    return problem, problem.pack(params), collision_repair_function(problem, margin)


def run_repair(repair: object, z: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, int, float, int]:
    z_new, flag, depth, step = (np.asarray(v).ravel() for v in repair(z, p))  # type: ignore[operator]
    return z_new, int(flag[0]), float(depth[0]), int(step[0])


def euler(eta0: np.ndarray, z: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Poses η^0..η^M by forward Euler with the heading at the start of each step (DESIGN.md
    §3): p^{k+1} = p^k + δt(u_k(cos ψ_k, sin ψ_k) + V̂_c), ψ_{k+1} = ψ_k + δt ω_k."""
    M = z.size // 2
    eta = [np.asarray(eta0, dtype=float)]
    for k in range(M):
        psi = eta[-1][2]
        u, w = z[k], z[M + k]
        step = [u * math.cos(psi) + current[0], u * math.sin(psi) + current[1], w]
        eta.append(eta[-1] + DT * np.array(step))
    return np.array(eta)


Z3 = np.array([1.2, 0.9, 1.1, 0.4, -0.3, 0.2])
ETA0 = np.array([0.1, -0.2, 0.3])
CURRENT = np.array([0.3, -0.1])


def others_near(path: np.ndarray, m: int, offset: np.ndarray) -> np.ndarray:
    """Vehicle 0 at path[m] + offset at step m only (FAR elsewhere), vehicle 1 far."""
    M = path.shape[0] - 1
    others = np.stack([np.full((M + 1, 2), FAR), np.full((M + 1, 2), -FAR)])
    others[0, m] = path[m, :2] + offset
    return others


def others_near_vehicle(path: np.ndarray, m: int, offset: np.ndarray, vehicle: int) -> np.ndarray:
    """:func:`others_near` with the close vehicle at index ``vehicle`` (the other far)."""
    others = others_near(path, m, offset)
    return others[::-1].copy() if vehicle == 1 else others


@pytest.mark.parametrize(("distance", "vehicle"), [(1.4, 0), (0.9, 1)])
def test_repair_of_an_interior_waypoint_by_hand(distance: float, vehicle: int) -> None:
    """Oracle: Alg. 3 / Eq. 28 at M = 3, ψ ≠ 0, V̂_c = (0.3, −0.1), the other vehicle
    (index 0, or index 1 after a vehicle that is not close) ``distance`` from p² at the
    angle 2 rad (0.9 < 1 m needs wide bounds: u_max = ω_max = 10): p² moves away from
    it to d_safe + margin = 1.55;
    a = p²' − p¹ − δtV̂_c gives ψ'_1 = ∠a (nearest ψ_1), u'_1 = |a|/δt; b = p³ − p²' −
    δtV̂_c gives ψ'_2, u'_2; ω'_0 = (ψ'_1 − ψ_0)/δt, ω'_1 = (ψ'_2 − ψ'_1)/δt,
    ω'_2 = (ψ_3 − ψ'_2)/δt; u_0 kept. Then (rolled out by Euler here) p¹, p³ and ψ_3 are
    where they were and |p²' − o| = 1.55; flag 0, depth 1.5 − distance, step 2."""
    path = euler(ETA0, Z3, CURRENT)
    o = path[2, :2] + distance * np.array([math.cos(2.0), math.sin(2.0)])
    wide = {} if distance > 1 else {"u_max": 10.0, "omega_max": 10.0}
    others = others_near_vehicle(path, 2, o - path[2, :2], vehicle)
    problem, p, repair = repair_case(others, **wide)
    z_new, flag, depth, step = run_repair(repair, Z3, p)
    direction = (o - path[2, :2]) / np.linalg.norm(o - path[2, :2])
    moved = path[2, :2] - (D_SAFE + MARGIN - distance) * direction
    a = moved - path[1, :2] - DT * CURRENT
    b = path[3, :2] - moved - DT * CURRENT
    psi1 = path[1, 2] + math.remainder(math.atan2(a[1], a[0]) - path[1, 2], 2 * math.pi)
    psi2 = path[2, 2] + math.remainder(math.atan2(b[1], b[0]) - path[2, 2], 2 * math.pi)
    expected = [
        Z3[0], np.hypot(*a) / DT, np.hypot(*b) / DT,
        (psi1 - path[0, 2]) / DT, (psi2 - psi1) / DT, (path[3, 2] - psi2) / DT,
    ]  # fmt: skip
    np.testing.assert_allclose(z_new, expected, rtol=0, atol=1e-12)
    assert (flag, step) == (0, 2) and depth == pytest.approx(D_SAFE - distance, abs=1e-12)
    new_path = euler(ETA0, z_new, CURRENT)
    np.testing.assert_allclose(new_path[[0, 1, 3]][:, :2], path[[0, 1, 3]][:, :2], atol=1e-12)
    assert new_path[3, 2] == pytest.approx(path[3, 2], abs=1e-12)
    assert np.linalg.norm(new_path[2, :2] - o) == pytest.approx(D_SAFE + MARGIN, abs=1e-12)
    np.testing.assert_allclose(problem.trajectory(z_new, p), new_path, rtol=0, atol=1e-12)


def test_repair_of_a_waypoint_on_the_other_vehicle_moves_it_to_the_right() -> None:
    """Oracle: Eq. 28 has no direction when p^m = o^m: the docstring's fallback moves it
    by d_safe + margin along −(−sin ψ_m, cos ψ_m), to the right of the heading at m
    (ψ_2 = 0.35 here; bounds wide enough for the 1.55 m move); the neighbours p¹, p³
    stay, and the result is unflagged."""
    path = euler(ETA0, Z3, CURRENT)
    _, p, repair = repair_case(others_near(path, 2, np.zeros(2)), u_max=10.0, omega_max=10.0)
    z_new, flag, depth, step = run_repair(repair, Z3, p)
    new_path = euler(ETA0, z_new, CURRENT)
    psi2 = path[2, 2]
    right = -(D_SAFE + MARGIN) * np.array([-math.sin(psi2), math.cos(psi2)])
    np.testing.assert_allclose(new_path[2, :2], path[2, :2] + right, rtol=0, atol=1e-12)
    np.testing.assert_allclose(new_path[[1, 3]][:, :2], path[[1, 3]][:, :2], atol=1e-12)
    assert (flag, step) == (0, 2) and depth == pytest.approx(D_SAFE, abs=1e-15)


@pytest.mark.parametrize(
    ("angle", "w2", "bound", "index"),
    [
        (-3.0, 0.2, "omega_max", 3),  # ω'_0 (before) the largest |rate|
        (-1.0, 0.2, "omega_max", 4),  # ω'_1 (at m)
        (0.5, 1.5, "omega_max", 5),  # ω'_2 (after)
        (-3.0, 0.2, "u_max", 1),  # u'_1 the larger speed
        (-1.0, 0.2, "u_max", 2),  # u'_2
        (-1.0, 0.2, "u_min", 1),  # u'_1 the smaller speed
        (-3.0, 0.2, "u_min", 2),  # u'_2
    ],
)
def test_repair_accepts_each_refitted_input_exactly_at_its_bound(
    angle: float, w2: float, bound: str, index: int
) -> None:
    """Oracle: Alg. 3 keeps a refit only within Eq. 12b–c, closed bounds: u_min ≤ u' ≤
    u_max and |ω'| ≤ ω_max for each of the recomputed u'_1, u'_2, ω'_0, ω'_1, ω'_2
    (M = 3, m = 2). With the bound set exactly to the value the refit needs (computed
    with generous bounds; the refit itself does not depend on them) the particle is
    repaired as before, unflagged; one ulp tighter it keeps its inputs and is flagged."""
    z = Z3.copy()
    z[5] = w2
    path = euler(ETA0, z, CURRENT)
    others = others_near(path, 2, 1.4 * np.array([math.cos(angle), math.sin(angle)]))
    _, p, repair = repair_case(others)
    free, flag, _, _ = run_repair(repair, z, p)
    assert flag == 0
    value = abs(free[index]) if bound == "omega_max" else free[index]
    rivals = np.abs(free[3:]) if bound == "omega_max" else free[1:3]
    assert value == (rivals.min() if bound == "u_min" else rivals.max())  # the binding one
    tighter = above(value) if bound == "u_min" else below(value)
    for limit, kept in [(value, False), (tighter, True)]:
        _, p, repair = repair_case(others, **{bound: limit})
        z_new, flag, _, step = run_repair(repair, z, p)
        assert (flag, step) == (int(kept), 2)
        np.testing.assert_array_equal(z_new, z if kept else free)


def test_repair_at_the_last_step_meets_the_speed_bound_exactly() -> None:
    """Oracle: M = 2, the last waypoint (only the segment before it is refitted), exact in
    binary: η⁰ = 0, V̂_c = (0.5, 0.25), z = (1, 1.5, 0, 0) → p¹ = (0.75, 0.125),
    p² = (1.75, 0.25); the other vehicle at (1.75, 1) is 0.75 m away, so with margin
    0.25 p² moves to (1.75, −0.75): a = (0.75, −1), |a| = 1.25, u'_1 = 2.5,
    ω'_0 = atan2(−1, 0.75)/δt, ω_1 kept. With u_max = 2.5 it is repaired, one ulp below
    flagged; depth 0.75, step 2 either way."""
    others = np.array([[[FAR, FAR], [FAR, -FAR], [1.75, 1.0]], [[-FAR, FAR]] * 3])
    z = np.array([1.0, 1.5, 0.0, 0.0])
    w0 = math.atan2(-1.0, 0.75) / DT
    for u_max, kept in [(2.5, False), (below(2.5), True)]:
        _, p, repair = repair_case(
            others, eta0=(0.0, 0.0, 0.0), current=(0.5, 0.25), margin=0.25, u_max=u_max
        )
        z_new, flag, depth, step = run_repair(repair, z, p)
        assert (flag, step, depth) == (int(kept), 2, 0.75)
        np.testing.assert_array_equal(z_new, z if kept else [1.0, 2.5, w0, 0.0])


@pytest.mark.parametrize("distance", [D_SAFE, below(D_SAFE)])
def test_a_close_first_waypoint_is_flagged_and_kept(distance: float) -> None:
    """Oracle: ψ_0 is measured, so p¹ cannot move: a vehicle closer than d_safe to p¹
    (strictly: exactly at d_safe is not close) flags the particle and changes nothing;
    depth d_safe − distance, step 1 (vehicle 1 here, so the vehicle index is read). A
    vehicle on p⁰ at step 0 is not counted: the steps are m = 1..M."""
    path = euler(ETA0, Z3, CURRENT)
    others = np.stack([np.full((4, 2), FAR), np.full((4, 2), -FAR)])
    others[1, 1] = path[1, :2] + np.array([0.0, distance])
    others[0, 0] = path[0, :2]  # step 0 (the measured pose) is not predicted: ignored
    _, p, repair = repair_case(others)
    z_new, flag, depth, step = run_repair(repair, Z3, p)
    np.testing.assert_array_equal(z_new, Z3)
    close = distance < D_SAFE
    assert (flag, step) == (int(close), int(close))
    assert depth == pytest.approx(D_SAFE - distance, abs=1e-15)


def test_repair_reports_the_first_close_step_and_the_deepest_intrusion() -> None:
    """Oracle: the diagnostics describe the particle before the repair: step is the
    first close m (2 here, though step 3 is also close), depth the largest d_safe − |d|
    over steps and vehicles (step 3's 1.5 − 0.5 = 1.0 from vehicle 1, deeper than step
    2's 0.1 from vehicle 0)."""
    path = euler(ETA0, Z3, CURRENT)
    others = others_near(path, 2, np.array([0.0, 1.4]))
    others[1, 3] = path[3, :2] + np.array([0.3, 0.4])
    _, p, repair = repair_case(others)
    _, _, depth, step = run_repair(repair, Z3, p)
    assert step == 2 and depth == pytest.approx(1.0, abs=1e-12)


def test_a_repair_into_a_third_vehicle_is_flagged() -> None:
    """Oracle: the final check of Alg. 3: a waypoint moved out of vehicle 0's circle
    that lands within d_safe of vehicle 1 flags the particle. M = 2, the exact geometry
    of the last-step test: p² moves from (1.75, 0.25) to (1.75, −0.75); vehicle 1
    waits at (1.75, −2.25), 2.5 m from p² but 1.5 − ε from where it moves."""
    eps = 1e-3
    others = np.array([[[FAR, FAR], [FAR, -FAR], [1.75, 1.0]], [[-FAR, FAR]] * 3])
    others[1, 2] = [1.75, -2.25 + eps]
    z = np.array([1.0, 1.5, 0.0, 0.0])
    _, p, repair = repair_case(others, eta0=(0.0, 0.0, 0.0), current=(0.5, 0.25), margin=0.25)
    _, flag, _, step = run_repair(repair, z, p)
    assert (flag, step) == (1, 2)


# -- Alg. 2's per-candidate quantities (penultimate_function) -----------------------------


def horizon_one(
    u_max: float = 2.5,
    omega_max: float = 1.0,
    eta_d0: tuple[float, float, float] = (0.6, 0.3, 0.5),
    omega_d0: float = -0.15,
    psi_d1: float = 0.75,
) -> tuple[RHCProblem, np.ndarray, ProblemParameters]:
    """M = 1, exact in binary: η⁰ = (0, 0, 0.25), V̂_c = (0.5, −0.25), δt = 0.5,
    η_d(T) = (1, 0.875, psi_d1): Eq. 27's step is η_d(T) − p⁰ − δtV̂_c = (0.75, 1), of
    length 1.25, a speed of exactly 2.5; its turn |0.75 − 0.25|/δt exactly 1."""
    s = asymmetric_settings(horizon=1, dt=DT, u_min=0.25, u_max=u_max, omega_max=omega_max)
    problem = RHCProblem(s)
    params = ProblemParameters(
        eta0=np.array([0.0, 0.0, 0.25]),
        eta_d=np.array([eta_d0, [1.0, 0.875, psi_d1]]),
        u_d=np.array([0.7, 0.8]),
        omega_d=np.array([omega_d0]),
        current=np.array([0.5, -0.25]),
        others=np.zeros((0, 2, 2)),
    )
    return problem, problem.pack(params), params


def eq19(
    eta: np.ndarray, eta_d: np.ndarray, u_d: float, omega_d: float, c: np.ndarray
) -> list[float]:
    """Eq. 19 with Eq. 5's compensation, K_x = 0.2, K_ψ = 0.35 (tests.helpers.ASYMMETRIC):
    u = K_x x_e + u_d cos ψ_e − V̂_c·(cos ψ, sin ψ), ω = K_ψ ψ_e + ω_d, with Eq. 3's body
    frame error (x_e, ψ_e)."""
    dx, dy = eta_d[0] - eta[0], eta_d[1] - eta[1]
    x_e = math.cos(eta[2]) * dx + math.sin(eta[2]) * dy
    psi_e = math.remainder(eta_d[2] - eta[2], 2 * math.pi)
    u = 0.2 * x_e + u_d * math.cos(psi_e) - (c[0] * math.cos(eta[2]) + c[1] * math.sin(eta[2]))
    return [u, 0.35 * psi_e + omega_d]


@pytest.mark.parametrize(
    ("u_max", "omega_max", "violates"),
    [
        (2.5, above(1.0), True),  # the speed exactly at u_max fails Eq. 27
        (above(2.5), 1.0, True),  # the turn exactly at ω_max fails it
        (above(2.5), above(1.0), False),  # both one ulp inside: it holds
    ],
)
def test_eq27_fails_exactly_at_its_bounds(u_max: float, omega_max: float, violates: bool) -> None:
    """Oracle: Eq. 27 holds when the speed and the turn rate the last step needs are
    strictly below u_max and ω_max (``violates``: speed ≥ u_max or turn ≥ ω_max); here
    they are exactly 2.5 and 1 (see horizon_one). The weight is Eq. 26's
    exp(−|p⁰ − η_μ|²/2σ²), η_μ = η_d(T) − u_d(T)δt(cos, sin)ψ_d(T), σ = 0.7, times
    violation_weight = 0.25 when Eq. 27 fails; the options given are used."""
    problem, p, params = horizon_one(u_max, omega_max)
    options = SMCPSOOptions(kernel_sigma=0.7, violation_weight=0.25)
    out = np.asarray(penultimate_function(problem, options)(np.zeros(2), p)).ravel()
    np.testing.assert_array_equal(out[:3], params.eta0)
    assert (out[5], out[6]) == (2.5, 1.0)
    centre = np.array([1.0 - 0.4 * math.cos(0.75), 0.875 - 0.4 * math.sin(0.75)])
    kernel = math.exp(-0.5 * float(centre @ centre) / 0.49)
    assert out[7] == pytest.approx(kernel * (0.25 if violates else 1.0), rel=1e-13)


@pytest.mark.parametrize(
    ("eta_d0", "omega_d0", "clipped"),
    [
        ((20.0, 0.3, 0.5), 3.0, (2.5, 1.0)),  # far ahead, turning hard left: both upper
        ((-20.0, 0.3, 0.5), -3.0, (0.25, -1.0)),  # behind, turning right: both lower
        ((0.6, 0.3, 0.5), -0.15, None),  # inside the bounds: Eq. 19 itself
    ],
)
def test_the_last_input_is_eq19_clipped_to_each_bound(
    eta_d0: tuple[float, float, float], omega_d0: float, clipped: tuple[float, float] | None
) -> None:
    """Oracle: Alg. 2's last input is Eq. 19 at η^{M−1} (here η⁰, M = 1) against
    η_d^{M−1}, u_d^{M−1}, ω_d^{M−1}, clipped to [u_min, u_max] = [0.25, 2.5] and
    [−ω_max, ω_max] = [−1, 1] (asymmetric, so a swapped bound shows)."""
    problem, p, params = horizon_one(eta_d0=eta_d0, omega_d0=omega_d0)
    out = np.asarray(penultimate_function(problem)(np.zeros(2), p)).ravel()
    raw = eq19(params.eta0, params.eta_d[0], 0.7, omega_d0, params.current)
    if clipped is None:
        assert 0.25 < raw[0] < 2.5 and -1.0 < raw[1] < 1.0
        np.testing.assert_allclose(out[3:5], raw, rtol=0, atol=1e-15)
    else:
        np.testing.assert_array_equal(out[3:5], clipped)


def test_eq27_turn_is_wrapped_and_the_function_has_named_ports() -> None:
    """Oracle: the turn Eq. 27 needs is the wrapped heading change: from ψ = 0.25 to
    ψ_d(T) = 0.25 + 2π − 0.5 the vehicle turns 0.5 rad (rate 1), not 2π − 0.5; the
    function is ``smc_penultimate`` of named inputs z, p and output out (what the
    compiled driver and the keyword call use); the default options give σ = 0.5 and
    violation_weight 10⁻³ (the speed, 2.5 ≥ u_max = 2.5, fails Eq. 27)."""
    problem, p, _ = horizon_one(psi_d1=0.25 + 2 * math.pi - 0.5, omega_max=2.0)
    function = penultimate_function(problem)
    assert function.name() == "smc_penultimate"
    out = np.asarray(function(z=np.zeros(2), p=p)["out"]).ravel()
    assert out[6] == pytest.approx(1.0, abs=1e-12)
    psi_d = 0.25 + 2 * math.pi - 0.5
    centre = np.array([1.0 - 0.4 * math.cos(psi_d), 0.875 - 0.4 * math.sin(psi_d)])
    kernel = math.exp(-0.5 * float(centre @ centre) / 0.25)
    assert out[7] == pytest.approx(kernel * 1e-3, rel=1e-12)


def test_repair_of_the_last_waypoint_at_m3_by_hand() -> None:
    """Oracle: Alg. 3 at the last step of M = 3 (vehicle 1 close at step 3, 1.2 m away at
    −0.5 rad, nothing close before): only the segment p² → p³' is refitted:
    a = p³' − p² − δtV̂_c, ψ'_2 = ∠a (nearest ψ_2), u'_2 = |a|/δt, ω'_1 = (ψ'_2 − ψ_1)/δt,
    ω_2 and the rest kept; p¹, p² stay and |p³' − o| = 1.55."""
    path = euler(ETA0, Z3, CURRENT)
    o = path[3, :2] + 1.2 * np.array([math.cos(-0.5), math.sin(-0.5)])
    _, p, repair = repair_case(others_near_vehicle(path, 3, o - path[3, :2], 1))
    z_new, flag, depth, step = run_repair(repair, Z3, p)
    moved = path[3, :2] - (D_SAFE + MARGIN - 1.2) * (o - path[3, :2]) / 1.2
    a = moved - path[2, :2] - DT * CURRENT
    psi2 = path[2, 2] + math.remainder(math.atan2(a[1], a[0]) - path[2, 2], 2 * math.pi)
    expected = [Z3[0], Z3[1], np.hypot(*a) / DT, Z3[3], (psi2 - path[1, 2]) / DT, Z3[5]]
    np.testing.assert_allclose(z_new, expected, rtol=0, atol=1e-12)
    assert (flag, step) == (0, 3) and depth == pytest.approx(0.3, abs=1e-12)
    new_path = euler(ETA0, z_new, CURRENT)
    np.testing.assert_allclose(new_path[:3, :2], path[:3, :2], atol=1e-12)
    assert np.linalg.norm(new_path[3, :2] - o) == pytest.approx(D_SAFE + MARGIN, abs=1e-12)


def test_a_second_vehicle_on_the_moved_last_waypoint_uses_the_new_heading() -> None:
    """Oracle: two repairs of the last waypoint (M = 2) in vehicle order. The exact
    geometry of the last-step test with ω_1 = 0.5: vehicle 0 moves p² to
    q = (1.75, −0.75), ψ'_1 = atan2(−1, 0.75), so the heading at step 2 becomes
    ψ'_2 = ψ'_1 + δtω_1; vehicle 1 stands exactly on q, so Eq. 28 has no direction and
    q moves by d_safe + margin = 1.75 to the right of ψ'_2:
    q' = q − 1.75(−sin ψ'_2, cos ψ'_2); refit a = q' − p¹ − δtV̂_c, u'_1 = |a|/δt,
    ψ''_1 = ψ'_1 + wrap(∠a − ψ'_1), ω'_0 = ψ''_1/δt (wide bounds: u_max = 8, ω_max = 8)."""
    others = np.array(
        [[[FAR, FAR], [FAR, -FAR], [1.75, 1.0]], [[-FAR, FAR], [-FAR, FAR], [1.75, -0.75]]]
    )
    z = np.array([1.0, 1.5, 0.0, 0.5])
    _, p, repair = repair_case(
        others, eta0=(0.0, 0.0, 0.0), current=(0.5, 0.25), margin=0.25, u_max=8.0, omega_max=8.0
    )
    z_new, flag, _, step = run_repair(repair, z, p)
    psi1 = math.atan2(-1.0, 0.75)
    psi2 = psi1 + DT * 0.5
    q = np.array([1.75, -0.75]) - 1.75 * np.array([-math.sin(psi2), math.cos(psi2)])
    a = q - np.array([0.75, 0.125]) - DT * np.array([0.5, 0.25])
    psi1_new = psi1 + math.remainder(math.atan2(a[1], a[0]) - psi1, 2 * math.pi)
    expected = [1.0, np.hypot(*a) / DT, psi1_new / DT, 0.5]
    np.testing.assert_allclose(z_new, expected, rtol=0, atol=1e-12)
    assert step == 2
    assert flag == int(
        min(np.linalg.norm(q - others[0, 2]), np.linalg.norm(q - others[1, 2])) < D_SAFE
    )


@pytest.mark.parametrize("gap", [1e-12, above(1e-12)])
def test_the_direction_fallback_applies_up_to_1e_12(gap: float) -> None:
    """Oracle: the docstring's fallback is taken when |p^m − o^m| ≤ 10⁻¹² (the test is
    dist > 10⁻¹² for a direction): p² = (0, 0) exactly (η⁰ = (−1.75, −0.25), the
    last-step geometry), the other vehicle at (gap, 0). At gap = 10⁻¹² p² moves along
    −(−sin 0, cos 0) = (0, −1), to (0, −(1.75 − gap)); one ulp farther it moves away
    from the vehicle, along (−1, 0)."""
    others = np.array([[[FAR, FAR], [FAR, -FAR], [gap, 0.0]], [[-FAR, FAR]] * 3])
    z = np.array([1.0, 1.5, 0.0, 0.0])
    eta0 = (-1.75, -0.25, 0.0)
    _, p, repair = repair_case(
        others, eta0=eta0, current=(0.5, 0.25), margin=0.25, u_max=8.0, omega_max=8.0
    )
    z_new, flag, _, step = run_repair(repair, z, p)
    assert (flag, step) == (0, 2)
    new_path = euler(np.array(eta0), z_new, np.array([0.5, 0.25]))
    away = np.array([0.0, -1.0]) if gap == 1e-12 else np.array([-1.0, 0.0])
    np.testing.assert_allclose(new_path[2, :2], (1.75 - gap) * away, rtol=0, atol=1e-12)


def test_the_repair_function_has_its_documented_ports() -> None:
    """Oracle: the docstring's signature (z, p) → (z_repaired, flag, depth, step) as named
    ports of the Function ``collision_repair`` (the name the compiled library's symbol
    and lookups derive from), callable by keyword; flag is exactly 1 when unrepairable."""
    path = euler(ETA0, Z3, CURRENT)
    others = np.stack([np.full((4, 2), FAR), np.full((4, 2), -FAR)])
    others[0, 1] = path[1, :2]
    _, p, repair = repair_case(others)
    assert repair.name() == "collision_repair"  # type: ignore[attr-defined]
    out = repair(z=Z3, p=p)  # type: ignore[operator]
    assert sorted(out) == ["depth", "flag", "step", "z_repaired"]
    np.testing.assert_array_equal(np.asarray(out["z_repaired"]).ravel(), Z3)
    assert (float(out["flag"]), float(out["step"])) == (1.0, 1.0)
    assert float(out["depth"]) == D_SAFE


def test_the_refitted_heading_is_the_one_nearest_the_old_heading_of_its_step() -> None:
    """Oracle: fit's docstring: the refitted ψ'_{m−1} is ∠a taken nearest ψ_{m−1} (the
    heading of the refitted step), not ψ_{m−2}. M = 2, ψ_0 = 0, ω_0 = 0.4 → ψ_1 = 0.2;
    p² is pushed back to p¹ + 0.5(cos θ, sin θ) with θ = ψ_1 + π − 0.1: nearest ψ_1 the
    heading is ψ_1 + π − 0.1 (nearest ψ_0 it would wrap to ψ_1 − π − 0.1), so
    u'_1 = 0.5/δt = 1, ω'_0 = (0.2 + π − 0.1)/δt; wide bounds (ω_max = 10)."""
    z = np.array([1.0, 0.4, 0.4, -0.3])
    path = euler(np.zeros(3), z, np.zeros(2))
    theta = 0.2 + math.pi - 0.1
    target = path[1, :2] + 0.5 * np.array([math.cos(theta), math.sin(theta)])
    back = path[2, :2] - target  # p² − p²': |back| = d_safe + margin − distance
    distance = D_SAFE + MARGIN - float(np.linalg.norm(back))
    assert 0 < distance < D_SAFE
    others = np.array([[[FAR, FAR]] * 3, [[-FAR, FAR]] * 3])
    others[0, 2] = path[2, :2] + distance * back / np.linalg.norm(back)
    _, p, repair = repair_case(others, eta0=(0.0, 0.0, 0.0), current=(0.0, 0.0), omega_max=10.0)
    z_new, flag, _, step = run_repair(repair, z, p)
    assert (flag, step) == (0, 2)
    np.testing.assert_allclose(z_new, [1.0, 1.0, (0.2 + math.pi - 0.1) / DT, -0.3], atol=1e-12)


VORTEX_FORECAST = VortexConfig(
    circulation=20.0, core_radius=3.0, centre=(2.0, 3.0), drift=(0.1, 0.05)
)


def forecast_case(horizon: int, n_others: int, **changes: float) -> RHCProblem:
    config = ForecastConfig(kind="vortex", vortex=VORTEX_FORECAST)
    limits = {"dt": DT, "d_safe": D_SAFE, "u_max": 3.0, "omega_max": 3.0, **changes}
    return RHCProblem(
        asymmetric_settings(horizon=horizon, n_others=n_others, forecast=config, **limits)
    )


def forecast_params(
    problem: RHCProblem, others: np.ndarray, eta_d: np.ndarray | None = None
) -> ProblemParameters:
    M = problem.horizon
    assert problem.forecast is not None
    return ProblemParameters(
        eta0=np.array([0.1, -0.2, 0.3]),
        eta_d=np.zeros((M + 1, 3)) if eta_d is None else eta_d,
        u_d=np.linspace(0.5, 0.8, M + 1),
        omega_d=np.linspace(0.1, -0.15, M),
        current=np.array([0.02, -0.03]),
        others=others,
        time=np.array([4.0]),
        forecast=np.zeros(problem.forecast.n_params),
    )


def test_with_a_forecast_the_repair_drifts_each_segment_by_its_own_start() -> None:
    """Oracle: with a forecast the drift of a refitted segment is the predicted current at
    its own start waypoint p^{m−1} (the module docstring), so the first refitted
    segment p¹ → p²' lands exactly on Eq. 28's point in the forecast rollout (which
    samples the vortex at p¹): M = 2, the other vehicle 1.4 m from p² at 2 rad; p¹ is
    kept and |p²' − o| = d_safe + margin to rounding."""
    problem = forecast_case(2, 2)
    z = np.array([1.2, 0.9, 0.4, -0.3])
    far = np.array([[[FAR, FAR]] * 3, [[-FAR, FAR]] * 3])
    path = problem.trajectory(z, problem.pack(forecast_params(problem, far)))
    o = path[2, :2] + 1.4 * np.array([math.cos(2.0), math.sin(2.0)])
    others = far.copy()
    others[0, 2] = o
    p = problem.pack(forecast_params(problem, others))
    z_new, flag, _, step = run_repair(collision_repair_function(problem, MARGIN), z, p)
    assert (flag, step) == (0, 2)
    new_path = problem.trajectory(z_new, p)
    np.testing.assert_allclose(new_path[1, :2], path[1, :2], rtol=0, atol=1e-12)
    assert np.linalg.norm(new_path[2, :2] - o) == pytest.approx(D_SAFE + MARGIN, abs=1e-12)


def test_with_a_forecast_eq27_and_eq19_use_the_current_at_the_last_step() -> None:
    """Oracle: Alg. 2's quantities at M = 2 with a vortex forecast: V̂ at step M−1 = 1 is
    the vortex (written out in tests.test_forecast) at p¹, t₀ + δt, plus ĉ, not the one
    at p⁰: need_speed = |η_d(T) − p¹ − δtV̂|/δt and Eq. 19's compensation
    u = K_x x_e + u_d cos ψ_e − V̂·(cos ψ_1, sin ψ_1), ω = K_ψ ψ_e + ω_d (inside the
    bounds here)."""
    from tests.test_forecast import vortex_velocity

    problem = forecast_case(2, 0, u_max=20.0, omega_max=5.0)
    eta_d = np.array([[0.4, 0.1, 0.2], [4.9, 0.3, 0.6], [1.6, 0.5, 0.9]])
    params = forecast_params(problem, np.zeros((0, 3, 2)), eta_d)
    p = problem.pack(params)
    z = np.array([1.2, 0.9, 0.4, -0.3])
    eta1 = problem.trajectory(z, p)[1]
    v = vortex_velocity(eta1[:2], 4.0 + DT, VORTEX_FORECAST) + params.current
    out = np.asarray(penultimate_function(problem)(z, p)).ravel()
    np.testing.assert_allclose(out[:3], eta1, rtol=0, atol=1e-12)
    speed = np.linalg.norm(eta_d[2, :2] - eta1[:2] - DT * v) / DT
    assert out[5] == pytest.approx(speed, abs=1e-12)
    raw = eq19(eta1, eta_d[1], params.u_d[1], params.omega_d[1], v)
    assert 0.25 < raw[0] < 20.0 and abs(raw[1]) < 5.0
    np.testing.assert_allclose(out[3:5], raw, rtol=0, atol=1e-12)
