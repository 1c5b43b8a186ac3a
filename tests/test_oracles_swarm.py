"""Independent oracles for the swarm backends' shared machinery (``solvers/swarm.py``).

Reuses the tiny M = 1 problem of ``tests/test_oracles_internals.py`` (its Eq. 10 cost
``hand_cost`` written out by hand, PSO_PARAMS, X0): the repair tally against counts
placed by hand, the result's counts (iterations = L, evaluations = (L + 1)·particles),
its status on a non-finite cost, the warm start clipped by hand, particle costs by hand,
the initial-swarm statistics by hand, the diagnostics history and the fleet path against
the hand cost, and the messages naming each refused C argument.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
import types
from collections.abc import Callable

import casadi as ca
import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.config.options import PSOOptions
from rhc_toolbox.control.codegen import find_compiler
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import (
    DEPTH_BINS,
    REPAIR_STATS,
    STEP_BINS,
    FleetJob,
    RepairStats,
    SolveStatus,
)
from rhc_toolbox.solvers.swarm import Clock, CompiledFleet, CompiledSwarm, RepairTally, run_swarm
from tests.helpers import hand_pso_generation
from tests.test_oracles_internals import DT, PSO_OPTIONS, PSO_PARAMS, X0, hand_cost, settings

B, S = DEPTH_BINS, STEP_BINS
T, F = True, False


def test_repair_tally_counts_and_kept_best_by_hand() -> None:
    """Oracle: the ``rhc_tally`` layout (base.RepairStats: [attempted, applied,
    attempted/applied by depth bin, attempted/applied by step bin, best_repaired,
    best Δu⁰, best Δω⁰]) filled by hand. Depth bins are right-closed on the edges
    (0.01, 0.02, 0.05, …, 0.8): 0.05 → bin 3, 0.01 → bin 1, 0 → bin 0, 0.9 → bin 7;
    steps m = 1..7 → bin m−1, m ≥ 8 → bin 7. Two evaluations accumulate; a personal best
    that moves takes the latest evaluation's mark and Δ; an evaluation without repairs
    (``clear``) unmarks everyone."""
    assert (B, S, REPAIR_STATS) == (8, 8, 37)
    t = RepairTally(4)
    delta1 = np.array([[0.1, -0.2], [0.3, 0.0], [-0.5, 0.25]])
    t.record(
        np.array([T, F, T, T]), delta1, np.array([0.05, 0.0, 0.9]),
        np.array([1.0, 9.0, 3.0]), np.array([T, F, T]),
    )  # fmt: skip
    t.keep(np.array([T, T, F, F]))  # particle 0 kept repaired (0.1, −0.2), 1 not
    t.record(
        np.array([F, T, F, F]), np.array([[0.7, -0.1]]), np.array([0.01]),
        np.array([8.0]), np.array([F]),
    )  # fmt: skip
    t.keep(np.array([F, T, F, T]))  # particle 1 kept repaired (0.7, −0.1), 3 not
    expected = np.zeros(REPAIR_STATS)
    expected[:2] = [4, 2]
    expected[2 + np.array([3, 0, 7, 1])] = 1  # attempted by depth
    expected[2 + B + np.array([3, 7])] = 1  # applied by depth
    expected[2 + 2 * B + np.array([0, 7, 2])] = [1, 2, 1]  # attempted by step
    expected[2 + 2 * B + S + np.array([0, 2])] = 1  # applied by step
    for g, last in [(1, [1, 0.7, -0.1]), (0, [1, 0.1, -0.2]), (3, [0, np.nan, np.nan]),
                    (2, [0, np.nan, np.nan])]:  # fmt: skip
        t.best(g)
        expected[-3:] = last
        np.testing.assert_array_equal(t.values(), expected)
    stats = RepairStats.from_values(t.values())
    assert (stats.attempted, stats.applied, stats.best_repaired) == (4, 2, False)
    np.testing.assert_array_equal(stats.attempted_by_step, [1, 0, 1, 0, 0, 0, 0, 2])
    np.testing.assert_array_equal(stats.applied_by_depth, [0, 0, 0, 1, 0, 0, 0, 1])
    values = t.values()
    values[:] = -1.0  # a copy: the tally is unchanged
    assert t.values()[0] == 4
    t.clear()
    t.keep(np.array([T, F, F, F]))  # particle 0 moves to an evaluation without repairs
    t.best(0)
    np.testing.assert_array_equal(t.values()[-3:], [0, np.nan, np.nan])
    t.best(1)
    np.testing.assert_array_equal(t.values()[-3:], [1, 0.7, -0.1])


# -- run_swarm with a scripted objective -----------------------------------------------------

LOWER, UPPER = np.array([0.0, -0.9]), np.array([2.0, 0.9])
X_START = np.array([[2.0, 0.0], [1.0, 0.5], [0.5, -0.5], [1.5, 0.25]])


def test_run_swarm_history_best_and_tally_for_scripted_costs() -> None:
    """Oracle: an objective whose costs are scripted per call, whatever the particles:
    call 0 [5, 4, 6, 7], call 1 [3, 9, 9, 9], call 2 [9, 9, 9, 2.5], call 3 [9, 4, 9, 2.5].
    A personal best moves only on a strictly lower cost, so by hand: history (best after
    each call) = [4, 3, 2.5, 2.5]; the best is particle 3's position at call 2 (its equal
    cost at call 3 does not move it); L_max + 1 = 4 calls, 4·4 = 16 evaluations. Repairs
    recorded at call 0 (particles 0, 1, both applied) and call 2 (particle 3, not
    applied); the returned best came out of call 2's repair, Δ = (0.5, 0.6)."""
    script = [[5, 4, 6, 7], [3, 9, 9, 9], [9, 9, 9, 2.5], [9, 4, 9, 2.5]]
    seen: list[np.ndarray] = []
    tally = RepairTally(4)

    def objective(Z: np.ndarray) -> np.ndarray:
        call = len(seen)
        seen.append(Z.copy())
        if call == 0:
            tally.record(
                np.array([T, T, F, F]), np.array([[0.1, 0.2], [0.3, 0.4]]), np.zeros(2),
                np.ones(2), np.array([T, T]),
            )  # fmt: skip
        elif call == 2:
            tally.record(
                np.array([F, F, F, T]), np.array([[0.5, 0.6]]), np.array([0.3]),
                np.array([2.0]), np.array([F]),
            )  # fmt: skip
        else:
            tally.clear()
        return np.array(script[call], dtype=float)

    history = np.full(4, -1.0)
    options = PSOOptions(particles=4, generations=3, c1=1.5, c2=2.5)
    out = run_swarm(
        objective, X_START.copy(), LOWER, UPPER, options, np.random.default_rng(4),
        history=history, tally=tally,
    )  # fmt: skip
    assert len(seen) == 4
    np.testing.assert_array_equal(history, [4, 3, 2.5, 2.5])
    np.testing.assert_array_equal(out.best, seen[2][3])
    assert out.best_cost == 2.5
    assert (out.generations, out.evaluations) == (3, 16)
    np.testing.assert_array_equal(seen[0], X_START)
    v = tally.values()
    assert v[0] == 3 and v[1] == 2
    np.testing.assert_array_equal(v[-3:], [1, 0.5, 0.6])


def test_run_swarm_nan_cost_counts_as_infinite() -> None:
    """Oracle: a NaN cost is +∞ (run_swarm's docstring): a particle that is NaN from the
    start never becomes the best, and a NaN later never replaces a personal best."""
    script = [[np.nan, 4, np.nan, 7], [np.nan, np.nan, np.nan, 3]]

    def objective(Z: np.ndarray) -> np.ndarray:
        objective.calls += 1  # type: ignore[attr-defined]
        return np.array(script[objective.calls - 1])  # type: ignore[attr-defined]

    objective.calls = 0  # type: ignore[attr-defined]
    history = np.zeros(2)
    options = PSOOptions(particles=4, generations=1)
    out = run_swarm(
        objective, X_START.copy(), LOWER, UPPER, options, np.random.default_rng(1),
        history=history,
    )  # fmt: skip
    np.testing.assert_array_equal(history, [4, 3])
    assert out.best_cost == 3


def hand_moves(X: np.ndarray, g: int, randoms: np.ndarray, c1: float, c2: float) -> np.ndarray:
    """Eq. 13 by hand for a swarm whose personal bests never move (constant costs, so
    y = x⁰ and the global best is particle ``g``'s start): w_l = 0.9 − 0.5·l/L_max, each
    generation by :func:`tests.helpers.hand_pso_generation`."""
    L = randoms.shape[0]
    Y, X, V = X.copy(), X.copy(), np.zeros_like(X)
    for gen in range(L):
        hand_pso_generation(X, V, Y, g, randoms[gen], 0.9 - 0.5 * gen / L, (c1, c2), (LOWER, UPPER))
    return X


def constant(costs: list[float]) -> Callable[[np.ndarray], np.ndarray]:
    return lambda Z: np.array(costs)


def test_run_swarm_draws_r1_r2_per_generation_from_rng() -> None:
    """Oracle: :func:`hand_moves` with R1, R2 = ``rng.random((2, n, d))`` drawn once per
    generation in order (the documented contract), three generations, c1 ≠ c2."""
    options = PSOOptions(particles=4, generations=3, c1=1.5, c2=2.5)
    randoms = np.random.default_rng(11).random((3, 2, 4, 2))
    X = X_START.copy()
    run_swarm(constant([3, 1, 2, 4]), X, LOWER, UPPER, options, np.random.default_rng(11))
    np.testing.assert_allclose(X, hand_moves(X_START, 1, randoms, 1.5, 2.5), atol=1e-12)


def test_run_swarm_keeps_a_component_that_lands_exactly_on_the_lower_bound() -> None:
    """Oracle: :func:`hand_moves`: particle 1's u moves by c2·R2·(0.5 − 1) = −1 (c2 = 2,
    R2 = 1, within the clamp 0.5·2 = 1) onto u_min = 0 exactly: kept with its velocity
    (the next inertia step pushes it out and it is reflected), not reflected at once."""
    options = PSOOptions(particles=4, generations=2, c1=1.5, c2=2.0)
    randoms = np.full((2, 2, 4, 2), 0.25)
    randoms[0, 1, 1, 0] = 1.0
    X = X_START.copy()
    run_swarm(constant([4, 3, 1, 2]), X, LOWER, UPPER, options, np.random.default_rng(0),
              randoms=randoms)  # fmt: skip
    expected = hand_moves(X_START, 2, randoms, 1.5, 2.0)
    np.testing.assert_allclose(X, expected, atol=1e-12)
    # by hand: gen 0 u = 0 (kept, v = −1); gen 1 v = 0.65·(−1) + 1.5·0.25·1 + 2·0.25·0.5
    assert expected[1, 0] == 0.0


# -- the backends on the M = 1 problem of test_oracles_internals ---------------------------

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
PATHS = [pytest.param(True, marks=needs_cc, id="compiled"), pytest.param(False, id="vm")]


def pso(compiled: bool, **changes: object) -> solvers.swarm.SwarmBackend:
    backend = solvers.make("pso", RHCProblem(settings(1)), compiled=compiled,
                           **{**PSO_OPTIONS, **changes})  # fmt: skip
    assert backend.compiled is compiled
    return backend


def initial_by_hand(seed: int, n: int = 4) -> np.ndarray:
    """The uniform initial swarm: lower + (upper − lower)·U, U = rng.random((n, 2)), the
    first draw of a solve's generator (u ∈ [0, 2], ω ∈ [−0.9, 0.9])."""
    return LOWER + (UPPER - LOWER) * np.random.default_rng(seed).random((n, 2))


@pytest.mark.parametrize("compiled", PATHS)
def test_solve_counts_cost_history_and_initial_swarm_by_hand(compiled: bool) -> None:
    """Oracle: the result a user reads. iterations = L = 3, evaluations = (L + 1)·n = 16,
    cost = the hand Eq. 10 cost of the returned inputs, SUCCESS. Diagnostics: L + 1 = 4
    best costs, the first the smallest hand cost of the initial swarm drawn by hand,
    non-increasing, the last the result's cost; the initial swarm's statistics by hand
    (M = 1 from the origin heading +x without current: x¹ = δt·u⁰, y¹ = 0, so the terminal
    spread is δt·std(u⁰)); no other vehicles: no close step, slack +∞, no repair stats."""
    backend = pso(compiled)
    result = backend.solve(PSO_PARAMS, rng=np.random.default_rng(2), diagnostics=True)
    assert (result.iterations, result.evaluations) == (3, 16)
    assert result.status is SolveStatus.SUCCESS
    assert result.inputs.shape == (1, 2)
    assert result.cost == pytest.approx(hand_cost(result.z), rel=1e-12)
    d = result.diagnostics
    assert d is not None and d.history.shape == (4,)
    start = initial_by_hand(2)
    assert d.history[0] == pytest.approx(min(hand_cost(x) for x in start), rel=1e-12)
    assert np.all(np.diff(d.history) <= 0)
    assert d.history[-1] == pytest.approx(result.cost, rel=1e-12)
    assert d.initial is not None
    assert d.initial.terminal_position_std == pytest.approx(DT * start[:, 0].std(), rel=1e-12)
    assert d.initial.u0_std == pytest.approx(start[:, 0].std(), rel=1e-12)
    assert d.initial.omega0_std == pytest.approx(start[:, 1].std(), rel=1e-12)
    assert d.initial.close_share == 0.0
    assert (d.close_steps, d.slack, d.repair) == (0, math.inf, None)
    plain = backend.solve(PSO_PARAMS, rng=np.random.default_rng(2))
    assert plain.diagnostics is None
    np.testing.assert_array_equal(plain.inputs, result.inputs)  # diagnostics change nothing


@pytest.mark.parametrize("compiled", PATHS)
def test_a_non_finite_cost_is_a_numerical_error(compiled: bool) -> None:
    """Oracle: a NaN start position makes every cost NaN (Eq. 1 propagates it): the status
    is NUMERICAL_ERROR, not SUCCESS."""
    params = dataclasses.replace(PSO_PARAMS, eta0=np.array([np.nan, 0.0, 0.0]))
    result = pso(compiled).solve(params, rng=np.random.default_rng(0))
    assert not np.isfinite(result.cost)
    assert result.status is SolveStatus.NUMERICAL_ERROR


@pytest.mark.parametrize("compiled", PATHS)
def test_the_warm_start_is_clipped_and_kept(compiled: bool) -> None:
    """Oracle: the warm start (3, 0) lies above u_max = 2; clipped it is (2, 0), the hand
    cost's minimum on the box, so a warm-started solve returns exactly (2, 0) (the best is
    never lost). With warm starts off it is ignored (and yet checked for shape)."""
    backend = pso(compiled, warm_start=True)
    result = backend.solve(PSO_PARAMS, np.array([3.0, 0.0]), np.random.default_rng(6))
    np.testing.assert_array_equal(result.z, [2.0, 0.0])
    assert result.cost == pytest.approx(hand_cost(np.array([2.0, 0.0])), rel=1e-12)
    np.testing.assert_array_equal(backend._warm([3.0, -5.0]), [2.0, -0.9])
    cold = pso(compiled)
    assert cold._warm(np.array([3.0, 0.0])) is None
    with pytest.raises(ValueError, match=r"^PSOSolver\.solve: warm_start: .*shape"):
        cold._warm(np.zeros(3))
    with pytest.raises(ValueError, match=r"^PSOSolver\.solve: warm_start: "):
        cold.solve(PSO_PARAMS, np.zeros(3), np.random.default_rng(6))


@needs_cc
def test_compiled_start_draws_the_swarm_then_the_seed() -> None:
    """Oracle: compiled_start's documented order of draws: the uniform initial swarm by
    hand (warm start, if given, as particle 0), then the driver's seed
    ``rng.integers(2**63)``."""
    backend = pso(True)
    p = backend.problem.pack(PSO_PARAMS)
    X, seed = backend.compiled_start(
        PSO_PARAMS, p, np.array([1.5, 0.5]), np.random.default_rng(9), Clock()
    )
    rng = np.random.default_rng(9)
    expected = LOWER + (UPPER - LOWER) * rng.random((4, 2))
    expected[0] = [1.5, 0.5]
    assert X is not None
    np.testing.assert_array_equal(X, expected)
    assert seed == int(rng.integers(2**63))


@pytest.mark.parametrize("compiled", PATHS)
def test_particle_costs_are_the_hand_costs_of_a_copy(compiled: bool) -> None:
    """Oracle: the hand Eq. 10 cost of each particle; the input is never modified and
    integer particles are accepted (converted); no particles give no costs; a wrong shape
    is refused naming the call and the argument. On the VM path a NaN cost is +∞."""
    backend = pso(compiled)
    p = backend.problem.pack(PSO_PARAMS)
    X = np.array([[2, 0], [1, 1], [0, -1], [1, 0]])
    costs, Z = backend.particle_costs(X, p)
    np.testing.assert_allclose(costs, [hand_cost(x) for x in X.astype(float)], rtol=1e-12)
    np.testing.assert_array_equal(Z, X)
    assert Z.dtype == np.float64 and costs.shape == (4,)
    np.testing.assert_array_equal(X, [[2, 0], [1, 1], [0, -1], [1, 0]])
    none, Z0 = backend.particle_costs(np.zeros((0, 2)), p)
    assert none.shape == (0,) and Z0.shape == (0, 2)
    with pytest.raises(ValueError, match=r"^PSOSolver\.particle_costs: X: "):
        backend.particle_costs(np.zeros((4, 3)), p)
    with pytest.raises(ValueError, match=r"^PSOSolver\.particle_costs: p: "):
        backend.particle_costs(X0, p[:-1])
    if compiled:
        three, _ = backend.particle_costs(X0[:3], p)  # any n in the driver
        np.testing.assert_allclose(three, [hand_cost(x) for x in X0[:3]], rtol=1e-12)
    else:
        bad = X0.copy()
        bad[2, 0] = np.nan
        nan_costs, _ = backend.particle_costs(bad, p)
        assert nan_costs[2] == np.inf
        assert np.isfinite(nan_costs[[0, 1, 3]]).all()


# -- an other vehicle: the collision check, Alg. 3's repair, the initial swarm ------------

OTHER = np.array([2.5, 0.0])
SWARM_M2 = np.array([[2, 2, 0, 0], [0, 0, 0, 0], [1, 1, 0.5, 0.5], [2, 1, 0, 0]], dtype=float)
"""Rows [u⁰, u¹, ω⁰, ω¹] at M = 2, δt = 0.5, from the origin heading +x without current:
p¹ = (δt·u⁰, 0), p² = p¹ + δt·u¹(cos δtω⁰, sin δtω⁰). With another vehicle parked at
(2.5, 0) and d_safe = 1.4: particle 0 reaches (2, 0) (0.5 m away) and particle 3
(1.5, 0) (1 m away) at m = 2, both close; particles 1 (at the origin, 2.5 m) and 2
(≈ (0.98, 0.12), ≈ 1.52 m) never are."""


def params_m2() -> ProblemParameters:
    return ProblemParameters(
        eta0=np.zeros(3), eta_d=np.array([[1.0, 0.0, 0.0], [1.5, 0.0, 0.0], [2.0, 0.0, 0.0]]),
        u_d=np.full(3, 1.0), omega_d=np.zeros(2), current=np.zeros(2),
        others=np.tile(OTHER, (1, 3, 1)),
    )  # fmt: skip


def close_by_hand(Z: np.ndarray) -> np.ndarray:
    """Whether each particle comes closer than d_safe = 1.4 to OTHER at m = 1 or 2."""
    out = []
    for u0, u1, w0, _ in Z:
        p1 = np.array([DT * u0, 0.0])
        p2 = p1 + DT * u1 * np.array([math.cos(DT * w0), math.sin(DT * w0)])
        out.append(min(np.hypot(*(p1 - OTHER)), np.hypot(*(p2 - OTHER))) < 1.4)
    return np.array(out)


def smc_vm(**changes: object) -> solvers.swarm.SwarmBackend:
    problem = RHCProblem(settings(2, n_others=1))
    return solvers.make("smc-pso", problem, compiled=False, particles=4, generations=2,
                        candidates=8, **changes)  # fmt: skip


def test_initial_swarm_statistics_by_hand_with_another_vehicle() -> None:
    """Oracle: :data:`SWARM_M2` by hand: terminal spread √(var x² + var y²) of the p²
    above, std of u⁰ (column 0) and of ω⁰ (column M = 2, not 1), close share 2/4."""
    backend = smc_vm()
    p = backend.problem.pack(params_m2())
    assert close_by_hand(SWARM_M2).tolist() == [T, F, F, T]
    stats = backend.initial_swarm(SWARM_M2, p)
    ends = np.array([[2.0, 0.0], [0.0, 0.0],
                     [0.5 + 0.5 * math.cos(0.25), 0.5 * math.sin(0.25)], [1.5, 0.0]])  # fmt: skip
    spread = math.sqrt(ends[:, 0].var() + ends[:, 1].var())
    assert stats.terminal_position_std == pytest.approx(spread, rel=1e-12)
    assert stats.u0_std == pytest.approx(np.std([2, 0, 1, 2]), rel=1e-12)
    assert stats.omega0_std == pytest.approx(np.std([0, 0, 0.5, 0]), rel=1e-12)
    assert stats.close_share == 0.5


def test_the_collision_check_repairs_only_the_close_particles() -> None:
    """Oracle: Mode.REPAIR_COLLIDING (Alg. 3 on the particles with a close step): of
    :data:`SWARM_M2` only particles 0 and 3 (close by hand) are sent to the repair, the
    others come back unchanged; each cost is the shared cost of the particle as returned;
    the tally counts 2 attempts, as applied those with no close step left (by hand), and
    keeps each repaired particle's change of (u⁰, ω⁰) = columns (0, M). The check and the
    repair are timed as ``collision_check`` and ``repair``. Without repair (or with no
    close particle) nothing changes and no repair time is recorded."""
    backend = smc_vm()
    problem, p = backend.problem, backend.problem.pack(params_m2())
    X = SWARM_M2.copy()
    clock, tally = Clock(), RepairTally(4)
    J = backend.objective(X, p, clock, tally)
    np.testing.assert_array_equal(X[[1, 2]], SWARM_M2[[1, 2]])
    assert not np.array_equal(X[0], SWARM_M2[0]) and not np.array_equal(X[3], SWARM_M2[3])
    np.testing.assert_allclose(J, [problem.evaluate_cost(z, p) for z in X], rtol=1e-12)
    assert set(clock) == {"collision_check", "repair"}
    values = tally.values()
    assert values[0] == 2
    assert values[1] == (~close_by_hand(X[[0, 3]])).sum()
    tally.keep(np.ones(4, dtype=bool))
    for g in (0, 3):
        tally.best(g)
        change = X[g, [0, 2]] - SWARM_M2[g, [0, 2]]
        np.testing.assert_allclose(tally.values()[-3:], [1, *change], rtol=0, atol=1e-15)
    tally.best(1)
    assert tally.values()[-3] == 0
    far = SWARM_M2[[1, 2, 1, 2]].copy()
    clock = Clock()
    J = backend.objective(far, p, clock, RepairTally(4))
    np.testing.assert_array_equal(far, SWARM_M2[[1, 2, 1, 2]])
    assert set(clock) == {"collision_check"}
    np.testing.assert_allclose(J, [problem.evaluate_cost(z, p) for z in far], rtol=1e-12)
    off = smc_vm(repair=False)
    X = SWARM_M2.copy()
    clock = Clock()
    J = off.objective(X, p, clock)
    np.testing.assert_array_equal(X, SWARM_M2)
    assert set(clock) == {"collision_check"}
    np.testing.assert_allclose(J, [problem.evaluate_cost(z, p) for z in X], rtol=1e-12)


def test_a_vm_solve_with_repairs_reports_consistent_repair_statistics() -> None:
    """Oracle: RepairStats' definitions: attempts ≤ particles·(L + 1) = 12 evaluations,
    applied ≤ attempted, the depth and step bins each add up to the totals; the best's
    change NaN exactly when it was not repaired. The other vehicle sits on the desired
    path (1.5, 0) so that repairs happen. The component times add up to the wall time."""
    params = dataclasses.replace(params_m2(), others=np.tile([1.5, 0.0], (1, 3, 1)))
    backend = smc_vm()
    result = backend.solve(params, rng=np.random.default_rng(3), diagnostics=True)
    assert (result.iterations, result.evaluations) == (2, 12)
    assert result.diagnostics is not None and result.diagnostics.history.shape == (3,)
    stats = result.diagnostics.repair
    assert stats is not None
    assert 0 < stats.attempted <= 12 and 0 <= stats.applied <= stats.attempted
    for by_depth, by_step, total in [
        (stats.attempted_by_depth, stats.attempted_by_step, stats.attempted),
        (stats.applied_by_depth, stats.applied_by_step, stats.applied),
    ]:
        assert by_depth.sum() == total and by_step.sum() == total
    assert math.isnan(stats.best_du0) is (not stats.best_repaired)
    assert result.cost == pytest.approx(
        backend.problem.evaluate_cost(result.z, backend.problem.pack(params))
    )
    assert "collision_check" in result.components_ms and "repair" in result.components_ms
    assert sum(result.components_ms.values()) == pytest.approx(1e3 * result.wall_time_s)
    assert all(v >= 0 for v in result.components_ms.values())
    off = smc_vm(repair=False).solve(params, rng=np.random.default_rng(3), diagnostics=True)
    assert off.diagnostics is not None and off.diagnostics.repair is None


# -- timing and the result -----------------------------------------------------------------


def test_result_components_counts_and_status_from_hand_values() -> None:
    """Oracle: ``_result``'s docstring with hand numbers: component times in ms
    (2 ms, 3 ms), ``optimisation`` the rest of the 10 ms wall time (5 ms); no components
    without timings; evaluations (L + 1)·particles = 16 unless given; iterations L = 3;
    a non-finite cost (±∞, NaN) is a NUMERICAL_ERROR."""
    backend = pso(False)
    inputs = np.array([[1.0, 0.0]])
    r = backend._result(inputs, 1.5, 0.01, Clock(repair=0.002, collision_check=0.003))
    assert isinstance(r.components_ms, types.MappingProxyType)
    assert dict(r.components_ms) == pytest.approx(
        {"repair": 2.0, "collision_check": 3.0, "optimisation": 5.0}, rel=1e-12
    )
    assert (r.iterations, r.evaluations, r.wall_time_s, r.cost) == (3, 16, 0.01, 1.5)
    assert r.status is SolveStatus.SUCCESS and r.diagnostics is None
    np.testing.assert_array_equal(r.inputs, inputs)
    empty = backend._result(inputs, 1.5, 0.01, Clock(), evaluations=7)
    assert dict(empty.components_ms) == {} and empty.evaluations == 7
    for bad in (math.inf, -math.inf, math.nan):
        assert backend._result(inputs, bad, 0.01, Clock()).status is SolveStatus.NUMERICAL_ERROR


def backend_of(name: str, compiled: bool, n_others: int = 1, **changes: object):
    problem = RHCProblem(settings(2, n_others=n_others))
    return solvers.make(name, problem, compiled=compiled, particles=4, generations=2, **changes)


@pytest.mark.parametrize(
    ("name", "changes", "n_others", "expected"),
    [
        ("pso", {}, 1, {}),
        ("rhpso", {}, 1, {"repair": 2.5}),
        ("rhpso", {"heading_repair": False}, 1, {}),
        ("smc-pso", {"candidates": 8}, 1,
         {"collision_check": 1.25, "repair": 2.5, "initialisation": 4.125}),
        ("smc-pso", {"candidates": 8}, 0, {"collision_check": 1.25, "initialisation": 4.125}),
        ("smc-pso", {"candidates": 8, "repair": False}, 1,
         {"collision_check": 1.25, "initialisation": 4.125}),
    ],
)  # fmt: skip
def test_driver_times_go_to_the_components_the_mode_has(
    name: str, changes: dict[str, object], n_others: int, expected: dict[str, float]
) -> None:
    """Oracle: the driver's seconds [check 0.25, repair 0.5, initialisation 0.125] added
    to a clock already holding 1 s of check, 2 s of repair and 4 s of initialisation: the
    check only where the swarm checks collisions (smc-pso), the repair only where it
    repairs (rhpso's heading repair, smc-pso's Alg. 3 with another vehicle), the
    initialisation only for Alg. 2."""
    backend = backend_of(name, False, n_others, **changes)
    clock = Clock(collision_check=1.0, repair=2.0, initialisation=4.0)
    backend._add_driver_times(clock, np.array([0.25, 0.5, 0.125]))
    base = {"collision_check": 1.0, "repair": 2.0, "initialisation": 4.0}
    assert dict(clock) == {**base, **expected}
    short = Clock()
    backend._add_driver_times(short, np.array([0.25, 0.5]))  # two values: no initialisation
    assert "initialisation" not in short


def test_rhpso_repairs_every_particle_before_its_cost() -> None:
    """Oracle: Mode.REPAIR_ALL: with the heading repair every particle is replaced by its
    repair and costed as repaired (the shared cost of the returned rows), timed as
    ``repair``; without it the particles and their costs are the given ones."""
    backend = backend_of("rhpso", False)
    problem = backend.problem
    p = problem.pack(params_m2())
    X = SWARM_M2.copy()
    clock = Clock()
    J = backend.objective(X, p, clock)
    assert not np.array_equal(X, SWARM_M2) and set(clock) == {"repair"}
    np.testing.assert_allclose(J, [problem.evaluate_cost(z, p) for z in X], rtol=1e-12)
    off = backend_of("rhpso", False, heading_repair=False)
    X = SWARM_M2.copy()
    clock = Clock()
    J = off.objective(X, p, clock)
    np.testing.assert_array_equal(X, SWARM_M2)
    assert set(clock) == set()
    np.testing.assert_allclose(J, [problem.evaluate_cost(z, p) for z in X], rtol=1e-12)


# -- the C fronts refuse what C must not see, naming the call and the argument ------------


def driver_args(backend: solvers.swarm.SwarmBackend, n: int = 4) -> dict[str, object]:
    problem, L = backend.problem, backend.options.generations
    return {
        "X": X0[:n].copy(), "p": problem.pack(PSO_PARAMS), "lower": problem.lower.copy(),
        "upper": problem.upper.copy(), "options": backend.options, "seed": 1,
        "use_repair": False, "randoms": np.full((L, 2, n, 2), 0.5),
        "history": np.zeros(L + 1 + REPAIR_STATS),
    }  # fmt: skip


def read_only(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a.flags.writeable = False
    return a


@needs_cc
@pytest.mark.parametrize(
    ("name", "shape", "writable"),
    [("X", "(any, 2)", True), ("p", None, False), ("lower", "(2,)", False),
     ("upper", "(2,)", False), ("randoms", "(3, 2, 4, 2)", False),
     ("history", f"({3 + 1 + REPAIR_STATS},)", True)],
)  # fmt: skip
def test_compiled_swarm_run_refuses_each_argument_by_name(
    name: str, shape: str | None, writable: bool
) -> None:
    """Oracle: cbuffers.checked's message ``CompiledSwarm.run: <name>: expected a
    C-contiguous[, writeable] float64 array of shape <shape>`` for a float32 array, and
    ``read-only`` for a read-only buffer that C writes; a correct call runs and reports
    L = 3 generations and (L + 1)·n = 16 evaluations."""
    backend = pso(True)
    assert backend.driver is not None
    args = driver_args(backend)
    outcome, seconds = backend.driver.run(**args)  # type: ignore[arg-type]
    assert (outcome.generations, outcome.evaluations) == (3, 16)
    assert outcome.best_cost == pytest.approx(hand_cost(outcome.best), rel=1e-12)
    np.testing.assert_array_equal(seconds, [0.0, 0.0])  # no check, no repair in pso
    good = args[name]
    assert isinstance(good, np.ndarray)
    kind = "C-contiguous, writeable" if writable else "C-contiguous"
    expected = f"{kind} float64 array of shape {shape or f'({good.size},)'}"
    with pytest.raises(
        ValueError, match=rf"^CompiledSwarm\.run: {name}: expected a {re.escape(expected)}"
    ):
        backend.driver.run(**{**args, name: good.astype(np.float32)})  # type: ignore[arg-type]
    if writable:
        with pytest.raises(ValueError, match=rf"^CompiledSwarm\.run: {name}: .*read-only"):
            backend.driver.run(**{**args, name: read_only(good)})  # type: ignore[arg-type]


@needs_cc
def test_compiled_swarm_objective_refuses_by_name_and_costs_any_n() -> None:
    """Oracle: the hand costs for n = 3 (≠ d = 2, ≠ particles = 4) particles, and the
    messages ``CompiledSwarm.objective: X: … writeable … (any, 2)`` / ``… p: …``."""
    backend = pso(True)
    assert backend.driver is not None
    p = backend.problem.pack(PSO_PARAMS)
    J = backend.driver.objective(X0[:3].copy(), p, False)
    np.testing.assert_allclose(J, [hand_cost(x) for x in X0[:3]], rtol=1e-12)
    where = r"^CompiledSwarm\.objective: "
    with pytest.raises(
        ValueError,
        match=where + r"X: expected a C-contiguous, writeable float64 array of shape \(any, 2\)",
    ):
        backend.driver.objective(X0[:3].astype(np.float32), p, False)
    with pytest.raises(ValueError, match=where + r"X: .*read-only"):
        backend.driver.objective(read_only(X0[:3]), p, False)
    with pytest.raises(ValueError, match=where + r"p: expected a C-contiguous float64"):
        backend.driver.objective(X0[:3].copy(), p.astype(np.float32), False)


@needs_cc
def test_c_refuses_sizes_other_than_the_compiled_ones_naming_the_entry_point() -> None:
    """Oracle: a front built for d = 3 on a library compiled for d = 2 passes its own
    checks; C refuses the size and check_status names the C entry point."""
    backend = pso(True)
    assert backend.library is not None
    n_p, L = backend.problem.n_p, 3
    p = backend.problem.pack(PSO_PARAMS)
    wrong = CompiledSwarm(backend.library, 3, n_p)
    with pytest.raises(ValueError, match=r"^rhc_swarm_run: "):
        wrong.run(np.zeros((4, 3)), p, np.zeros(3), np.ones(3), backend.options, 1, False)
    with pytest.raises(ValueError, match=r"^rhc_swarm_objective: "):
        wrong.objective(np.zeros((4, 3)), p, False)
    fleet = CompiledFleet(backend.library, 3, n_p)
    with pytest.raises(ValueError, match=r"^rhc_fleet_run: "):
        fleet.run(np.zeros((2, 4, 3)), np.stack([p, p]), np.zeros(2, dtype=np.uint64),
                  np.zeros(3), np.ones(3), backend.options, False,
                  history=np.zeros((2, L + 1 + REPAIR_STATS)))  # fmt: skip


def fleet_args(backend: solvers.swarm.SwarmBackend, k: int = 2) -> dict[str, object]:
    problem, L = backend.problem, backend.options.generations
    p = problem.pack(PSO_PARAMS)
    return {
        "X": np.stack([X0] * k), "P": np.stack([p] * k),
        "seeds": np.arange(1, k + 1, dtype=np.uint64), "lower": problem.lower.copy(),
        "upper": problem.upper.copy(), "options": backend.options, "use_repair": False,
        "warms": np.zeros((k, 2)), "has_warm": np.zeros(k, dtype=np.int32),
        "history": np.zeros((k, L + 1 + REPAIR_STATS)),
    }  # fmt: skip


@needs_cc
@pytest.mark.parametrize(
    ("name", "shape", "dtype", "writable"),
    [("X", "(any, any, 2)", "float64", True), ("P", None, "float64", False),
     ("seeds", "(2,)", "uint64", False), ("lower", "(2,)", "float64", False),
     ("upper", "(2,)", "float64", False), ("warms", "(2, 2)", "float64", False),
     ("has_warm", "(2,)", "int32", False),
     ("history", f"(2, {3 + 1 + REPAIR_STATS})", "float64", True)],
)  # fmt: skip
def test_compiled_fleet_run_refuses_each_argument_by_name(
    name: str, shape: str | None, dtype: str, writable: bool
) -> None:
    """Oracle: ``CompiledFleet.run: <name>: expected a C-contiguous[, writeable] <dtype>
    array of shape <shape>`` for an array of another dtype, ``read-only`` for a read-only
    buffer C writes. A correct call returns each vehicle's best with its hand cost and
    fills each history row: L + 1 = 4 non-increasing best costs ending at that cost."""
    backend = pso(True)
    assert backend.fleet is not None
    args = fleet_args(backend)
    best, best_cost, seconds, wall = backend.fleet.run(**args)  # type: ignore[arg-type]
    assert best.shape == (2, 2) and seconds.shape == (2, 3) and wall.shape == (2,)
    history = args["history"]
    assert isinstance(history, np.ndarray)
    for v in range(2):
        assert best_cost[v] == pytest.approx(hand_cost(best[v]), rel=1e-12)
        assert history[v, 3] == pytest.approx(best_cost[v], rel=1e-12)
        assert np.all(np.diff(history[v, :4]) <= 0)
        assert history[v, 0] == pytest.approx(min(hand_cost(x) for x in X0), rel=1e-12)
    good = args[name]
    assert isinstance(good, np.ndarray)
    other = np.float32 if dtype != "float32" else np.float64
    kind = "C-contiguous, writeable" if writable else "C-contiguous"
    shape = shape or f"(2, {good.shape[1]})"
    message = f"CompiledFleet.run: {name}: expected a {kind} {dtype} array of shape {shape}"
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        backend.fleet.run(**{**args, name: good.astype(other)})  # type: ignore[arg-type]
    if writable:
        with pytest.raises(ValueError, match=rf"^CompiledFleet\.run: {name}: .*read-only"):
            backend.fleet.run(**{**args, name: read_only(good)})  # type: ignore[arg-type]


# -- the fleet path ------------------------------------------------------------------------


@pytest.mark.parametrize("compiled", PATHS)
def test_solve_fleet_against_the_hand_cost_and_the_documented_equalities(compiled: bool) -> None:
    """Oracle: each fleet result has the hand Eq. 10 cost of its inputs, L = 3 iterations
    and 16 evaluations; the warm-started job (3, 0) clipped to the box optimum (2, 0)
    returns it exactly; only the jobs asking for diagnostics have them, with the first
    best cost the smallest hand cost of the initial swarm drawn by hand (with the warm
    start as particle 0) and the last the result's cost;
    and job v equals ``solve(*job)`` with a generator of the same seed (the docstring's
    contract). A job's ``p`` of the wrong shape is refused by name; no jobs, no results."""
    backend = pso(compiled, warm_start=True)
    p = backend.problem.pack(PSO_PARAMS)
    warm = np.array([3.0, 0.0])
    jobs = [
        FleetJob(PSO_PARAMS, None, np.random.default_rng(1), diagnostics=True),
        FleetJob(PSO_PARAMS, warm, np.random.default_rng(2), p=p, diagnostics=True),
        FleetJob(PSO_PARAMS, None, np.random.default_rng(3)),
    ]
    results = backend.solve_fleet(jobs)
    assert len(results) == 3
    for v, r in enumerate(results):
        assert (r.iterations, r.evaluations, r.status) == (3, 16, SolveStatus.SUCCESS)
        assert r.cost == pytest.approx(hand_cost(r.z), rel=1e-12)
        assert r.wall_time_s > 0
        alone = backend.solve(PSO_PARAMS, jobs[v].warm_start, np.random.default_rng(v + 1))
        np.testing.assert_array_equal(r.inputs, alone.inputs)
    np.testing.assert_array_equal(results[1].z, [2.0, 0.0])
    d = results[0].diagnostics
    assert d is not None and results[2].diagnostics is None
    warmed = results[1].diagnostics
    assert warmed is not None and warmed.initial is not None
    start = initial_by_hand(2)
    start[0] = [2.0, 0.0]  # the warm start, clipped, as particle 0
    assert warmed.initial.u0_std == pytest.approx(start[:, 0].std(), rel=1e-12)
    assert warmed.history[0] == pytest.approx(min(hand_cost(x) for x in start), rel=1e-12)
    start = initial_by_hand(1)
    assert d.history.shape == (4,)
    assert d.history[0] == pytest.approx(min(hand_cost(x) for x in start), rel=1e-12)
    assert d.history[-1] == pytest.approx(results[0].cost, rel=1e-12)
    assert d.initial is not None
    assert d.initial.u0_std == pytest.approx(start[:, 0].std(), rel=1e-12)
    assert d.repair is None
    assert backend.solve_fleet([]) == []
    bad = FleetJob(PSO_PARAMS, None, np.random.default_rng(1), p=np.zeros(3))
    if compiled:
        with pytest.raises(ValueError, match=r"^PSOSolver\.solve_fleet: p: "):
            backend.solve_fleet([bad])


@needs_cc
def test_compiled_smc_pso_fleet_and_solve_with_another_vehicle() -> None:
    """Oracle: smc-pso compiled, another vehicle on the desired path: the fleet result of
    a warm-started job equals its own solve (docstring), its cost is the shared cost of
    its inputs, its repair statistics obey RepairStats' definitions (≤ 12 attempts,
    applied ≤ attempted, bins adding up), and the solve's component times (check, repair,
    initialisation, optimisation) are each between 0 and the wall time, adding up to it."""
    problem = RHCProblem(settings(2, n_others=1))
    backend = solvers.make("smc-pso", problem, particles=4, generations=2, candidates=8,
                           warm_start=True)  # fmt: skip
    assert backend.compiled
    params = dataclasses.replace(params_m2(), others=np.tile([1.5, 0.0], (1, 3, 1)))
    p = problem.pack(params)
    warm = np.array([0.1, 0.1, 0.0, 0.0])  # nearly standing still: better than random
    jobs = [
        FleetJob(params, warm, np.random.default_rng(5), diagnostics=True),
        FleetJob(params, None, np.random.default_rng(6), diagnostics=True),
    ]
    results = backend.solve_fleet(jobs)
    for v, r in enumerate(results):
        alone = backend.solve(params, jobs[v].warm_start, np.random.default_rng(5 + v),
                              diagnostics=True)  # fmt: skip
        np.testing.assert_array_equal(r.inputs, alone.inputs)
        assert r.cost == pytest.approx(problem.evaluate_cost(r.z, p), rel=1e-12)
        assert r.diagnostics is not None and alone.diagnostics is not None
        np.testing.assert_array_equal(r.diagnostics.history, alone.diagnostics.history)
        assert r.diagnostics.initial == alone.diagnostics.initial  # warm as particle 0
        stats = r.diagnostics.repair
        same = alone.diagnostics.repair
        assert stats is not None and same is not None
        assert (stats.attempted, stats.applied, stats.best_repaired) == (
            same.attempted,
            same.applied,
            same.best_repaired,
        )
        assert 0 < stats.attempted <= 12 and stats.applied <= stats.attempted
        assert stats.attempted_by_step.sum() == stats.attempted
        assert stats.applied_by_depth.sum() == stats.applied
        assert r.diagnostics.history.shape == (3,)
        ms = alone.components_ms
        assert set(ms) == {"collision_check", "repair", "initialisation", "optimisation"}
        assert all(0 <= t <= 1e3 * alone.wall_time_s for t in ms.values())
        assert sum(ms.values()) == pytest.approx(1e3 * alone.wall_time_s)
        assert set(r.components_ms) == set(ms)
        assert all(0 <= t <= 1e3 * r.wall_time_s for t in r.components_ms.values())


# -- further edges -------------------------------------------------------------------------


def test_repair_tally_puts_a_step_below_one_in_the_first_bin() -> None:
    """Oracle: the step bins clip the first close step to [1, 8] before binning, so a step
    of 0 (below Alg. 3's m = 1..M) counts in bin 0, as m = 1 does."""
    t = RepairTally(2)
    t.record(np.array([T, T]), np.zeros((2, 2)), np.zeros(2), np.array([0.0, 1.0]),
             np.array([T, F]))  # fmt: skip
    by_step = RepairStats.from_values(t.values()).attempted_by_step
    np.testing.assert_array_equal(by_step, [2, 0, 0, 0, 0, 0, 0, 0])


def test_the_close_share_is_strict_at_exactly_d_safe() -> None:
    """Oracle: with d_safe = 1.5, the particle (u⁰, u¹) = (2, 0) sits at (1, 0), exactly
    1.5 m from the vehicle parked at (2.5, 0) (margin 1.5² − 1.5² = 0 in exact binary
    arithmetic): not closer than d_safe, so not close; (2, 0.5) reaches (1.25, 0), close."""
    problem = RHCProblem(settings(2, n_others=1, d_safe=1.5))
    backend = solvers.make("smc-pso", problem, compiled=False, particles=2, generations=1,
                           candidates=4)  # fmt: skip
    p = problem.pack(params_m2())
    X = np.array([[2.0, 0.0, 0.0, 0.0], [2.0, 2.0, 0.0, 0.0]])
    assert backend.initial_swarm(X[:1].repeat(2, axis=0), p).close_share == 0.0
    assert backend.initial_swarm(X, p).close_share == 0.5


def test_particle_costs_never_touch_the_callers_particles_even_when_repairing() -> None:
    """Oracle: particle_costs works on a copy: with Alg. 3 repairing the close particles
    0 and 3 of :data:`SWARM_M2`, the caller's float64 array is unchanged while the
    returned particles differ there, and the costs are the shared costs of the returned
    particles."""
    backend = smc_vm()
    problem, p = backend.problem, backend.problem.pack(params_m2())
    X = SWARM_M2.copy()
    costs, Z = backend.particle_costs(X, p)
    np.testing.assert_array_equal(X, SWARM_M2)
    assert not np.array_equal(Z[[0, 3]], SWARM_M2[[0, 3]])
    np.testing.assert_allclose(costs, [problem.evaluate_cost(z, p) for z in Z], rtol=1e-12)


def test_a_repair_that_leaves_a_close_step_is_not_applied() -> None:
    """Oracle: the other vehicle at (0.5, 0) at m = 1 (then far away): every particle's
    p¹ = (δt·u⁰, 0) lies within 0.5 m of it, and Alg. 3 never changes u⁰, so exactly one
    close step is left after any repair: 4 attempts, 0 applied."""
    backend = smc_vm()
    params = dataclasses.replace(
        params_m2(), others=np.array([[[0.5, 0.0], [0.5, 0.0], [40.0, 40.0]]])
    )
    p = backend.problem.pack(params)
    tally = RepairTally(4)
    X = SWARM_M2.copy()
    backend.objective(X, p, Clock(), tally)
    assert tally.values()[:2].tolist() == [4, 0]


@pytest.mark.parametrize("compiled", PATHS)
def test_a_solve_without_a_generator_and_its_wall_time(compiled: bool) -> None:
    """Oracle: without ``rng`` a fresh generator is used (a valid result, hand cost); the
    reported wall time is positive and at most the time measured around the call."""
    backend = pso(compiled)
    t0 = time.perf_counter()
    r = backend.solve(PSO_PARAMS)
    elapsed = time.perf_counter() - t0
    assert r.cost == pytest.approx(hand_cost(r.z), rel=1e-12)
    assert 0 < r.wall_time_s <= elapsed


@pytest.mark.parametrize("compiled", PATHS)
def test_the_warm_start_is_particle_zero_of_the_initial_swarm(compiled: bool) -> None:
    """Oracle: the initial swarm by hand with the (clipped) warm start (1.5, 0.5) as row 0
    (not row 1): its u⁰ and ω⁰ spreads and its first best cost."""
    backend = pso(compiled, warm_start=True)
    r = backend.solve(PSO_PARAMS, np.array([1.5, 0.5]), np.random.default_rng(4),
                      diagnostics=True)  # fmt: skip
    start = initial_by_hand(4)
    start[0] = [1.5, 0.5]
    assert r.diagnostics is not None and r.diagnostics.initial is not None
    assert r.diagnostics.initial.u0_std == pytest.approx(start[:, 0].std(), rel=1e-12)
    assert r.diagnostics.initial.omega0_std == pytest.approx(start[:, 1].std(), rel=1e-12)
    assert r.diagnostics.history[0] == pytest.approx(min(hand_cost(x) for x in start), rel=1e-12)


@pytest.mark.parametrize("compiled", PATHS)
def test_fleet_wall_times_add_up_to_the_call_and_no_diagnostics_needs_no_history(
    compiled: bool,
) -> None:
    """Oracle: solve_fleet's docstring: the jobs' wall times add up to the whole call (so
    their sum is at most the time measured around it, and each is positive); a fleet
    without diagnostics works (no history buffer) and gives the hand costs."""
    backend = pso(compiled)
    jobs = [FleetJob(PSO_PARAMS, None, np.random.default_rng(s)) for s in range(3)]
    t0 = time.perf_counter()
    results = backend.solve_fleet(jobs)
    elapsed = time.perf_counter() - t0
    assert all(r.wall_time_s > 0 for r in results)
    assert sum(r.wall_time_s for r in results) <= elapsed
    for r in results:
        assert r.diagnostics is None
        assert r.cost == pytest.approx(hand_cost(r.z), rel=1e-12)


@needs_cc
def test_compiled_fleet_run_without_history() -> None:
    """Oracle: ``history`` None is passed to C as no buffer (size 0): the call runs and
    returns bests with their hand costs."""
    backend = pso(True)
    assert backend.fleet is not None
    args = {**fleet_args(backend), "history": None}
    best, best_cost, _, _ = backend.fleet.run(**args)  # type: ignore[arg-type]
    for v in range(2):
        assert best_cost[v] == pytest.approx(hand_cost(best[v]), rel=1e-12)


@needs_cc
def test_rhpso_driver_reports_its_repair_time() -> None:
    """Oracle: the driver accumulates [check, repair] seconds into the front's buffer:
    rhpso repairs every particle each evaluation, so its repair time is positive and its
    (mode 1) check time zero; in the solve the repair component is at most the wall time."""
    backend = backend_of("rhpso", True)
    p = backend.problem.pack(params_m2())
    assert backend.driver is not None
    problem = backend.problem
    _, seconds = backend.driver.run(SWARM_M2.copy(), p, problem.lower, problem.upper,
                                    backend.options, 1, True)  # fmt: skip
    assert seconds[0] == 0.0 and seconds[1] > 0.0
    r = backend.solve(params_m2(), rng=np.random.default_rng(1))
    assert 0 < r.components_ms["repair"] <= 1e3 * r.wall_time_s


def test_the_library_is_named_after_the_backend() -> None:
    """Oracle: the compiled library is ``lib<rhc_ + name with '-' → '_'>.so`` (a C
    identifier): ``librhc_smc_pso.so`` for smc-pso."""
    if find_compiler() is None:
        pytest.skip("no C compiler")
    backend = backend_of("smc-pso", True, candidates=8)
    assert backend.library is not None and backend.library.path.name == "librhc_smc_pso.so"


@pytest.mark.parametrize("compiled", PATHS)
def test_the_tracking_objective_ranks_by_the_smooth_cost(compiled: bool) -> None:
    """Oracle: with ``objective = "tracking"`` a swarm ranks particles by the tracking
    cost alone: without other vehicles that is the hand Eq. 10 cost (pso); with one,
    smc-pso's costs are the tracking costs of the returned (repaired) particles."""
    backend = pso(compiled, objective="tracking")
    p = backend.problem.pack(PSO_PARAMS)
    costs, _ = backend.particle_costs(X0, p)
    np.testing.assert_allclose(costs, [hand_cost(x) for x in X0], rtol=1e-12)
    smc = backend_of("smc-pso", compiled, candidates=8, objective="tracking")
    problem, q = smc.problem, smc.problem.pack(params_m2())
    costs, Z = smc.particle_costs(SWARM_M2, q)
    tracking = problem.batch("tracking_cost", 4)(Z, q)
    np.testing.assert_allclose(costs, tracking, rtol=1e-12)


def test_the_compile_notice_names_the_backend_and_its_problem_size(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Oracle: what a user reads before a long compile: ``the smc-pso solver (horizon 2,
    1 other vehicles, 4 particles)``, for the library ``rhc_smc_pso``."""
    import rhc_toolbox.solvers.swarm as swarm

    seen: dict[str, object] = {}
    real = swarm.compile_library

    def spy(functions, name, extra_source="", what=""):  # type: ignore[no-untyped-def]
        seen.update(name=name, what=what)
        return real(functions, name, extra_source, what)

    monkeypatch.setattr(swarm, "compile_library", spy)
    backend_of("smc-pso", True, candidates=8)
    assert seen == {
        "name": "rhc_smc_pso",
        "what": "the smc-pso solver (horizon 2, 1 other vehicles, 4 particles)",
    }


def test_driver_defines_for_sizes_and_lane_forms() -> None:
    """Oracle: the ``#define`` lines the C's static assertions read, by hand for Functions
    of (z, p) with z of 2 and p of 3 values: the numbers of inputs and outputs, their
    nonzeros, and zeros for the missing second output (never a third input or output);
    the lane forms are defined under ``RHC_LANE_COST`` / ``RHC_SMC_LANES`` only for a
    Function whose every operation has one (``erf`` has none), the other still gets its own."""
    from rhc_toolbox.solvers.swarm import Mode, SwarmFunctions, _lane_code, function_sizes

    z, p = ca.SX.sym("z", 2), ca.SX.sym("p", 3)
    smooth = ca.Function("smooth", [z, p], [ca.sumsqr(z - p[:2]) * p[2]])
    rough = ca.Function("rough", [z, p], [ca.erf(z[0]) + p[0]])
    assert function_sizes(smooth, "S") == [
        "#define S_N_IN 2", "#define S_N_OUT 1", "#define S_IN0 2", "#define S_IN1 3",
        "#define S_OUT0 1", "#define S_OUT1 0",
    ]  # fmt: skip
    both = _lane_code(SwarmFunctions(Mode.PLAIN, smooth, initialise=smooth))
    assert "#define RHC_LANE_COST smooth_lanes" in both.splitlines()
    assert "#define RHC_SMC_LANES smooth_lanes" in both.splitlines()
    first_rough = _lane_code(SwarmFunctions(Mode.PLAIN, rough, initialise=smooth))
    assert "RHC_LANE_COST" not in first_rough
    assert "#define RHC_SMC_LANES smooth_lanes" in first_rough.splitlines()
    assert _lane_code(SwarmFunctions(Mode.PLAIN, rough)) == ""


def test_driver_sources_are_read_as_utf8_whatever_the_locale() -> None:
    """Oracle: the C drivers hold UTF-8 comments (sampling_driver.c: "−", "²", "·"); they are
    read as UTF-8 also under the plain C locale (ASCII, no coercion to UTF-8), where the
    locale's decoding would fail."""
    import os
    import subprocess
    import sys

    code = (
        "import casadi as ca\n"
        "from rhc_toolbox.solvers.swarm import Mode, SwarmFunctions, _driver_source\n"
        "z, p = ca.SX.sym('z', 2), ca.SX.sym('p', 3)\n"
        "f = ca.Function('f', [z, p], [ca.sumsqr(z) + p[0]])\n"
        "text = _driver_source(SwarmFunctions(Mode.PLAIN, f), ('sampling_driver.c',))\n"
        "print(ascii(chr(0xB2) in text))\n"
    )
    env = {**os.environ, "LC_ALL": "C", "PYTHONCOERCECLOCALE": "0", "PYTHONUTF8": "0"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-500:]
    assert proc.stdout.strip() == "True"


@needs_cc
def test_fleet_wall_times_share_the_python_work_on_top_of_each_c_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Oracle: solve_fleet's docstring: job v's wall time is its own C time plus an equal
    share of the rest, so the times add up to the whole call. The C call is made to last
    30 ms more (a sleep, reported as 10 ms more C time per vehicle): the sum stays within
    the time measured around the call, and job differences are the C-time differences."""
    backend = pso(True)
    real = backend._fleet_run
    walls: list[np.ndarray] = []

    def slow(*args, **kwargs):  # type: ignore[no-untyped-def]
        best, best_cost, seconds, wall = real(*args, **kwargs)
        time.sleep(0.03)
        walls.append(wall + 0.01)
        return best, best_cost, seconds, walls[-1]

    monkeypatch.setattr(backend, "_fleet_run", slow)
    jobs = [FleetJob(PSO_PARAMS, None, np.random.default_rng(s)) for s in range(3)]
    t0 = time.perf_counter()
    results = backend.solve_fleet(jobs)
    elapsed = time.perf_counter() - t0
    assert 0.03 <= sum(r.wall_time_s for r in results) <= elapsed
    got = np.array([r.wall_time_s for r in results])
    np.testing.assert_allclose(got - got[0], walls[0] - walls[0][0], atol=1e-9)


def test_sampling_backends_compile_their_own_driver() -> None:
    """Oracle: a backend's ``DRIVERS`` are compiled into its library: cem's has the
    sampling driver's entry point ``rhc_sample_run`` besides ``rhc_swarm_run``."""
    if find_compiler() is None:
        pytest.skip("no C compiler")
    backend = solvers.make("cem", RHCProblem(settings(1)), particles=4, generations=2)
    assert backend.library is not None
    assert hasattr(backend.library.cdll, "rhc_sample_run")
    assert hasattr(backend.library.cdll, "rhc_swarm_run")
