"""The C boundary (issue 20, DESIGN.md §5): every array that crosses into compiled C is
checked in Python (dtype, contiguity, exact shape) and its sizes are passed to C, so a
wrong shape is a ValueError, never memory corruption.

Each case below calls one entry point that reaches C — the backends' ``particle_costs``,
``solve`` and ``solve_fleet``, :class:`LaneFunction`, the compiled SMC, the ctypes
fronts themselves, the bench's limit loop and the C entry points directly with wrong
sizes — and either expects a ValueError whose message names the argument, the expected
and the given shape or dtype, or (where the entry point converts, as documented) a
result equal to that of the converted input. The cases run in a subprocess
(``python -m tests.test_c_boundary CASE…``) that reports each outcome as it finishes: a
case that crashes the interpreter fails its own test, and the remaining cases run on in
a fresh subprocess.

:func:`test_sanitizers_find_no_out_of_bounds_access` runs every case again, plus a
workload of correct calls (pso, rhpso and smc-pso solves and fleet solves,
``particle_costs`` with full and short lane blocks, the SMC initialisation, the lane
code, the limit loops), with every library compiled with
``-fsanitize=address,undefined`` into a fresh cache, so an out-of-bounds access or
undefined behaviour in the C fails the test; a deliberate overflow (the canary) shows
that the sanitizer is really watching.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import json
import os
import re
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rhc_toolbox import load_scenario, solvers
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.cbuffers import SIZE_STATUS, check_status
from rhc_toolbox.control.codegen import find_compiler, generate_source
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.control.simd import LaneFunction
from rhc_toolbox.experiments.bench import LimitLoop
from rhc_toolbox.sim.fleet import initial_snapshot
from rhc_toolbox.solvers.base import FleetJob
from rhc_toolbox.solvers.smc import CompiledSMC, SMCRandoms
from rhc_toolbox.solvers.smc_pso import SMCPSOSolver
from rhc_toolbox.solvers.swarm import SwarmBackend, _driver_source
from tests.helpers import straight_params

ROOT = Path(__file__).resolve().parent.parent
PREFIX = "c-boundary-case "
SWARMS = ("pso", "rhpso", "smc-pso")
N = 13  # particles: one full lane block of 8 and a short one
L = 4  # generations
D, NP = 20, 125  # n_z and n_p of the paper problem (checked in Context.problem)
CLASSES = {"pso": "PSOSolver", "rhpso": "RHPSOSolver", "smc-pso": "SMCPSOSolver"}

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler: nothing crosses")


def strided(a: np.ndarray) -> np.ndarray:
    """A non-contiguous view with the values of ``a`` (every other element of its last
    dimension in a twice as wide array)."""
    wide = np.zeros((*a.shape[:-1], 2 * a.shape[-1]), dtype=a.dtype)
    wide[..., ::2] = a
    view = wide[..., ::2]
    assert not view.flags.c_contiguous
    return view


def vp(a: np.ndarray) -> ctypes.c_void_p:
    """The address of ``a`` for a ctypes call without argtypes."""
    return ctypes.c_void_p(a.ctypes.data)


class Context:
    """What the cases call, built on first use (a restarted subprocess builds only what
    its remaining cases need)."""

    @functools.cached_property
    def scenario(self) -> Scenario:
        return load_scenario("paper-square")

    @functools.cached_property
    def problem(self) -> RHCProblem:
        problem = RHCProblem.from_scenario(self.scenario)
        assert (problem.n_z, problem.n_p) == (D, NP)
        return problem

    @functools.cached_property
    def params(self) -> Any:
        return straight_params(self.problem, others_far=False)

    @functools.cached_property
    def p(self) -> np.ndarray:
        return self.problem.pack(self.params)

    @functools.cached_property
    def X(self) -> np.ndarray:
        problem = self.problem
        rng = np.random.default_rng(4)
        return problem.lower + (problem.upper - problem.lower) * rng.random((N, problem.n_z))

    @functools.cache  # noqa: B019 (one context per subprocess)
    def backend(self, name: str, warm_start: bool = False) -> SwarmBackend:
        backend = solvers.make(
            name, self.problem, particles=N, generations=L, warm_start=warm_start
        )
        assert isinstance(backend, SwarmBackend) and backend.compiled
        return backend

    @functools.cached_property
    def smc(self) -> CompiledSMC:
        backend = self.backend("smc-pso")
        assert isinstance(backend, SMCPSOSolver) and backend.compiled_smc is not None
        return backend.compiled_smc

    def randoms(self, seed: int = 0) -> SMCRandoms:
        o = self.smc.options
        return SMCRandoms.draw(
            np.random.default_rng(seed), o.candidates, self.problem.horizon, o.smc_iterations
        )

    @functools.cached_property
    def lanes(self) -> LaneFunction:
        lanes = LaneFunction.build(self.problem.cost_and_count)
        assert lanes is not None
        return lanes

    @functools.cache  # noqa: B019
    def limit(self, name: str) -> LimitLoop:
        loop = LimitLoop.build(self.scenario, name)
        assert loop is not None
        return loop


@dataclasses.dataclass(frozen=True)
class Case:
    """One call: ``raises`` lists patterns its ValueError must match (None: it returns)."""

    run: Callable[[Context], object]
    raises: tuple[str, ...] | None
    sanitizer_only: bool = False


CASES: dict[str, Case] = {}


def case(name: str, *raises: str, ok: bool = False, sanitizer_only: bool = False) -> Any:
    def register(run: Callable[[Context], object]) -> Callable[[Context], object]:
        assert name not in CASES, name
        CASES[name] = Case(run, None if ok else raises, sanitizer_only)
        return run

    return register


def same(a: Any, b: Any) -> None:
    """Equal results, bit for bit (tuples and lists elementwise)."""
    if isinstance(a, tuple | list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            same(x, y)
    else:
        np.testing.assert_array_equal(a, b)


# -- the issue's reproduction -----------------------------------------------------------
@case("issue-20", r"PSOSolver\.particle_costs: X: expected shape \(any, 20\), got \(50, 400\)")
def _issue(ctx: Context) -> object:
    problem = ctx.problem
    return solvers.make("pso", problem).particle_costs(  # type: ignore[attr-defined]
        np.zeros((50, 400)), problem.pack(initial_snapshot(ctx.scenario))
    )


# -- SwarmBackend.particle_costs: converts dtype and layout, refuses shapes --------------
def _particle_cost_cases(name: str) -> None:
    cls = CLASSES[name]

    @case(
        f"particle_costs[{name}]-wrong-shape",
        rf"{cls}\.particle_costs: X: expected shape \(any, 20\), got \({N}, 400\)",
    )
    def _(ctx: Context) -> object:
        return ctx.backend(name).particle_costs(np.zeros((N, 400)), ctx.p)

    @case(f"particle_costs[{name}]-one-dimensional", r"X: expected shape \(any, 20\), got \(20,\)")
    def _(ctx: Context) -> object:
        return ctx.backend(name).particle_costs(ctx.X[0], ctx.p)

    @case(f"particle_costs[{name}]-short-p", r"p: expected shape \(125,\), got \(124,\)")
    def _(ctx: Context) -> object:
        return ctx.backend(name).particle_costs(ctx.X, ctx.p[:-1])

    @case(
        f"particle_costs[{name}]-wrong-dtype",
        r"X: expected float64 values \(or a dtype that casts to float64 safely\), got complex128",
    )
    def _(ctx: Context) -> object:
        return ctx.backend(name).particle_costs(ctx.X.astype(complex), ctx.p)

    @case(f"particle_costs[{name}]-float32-converted", ok=True)
    def _(ctx: Context) -> object:
        X32 = ctx.X.astype(np.float32)
        backend = ctx.backend(name)
        same(backend.particle_costs(X32, ctx.p), backend.particle_costs(X32.astype(float), ctx.p))
        return None

    @case(f"particle_costs[{name}]-strided-view-converted", ok=True)
    def _(ctx: Context) -> object:
        view = strided(ctx.X)
        before = view.copy()
        backend = ctx.backend(name)
        same(backend.particle_costs(view, ctx.p), backend.particle_costs(ctx.X.copy(), ctx.p))
        same(view, before)  # the caller's particles are never repaired in place
        return None

    @case(f"particle_costs[{name}]-list-and-no-particles-converted", ok=True)
    def _(ctx: Context) -> object:
        backend = ctx.backend(name)
        rows = ctx.X[:3]
        same(
            backend.particle_costs(rows.tolist(), list(ctx.p)), backend.particle_costs(rows, ctx.p)
        )
        costs, ranked = backend.particle_costs(np.zeros((0, D)), ctx.p)
        assert costs.shape == (0,) and ranked.shape == (0, D)
        return None


for _name in SWARMS:
    _particle_cost_cases(_name)


@case(
    "particle_costs-virtual-machine-count",
    r"cost_x13: expected particles of shape \(13, 20\) and p of shape \(125,\), got \(5, 20\)",
)
def _(ctx: Context) -> object:  # no C here: the CasADi VM evaluates `particles` at a time
    backend = solvers.make("pso", ctx.problem, particles=N, generations=L, compiled=False)
    return backend.particle_costs(ctx.X[:5], ctx.p)  # type: ignore[attr-defined]


# -- solve and solve_fleet ---------------------------------------------------------------
@case(
    "solve-warm-wrong-shape", r"PSOSolver\.solve: warm_start: expected shape \(20,\), got \(21,\)"
)
def _(ctx: Context) -> object:
    return ctx.backend("pso", True).solve(ctx.params, np.zeros(D + 1), np.random.default_rng(0))


@case("solve-warm-broadcastable-shape", r"SMCPSOSolver\.solve: warm_start: .* got \(1,\)")
def _(ctx: Context) -> object:  # np.clip used to broadcast it into a constant plan
    return ctx.backend("smc-pso", True).solve(ctx.params, np.ones(1), np.random.default_rng(0))


@case("solve-warm-wrong-shape-when-off", r"RHPSOSolver\.solve: warm_start: .* got \(10, 2\)")
def _(ctx: Context) -> object:
    return ctx.backend("rhpso").solve(ctx.params, np.zeros((10, 2)), np.random.default_rng(0))


@case("solve-warm-wrong-dtype", r"warm_start: expected float64 values .* got complex128")
def _(ctx: Context) -> object:
    warm = np.zeros(D, dtype=complex)
    return ctx.backend("pso", True).solve(ctx.params, warm, np.random.default_rng(0))


@case("solve-warm-strided-converted", ok=True)
def _(ctx: Context) -> object:
    for name in ("pso", "smc-pso"):
        backend = ctx.backend(name, True)
        warm = ctx.problem.clip(np.full(D, 0.5))
        a = backend.solve(ctx.params, strided(warm), np.random.default_rng(3))
        b = backend.solve(ctx.params, warm, np.random.default_rng(3))
        same(a.inputs, b.inputs)
    return None


@case("solve-params-wrong-shape", r"ProblemParameters\.others: expected shape")
def _(ctx: Context) -> object:
    bad = dataclasses.replace(ctx.params, others=np.zeros((1, 3, 2)))
    return ctx.backend("pso").solve(bad, None, np.random.default_rng(0))


def _jobs(ctx: Context, p: Any = None, k: int = 3) -> list[FleetJob]:
    return [FleetJob(ctx.params, None, np.random.default_rng(v), p) for v in range(k)]


@case(
    "solve_fleet-short-p",
    r"SMCPSOSolver\.solve_fleet: p: expected shape \(125,\), got \(50,\)",
)
def _(ctx: Context) -> object:
    return ctx.backend("smc-pso").solve_fleet(_jobs(ctx, ctx.p[:50]))


@case("solve_fleet-long-p", r"PSOSolver\.solve_fleet: p: expected shape \(125,\), got \(400,\)")
def _(ctx: Context) -> object:
    return ctx.backend("pso").solve_fleet(_jobs(ctx, np.zeros(400)))


@case("solve_fleet-wrong-dtype", r"p: expected float64 values .* got <U")
def _(ctx: Context) -> object:
    return ctx.backend("rhpso").solve_fleet(_jobs(ctx, ctx.p.astype(str)))


@case("solve_fleet-strided-p-converted", ok=True)
def _(ctx: Context) -> object:
    for name in SWARMS:
        backend = ctx.backend(name)
        a = backend.solve_fleet(_jobs(ctx, strided(ctx.p)))
        b = backend.solve_fleet(_jobs(ctx, ctx.p))
        same([r.inputs for r in a], [r.inputs for r in b])
    return None


# -- LaneFunction ------------------------------------------------------------------------
@case(
    "lanes-wrong-shape",
    r"LaneFunction\(cost_and_count\): Z: expected shape \(any, 20\), got \(11, 21\)",
)
def _(ctx: Context) -> object:
    return ctx.lanes(np.zeros((11, D + 1)), ctx.p)


@case("lanes-short-shared", r"shared input 1: expected shape \(125,\), got \(10,\)")
def _(ctx: Context) -> object:  # read past the end of p before
    return ctx.lanes(ctx.X, ctx.p[:10])


@case("lanes-shared-count", r"LaneFunction\(cost_and_count\): expected 1 shared inputs, got 0")
def _(ctx: Context) -> object:
    return ctx.lanes(ctx.X)


@case("lanes-wrong-dtype", r"Z: expected float64 values .* got object")
def _(ctx: Context) -> object:
    return ctx.lanes(ctx.X.astype(object), ctx.p)


@case("lanes-strided-converted", ok=True)
def _(ctx: Context) -> object:
    same(ctx.lanes(np.asfortranarray(ctx.X), ctx.p.tolist()), ctx.lanes(ctx.X, ctx.p))
    return None


@case("lanes-stride-below-d-in-c", r"the particle length d is not the compiled n_z")
def _(ctx: Context) -> object:
    Z, J, count = np.zeros((8, D)), np.zeros(8), np.zeros(8)
    status = ctx.lanes._call(vp(Z), ctypes.c_int(D - 1), vp(ctx.p), vp(J), vp(count))
    check_status("lanes", status)
    return None


# -- the compiled SMC --------------------------------------------------------------------
@case(
    "resample-two-dimensional",
    r"CompiledSMC\.systematic_resample: weights: expected shape \(any,\), got \(2, 3\)",
)
def _(ctx: Context) -> object:
    return ctx.smc.systematic_resample(np.full((2, 3), 1 / 6), 0.5)


@case("resample-wrong-dtype", r"weights: expected float64 values .* got complex128")
def _(ctx: Context) -> object:
    return ctx.smc.systematic_resample(np.full(6, 1 / 6, dtype=complex), 0.5)


@case("resample-strided-converted", ok=True)
def _(ctx: Context) -> object:
    w = np.random.default_rng(1).random(10)
    w /= w.sum()
    resample = ctx.smc.systematic_resample
    same(resample(strided(w), 0.3), resample(w, 0.3))
    w32 = w.astype(np.float32)
    same(resample(w32, 0.3), resample(w32.astype(float), 0.3))
    return None


@case("initialise-short-p", r"CompiledSMC\.initialise: p: expected shape \(125,\), got \(20,\)")
def _(ctx: Context) -> object:
    return ctx.smc.initialise(ctx.p[:20], 0)


@case(
    "initialise-box-wrong-shape",
    r"CompiledSMC\.initialise: randoms\.box: expected shape \(100, 20\), got \(100, 21\)",
)
def _(ctx: Context) -> object:
    r = ctx.randoms()
    return ctx.smc.initialise(ctx.p, 0, dataclasses.replace(r, box=np.zeros((100, D + 1))))


@case("initialise-normals-wrong-shape", r"randoms\.normals: expected shape \(3, 100, 18\)")
def _(ctx: Context) -> object:
    r = ctx.randoms()
    return ctx.smc.initialise(ctx.p, 0, dataclasses.replace(r, normals=r.normals[:, :50]))


@case("initialise-select-wrong-dtype", r"randoms\.select: expected float64 values .* complex")
def _(ctx: Context) -> object:
    r = ctx.randoms()
    return ctx.smc.initialise(ctx.p, 0, dataclasses.replace(r, select=r.select + 0j))


@case("initialise-strided-converted", ok=True)
def _(ctx: Context) -> object:
    r = ctx.randoms()
    views = dataclasses.replace(r, box=np.asfortranarray(r.box), normals=strided(r.normals))
    same(ctx.smc.initialise(ctx.p, 0, views), ctx.smc.initialise(ctx.p, 0, r))
    same(ctx.smc.initialise(strided(ctx.p), 0, r), ctx.smc.initialise(ctx.p, 0, r))
    return None


# -- the ctypes fronts refuse: they write into their arguments ----------------------------
WANT_X = r"expected a C-contiguous, writeable float64 array of shape \(any, 20\)"


@case(
    "driver.objective-float32",
    rf"CompiledSwarm\.objective: X: {WANT_X}, got: float32, shape \({N}, 20\)",
)
def _(ctx: Context) -> object:
    driver = ctx.backend("pso").driver
    assert driver is not None
    return driver.objective(ctx.X.astype(np.float32), ctx.p, False)  # type: ignore[arg-type]


@case("driver.objective-strided", rf"X: {WANT_X}, got: non-contiguous float64, shape \({N}, 20\)")
def _(ctx: Context) -> object:
    driver = ctx.backend("smc-pso").driver
    assert driver is not None
    return driver.objective(np.asfortranarray(ctx.X), ctx.p, True)


@case("driver.objective-read-only", rf"X: {WANT_X}, got: read-only float64, shape \({N}, 20\)")
def _(ctx: Context) -> object:
    driver = ctx.backend("rhpso").driver
    assert driver is not None
    X = ctx.X.copy()
    X.flags.writeable = False
    return driver.objective(X, ctx.p, True)


@case("driver.objective-wide", rf"X: {WANT_X}, got: float64, shape \({N}, 400\)")
def _(ctx: Context) -> object:
    driver = ctx.backend("pso").driver
    assert driver is not None
    return driver.objective(np.zeros((N, 400)), ctx.p, False)


@case("driver.objective-list", r"X: .* got: list \(not an ndarray\)")
def _(ctx: Context) -> object:
    driver = ctx.backend("pso").driver
    assert driver is not None
    return driver.objective(ctx.X.tolist(), ctx.p, False)  # type: ignore[arg-type]


@case("driver.objective-unaligned-p", r"CompiledSwarm\.objective: p: .* got: unaligned float64")
def _(ctx: Context) -> object:
    driver = ctx.backend("pso").driver
    assert driver is not None
    raw = bytearray(8 * NP + 1)
    p = np.frombuffer(raw, dtype=np.float64, count=NP, offset=1)
    return driver.objective(ctx.X.copy(), p, False)


def _run(ctx: Context, name: str = "pso", **changes: Any) -> object:
    backend = ctx.backend(name)
    assert backend.driver is not None
    problem = backend.problem
    args: dict[str, Any] = {
        "X": ctx.X.copy(),
        "p": ctx.p,
        "lower": problem.lower,
        "upper": problem.upper,
        "options": backend.options,
        "seed": 1,
        "use_repair": True,
        "randoms": np.random.default_rng(0).random((L, 2, N, D)),
    }
    args.update(changes)
    return backend.driver.run(**args)


@case(
    "driver.run-randoms-wrong-shape",
    r"CompiledSwarm\.run: randoms: .*shape \(4, 2, 13, 20\), got: float64, shape \(4, 2, 12, 20\)",
)
def _(ctx: Context) -> object:  # the C read L·2·n·d numbers whatever it was given
    return _run(ctx, randoms=np.zeros((L, 2, N - 1, D)))


@case(
    "driver.run-short-bounds",
    r"CompiledSwarm\.run: lower: .*shape \(20,\), got: float64, shape \(10,\)",
)
def _(ctx: Context) -> object:
    return _run(ctx, "rhpso", lower=ctx.problem.lower[:10])


@case("driver.run-long-p", r"CompiledSwarm\.run: p: .*shape \(125,\), got: float64, shape \(126,\)")
def _(ctx: Context) -> object:
    return _run(ctx, "smc-pso", p=np.zeros(NP + 1))


def _fleet(ctx: Context, name: str = "pso", **changes: Any) -> object:
    backend = ctx.backend(name)
    assert backend.fleet is not None
    k, problem = 3, backend.problem
    args: dict[str, Any] = {
        "X": np.zeros((k, N, D)) + ctx.X,
        "P": np.stack([ctx.p] * k),
        "seeds": np.arange(k, dtype=np.uint64),
        "lower": problem.lower,
        "upper": problem.upper,
        "options": backend.options,
        "use_repair": True,
    }
    args.update(changes)
    return backend.fleet.run(**args)


@case(
    "fleet.run-signed-seeds",
    r"CompiledFleet\.run: seeds: expected a C-contiguous uint64 array of shape \(3,\), "
    r"got: int64, shape \(3,\)",
)
def _(ctx: Context) -> object:
    return _fleet(ctx, seeds=np.arange(3, dtype=np.int64))


@case(
    "fleet.run-P-wrong-shape",
    r"CompiledFleet\.run: P: .*shape \(3, 125\), got: float64, shape \(3, 124\)",
)
def _(ctx: Context) -> object:
    return _fleet(ctx, P=np.zeros((3, NP - 1)))


@case(
    "fleet.run-has-warm-bool",
    r"CompiledFleet\.run: has_warm: expected a C-contiguous int32 array of shape \(3,\), got: bool",
)
def _(ctx: Context) -> object:
    return _fleet(
        ctx, "smc-pso", smc=(100, 3, 0.1), warms=np.zeros((3, D)), has_warm=np.ones(3, dtype=bool)
    )


@case(
    "fleet.run-X-strided",
    r"CompiledFleet\.run: X: .* got: non-contiguous float64, shape \(3, 13, 20\)",
)
def _(ctx: Context) -> object:
    return _fleet(ctx, "rhpso", X=strided(np.zeros((3, N, D))))


@case(
    "smc.run-warm-wrong-shape",
    r"CompiledSMC\.run: warm: .*shape \(20,\), got: float64, shape \(10,\)",
)
def _(ctx: Context) -> object:
    return ctx.smc.run(ctx.p, np.zeros(10), ctx.smc.options, 0, True)


@case("smc.run-p-float32", r"CompiledSMC\.run: p: .*float64 array of shape \(125,\), got: float32")
def _(ctx: Context) -> object:
    return ctx.smc.run(ctx.p.astype(np.float32), None, ctx.smc.options, 0, True)  # type: ignore[arg-type]


@case(
    "smc.run-warm-strided", r"CompiledSMC\.run: warm: .* got: non-contiguous float64, shape \(20,\)"
)
def _(ctx: Context) -> object:
    return ctx.smc.run(ctx.p, strided(np.zeros(D)), ctx.smc.options, 0, True)


# -- the bench's limit loop --------------------------------------------------------------
@case("limit.time-wrong-p", r"LimitLoop\.time: p: .*shape \(125,\), got: float64, shape \(20,\)")
def _(ctx: Context) -> object:
    loop = LimitLoop.build(ctx.scenario, "pso")
    assert loop is not None
    loop._p = np.zeros(D)
    return loop.time(1)


@case("limit.time-negative-reps", r"LimitLoop\.time: reps must be ≥ 0 \(got -1\)")
def _(ctx: Context) -> object:
    return ctx.limit("pso").time(-1)


# -- the sizes reach C: wrong sizes with valid buffers, straight into the entry points ----
def _status(macro: str) -> str:
    return re.escape(f"{SIZE_STATUS[macro][1]} (C status {SIZE_STATUS[macro][0]})")


def _address(a: np.ndarray) -> int:
    return int(a.ctypes.data)


@case("c-status-swarm_objective-d", _status("RHC_BAD_D"))
def _(ctx: Context) -> object:
    X, J = np.zeros((N, 400)), np.zeros(N)
    objective = ctx.backend("pso").driver._objective  # type: ignore[union-attr]
    check_status(
        "rhc_swarm_objective", objective(N, 400, NP, _address(X), _address(ctx.p), _address(J), 0)
    )
    return None


@case("c-status-swarm_objective-np", _status("RHC_BAD_NP"))
def _(ctx: Context) -> object:
    X, J, p = ctx.X.copy(), np.zeros(N), np.zeros(400)
    objective = ctx.backend("smc-pso").driver._objective  # type: ignore[union-attr]
    check_status(
        "rhc_swarm_objective", objective(N, D, 400, _address(X), _address(p), _address(J), 1)
    )
    return None


@case("c-status-swarm_objective-no-particles", _status("RHC_BAD_N"))
def _(ctx: Context) -> object:
    X, J = ctx.X.copy(), np.zeros(N)
    objective = ctx.backend("rhpso").driver._objective  # type: ignore[union-attr]
    check_status(
        "rhc_swarm_objective", objective(0, D, NP, _address(X), _address(ctx.p), _address(J), 1)
    )
    return None


def _swarm_run_status(ctx: Context, L_given: int, n_randoms: int, n_history: int = 0) -> None:
    backend = ctx.backend("pso")
    o, problem = backend.options, backend.problem
    X, randoms, history = ctx.X.copy(), np.zeros((L, 2, N, D)), np.zeros(L + 2)
    best, cost, seconds = np.zeros(D), np.zeros(1), np.zeros(2)
    status = backend.driver._run(  # type: ignore[union-attr]
        N, D, NP, L_given, _address(problem.lower), _address(problem.upper),
        o.c1, o.c2, o.w_start, o.w_end, o.velocity_clamp, 0, _address(X), _address(ctx.p), 1,
        _address(randoms), n_randoms, _address(best), _address(cost), _address(seconds),
        _address(history) if n_history else None, n_history,
    )  # fmt: skip
    check_status("rhc_swarm_run", status)


@case("c-status-swarm_run-randoms", _status("RHC_BAD_RANDOMS"))
def _(ctx: Context) -> object:
    _swarm_run_status(ctx, L + 1, L * 2 * N * D)  # the buffer holds L generations, not L + 1
    return None


@case("c-status-swarm_run-history", _status("RHC_BAD_HISTORY"))
def _(ctx: Context) -> object:
    _swarm_run_status(ctx, L, L * 2 * N * D, L + 2)  # the history holds L + 2, not L + 1
    return None


@case("c-status-swarm_run-generations", _status("RHC_BAD_L"))
def _(ctx: Context) -> object:
    _swarm_run_status(ctx, -1, 0)
    return None


def _smc_initialise_status(ctx: Context, n: int, n_box_change: int) -> None:
    o, problem, r = ctx.smc.options, ctx.problem, ctx.randoms()
    M, C, R = problem.horizon, o.candidates, o.smc_iterations
    X = np.zeros((max(n, 1), D))
    offsets = r.offsets()
    status = ctx.smc._init(
        n, C, M, R, _address(problem.lower), _address(problem.upper), o.jitter, _address(ctx.p),
        NP, 0, _address(r.box), r.box.size + n_box_change, _address(offsets), offsets.size,
        _address(r.select), r.select.size, _address(r.normals), r.normals.size, _address(X),
    )  # fmt: skip
    check_status("rhc_smc_initialise", status)


@case("c-status-smc_initialise-candidates", _status("RHC_BAD_SMC"))
def _(ctx: Context) -> object:  # more particles than candidates: memcpy past the candidates
    _smc_initialise_status(ctx, ctx.smc.options.candidates + 1, 0)
    return None


@case("c-status-smc_initialise-box", _status("RHC_BAD_SMC_RANDOMS"))
def _(ctx: Context) -> object:
    _smc_initialise_status(ctx, N, 1)
    return None


@case("c-status-smc_pso_run-horizon", _status("RHC_BAD_D"))
def _(ctx: Context) -> object:
    o, problem = ctx.smc.options, ctx.problem
    X, best, cost, seconds = np.zeros((N, 400)), np.zeros(400), np.zeros(1), np.zeros(3)
    status = ctx.smc._run(
        N, o.candidates, 200, o.smc_iterations, L, _address(problem.lower),
        _address(problem.upper), o.jitter, _address(ctx.p), NP, o.c1, o.c2, o.w_start,
        o.w_end, o.velocity_clamp, 1, 0, None, _address(X), _address(best), _address(cost),
        _address(seconds), None, 0,
    )  # fmt: skip
    check_status("rhc_smc_pso_run", status)
    return None


@case("c-status-fleet_run-vehicles", _status("RHC_BAD_K"))
def _(ctx: Context) -> object:
    backend = ctx.backend("pso")
    o, problem = backend.options, backend.problem
    zeros = np.zeros(8)
    status = backend.fleet._run(  # type: ignore[union-attr]
        -1, NP, N, D, L, _address(problem.lower), _address(problem.upper), o.c1, o.c2,
        o.w_start, o.w_end, o.velocity_clamp, 0, *[_address(zeros)] * 3, 0, 0, 0.0,
        *[_address(zeros)] * 6, None, 0,
    )  # fmt: skip
    check_status("rhc_fleet_run", status)
    return None


def _limit_status(ctx: Context, lanes: int, n_z: int, d: int, reps: int) -> None:
    loop = ctx.limit("smc-pso")
    Z, seconds, sink = np.zeros((max(n_z, 1), max(d, 1))), np.zeros(max(reps, 1)), np.zeros(1)
    status = loop._run(
        lanes,
        10,
        10,
        n_z,
        d,
        _address(Z),
        _address(loop._p),
        NP,
        reps,
        _address(seconds),
        _address(sink),
    )
    check_status("rhc_limit_run", status)


@case("c-status-limit_run-d", _status("RHC_BAD_D"))
def _(ctx: Context) -> object:
    _limit_status(ctx, 0, 5, D + 1, 1)
    return None


@case("c-status-limit_run-reps", _status("RHC_BAD_COUNT"))
def _(ctx: Context) -> object:
    _limit_status(ctx, 0, 5, D, -1)
    return None


@case("c-status-limit_run-no-particles", _status("RHC_BAD_N"))
def _(ctx: Context) -> object:  # c % n_z was a division by zero
    _limit_status(ctx, 0, 0, D, 1)
    return None


@case("c-status-limit_run-lanes", _status("RHC_BAD_LANES"))
def _(ctx: Context) -> object:
    _limit_status(ctx, 1, 3, D, 1)
    return None


# -- correct calls: what the sanitizer run watches ----------------------------------------
def _workload_cases(name: str) -> None:
    @case(f"workload-solve[{name}]", ok=True)
    def _(ctx: Context) -> object:
        problem = ctx.problem
        for close in (False, True):
            params = straight_params(problem, others_far=not close)
            p = problem.pack(params)
            for backend in (ctx.backend(name), ctx.backend(name, True)):
                warm = problem.clip(np.full(D, 0.3))
                result = backend.solve(params, warm, np.random.default_rng(7))
                assert result.status.ok
                assert result.cost == problem.evaluate_cost(result.z, p)
        return None

    @case(f"workload-fleet[{name}]", ok=True)
    def _(ctx: Context) -> object:
        backend = ctx.backend(name, True)
        problem = ctx.problem
        warm = problem.clip(np.full(D, 0.3))
        jobs = [
            FleetJob(ctx.params, warm if v else None, np.random.default_rng(v)) for v in range(3)
        ]
        fleet = backend.solve_fleet(jobs)
        alone = [
            backend.solve(job.params, job.warm_start, np.random.default_rng(v))
            for v, job in enumerate(jobs)
        ]
        same([r.inputs for r in fleet], [r.inputs for r in alone])
        return None

    @case(f"workload-particle-costs[{name}]", ok=True)
    def _(ctx: Context) -> object:
        backend, problem = ctx.backend(name), ctx.problem
        for n in (1, 7, 8, N, 17):
            X = np.resize(ctx.X, (n, D)) * 1.5  # some outside the bounds
            costs, ranked = backend.particle_costs(X, ctx.p)
            shared = np.asarray(problem.cost.map(n)(ranked.T, ctx.p)).ravel()
            np.testing.assert_allclose(
                costs, np.where(np.isnan(shared), np.inf, shared), rtol=1e-13
            )
        return None


for _name in SWARMS:
    _workload_cases(_name)


@case("workload-smc", ok=True)
def _(ctx: Context) -> object:
    problem = ctx.problem
    particles = ctx.smc.initialise(ctx.p, 0, ctx.randoms(1))
    assert np.all(particles >= problem.lower) and np.all(particles <= problem.upper)
    assert ctx.smc.initialise(ctx.p, 5).shape == (N, D)
    w = np.random.default_rng(2).random(40)
    index = ctx.smc.systematic_resample(w / w.sum(), 0.999999)
    assert index.min() >= 0 and index.max() < 40
    return None


@case("workload-lanes", ok=True)
def _(ctx: Context) -> object:
    for n in (1, 8, 11):
        Z = np.resize(ctx.X, (n, D))
        J, count = ctx.lanes(Z, ctx.p)
        ref = [np.asarray(o).ravel() for o in ctx.problem.cost_and_count.map(n)(Z.T, ctx.p)]
        np.testing.assert_allclose(J, ref[0], rtol=1e-13)
        same(count, ref[1])
    return None


@case("workload-limit", ok=True)
def _(ctx: Context) -> object:
    for name in ("pso", "smc-pso"):
        loop = ctx.limit(name)
        assert loop.time(1).shape == (1,)
        assert loop.has_lanes and loop.time(1, lanes=True).shape == (1,)
    return None


@case("sanitizer-canary", sanitizer_only=True)
def _(ctx: Context) -> object:
    """The lane code on the last row of a buffer: it reads RHC_W rows, 7 past the end."""
    Z, J, count = np.zeros((200, D)), np.zeros(8), np.zeros(8)
    return ctx.lanes._call(vp(Z[-1:]), ctypes.c_int(D), vp(ctx.p), vp(J), vp(count))


# -- the runner --------------------------------------------------------------------------
def run_cases(
    names: list[str], env: dict[str, str] | None = None, timeout: float = 600
) -> tuple[dict[str, dict[str, str]], str]:
    """Run ``names`` in subprocesses: (outcome per case, all of stderr).

    A subprocess that dies takes the first case it did not report with it (outcome
    ``crash``, with the stderr so far); the rest run on in a new one.
    """
    outcomes: dict[str, dict[str, str]] = {}
    stderr: list[str] = []
    pending = list(names)
    while pending:
        proc = subprocess.run(
            [sys.executable, "-m", "tests.test_c_boundary", *pending],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
        stderr.append(proc.stderr)
        for line in proc.stdout.splitlines():
            if line.startswith(PREFIX):
                record = json.loads(line[len(PREFIX) :])
                outcomes[record["case"]] = record
        rest = [name for name in pending if name not in outcomes]
        if rest:
            outcomes[rest[0]] = {
                "case": rest[0],
                "kind": "crash",
                "message": f"the subprocess died (return code {proc.returncode}) in this "
                f"case; its stderr ends:\n{proc.stderr[-4000:]}",
            }
        pending = rest[1:]
    return outcomes, "".join(stderr)


def check_outcome(name: str, outcome: dict[str, str]) -> None:
    """Assert that case ``name`` did what it declares."""
    expected = CASES[name].raises
    kind, message = outcome["kind"], outcome["message"]
    if expected is None:
        assert kind == "ok", f"{name}: {kind}: {message}"
        return
    assert kind == "ValueError", f"{name}: expected a ValueError, got {kind}: {message}"
    for pattern in expected:
        assert re.search(pattern, message), f"{name}: {message!r} does not match {pattern!r}"


NAMES = [name for name, c in CASES.items() if not c.sanitizer_only]


@pytest.fixture(scope="module")
def outcomes() -> dict[str, dict[str, str]]:
    return run_cases(NAMES)[0]


@pytest.mark.parametrize("name", NAMES)
def test_c_boundary(name: str, outcomes: dict[str, dict[str, str]]) -> None:
    check_outcome(name, outcomes[name])


def test_size_statuses_are_distinct_and_negative() -> None:
    codes = [code for code, _ in SIZE_STATUS.values()]
    assert len(set(codes)) == len(codes) and all(code < 0 for code in codes)
    with pytest.raises(ValueError, match=re.escape("(C status -5)")):
        check_status("f", -5)
    with pytest.raises(RuntimeError, match="f failed with status 2"):
        check_status("f", 2)
    check_status("f", 0)


@pytest.mark.parametrize(
    ("define", "changed", "message"),
    [
        ("#define RHC_SMC_OUT 8", "#define RHC_SMC_OUT 4", "Alg. 2 reads out[3], out[4]"),
        ("#define RHC_D 20", "#define RHC_D 21", "COST is a function of (z (RHC_D), p (RHC_NP))"),
        ("#define RHC_REPAIR_SIZES_OUT1 1", "#define RHC_REPAIR_SIZES_OUT1 2", "one flag"),
    ],
)
def test_static_asserts_guard_the_compiled_sizes(
    problem: RHCProblem, define: str, changed: str, message: str
) -> None:
    """The driver refuses to compile when a generated function's size is not what its
    loops assume (e.g. Alg. 2's out[3], out[4] with fewer than 5 outputs)."""
    compiler = find_compiler()
    assert compiler is not None
    backend = solvers.make("smc-pso", problem, particles=N, generations=L, compiled=False)
    assert isinstance(backend, SwarmBackend)
    f = backend.functions
    functions = [g for g in (f.cost, f.repair, f.initialise) if g is not None]
    source = generate_source(functions, "rhc_sizes", _driver_source(f))
    for text, fails in ((source, False), (source.replace(define, changed), True)):
        assert define in source
        proc = subprocess.run(
            [compiler, "-fsyntax-only", "-x", "c", "-"],
            input=text,
            capture_output=True,
            text=True,
            check=False,
        )
        assert (proc.returncode != 0) is fails, proc.stderr[-2000:]
        assert (message in proc.stderr) is fails, proc.stderr[-2000:]


# -- the sanitizer run -------------------------------------------------------------------
NO_DEEPBIND = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
/* CasADi loads its plugins with RTLD_DEEPBIND, which the ASan runtime refuses. */
void* dlopen(const char* file, int flags) {
  static void* (*real)(const char*, int);
  if (!real) real = (void* (*)(const char*, int))dlsym(RTLD_NEXT, "dlopen");
  return real(file, flags & ~RTLD_DEEPBIND);
}
"""

SANITIZE = "-O0 -g -fno-omit-frame-pointer -fsanitize=address,undefined"


def sanitizer_env(folder: Path) -> dict[str, str]:
    """The environment of a Python process whose compiled libraries are sanitized (or a
    skip naming what is missing).

    The libraries are built with :data:`SANITIZE` into ``folder/cache``
    (``$RHC_TOOLBOX_CFLAGS``, ``$RHC_TOOLBOX_CACHE``; -O0 keeps the compiles short and
    every access in place). Python itself is not instrumented, so the ASan runtime is
    preloaded, with libstdc++ (ASan's ``__cxa_throw`` interceptor needs it at start-up)
    and, before both, a shim that drops RTLD_DEEPBIND from CasADi's ``dlopen`` calls.
    """
    compiler = find_compiler()
    if compiler is None:
        pytest.skip("no C compiler")
    probe = folder / "probe.c"
    probe.write_text("int probe(int* a, int i) { return a[i]; }\n", encoding="utf-8")
    built = subprocess.run(
        [
            compiler,
            *SANITIZE.split(),
            "-fPIC",
            "-shared",
            str(probe),
            "-o",
            str(folder / "probe.so"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    if built.returncode != 0:
        pytest.skip(
            f"{compiler} cannot build with -fsanitize=address,undefined: {built.stderr[:300]}"
        )
    runtimes = []
    for name in ("libasan.so", "libstdc++.so"):
        found = subprocess.run(
            [compiler, f"-print-file-name={name}"], capture_output=True, text=True, check=False
        ).stdout.strip()
        if not os.path.isabs(found) or not os.path.exists(found):
            pytest.skip(f"{compiler} does not know where {name} is (-print-file-name)")
        runtimes.append(found)
    shim_c = folder / "nodeepbind.c"
    shim_c.write_text(NO_DEEPBIND, encoding="utf-8")
    shim = folder / "libnodeepbind.so"
    subprocess.run([compiler, "-shared", "-fPIC", str(shim_c), "-o", str(shim), "-ldl"], check=True)
    return {
        **os.environ,
        "RHC_TOOLBOX_CACHE": str(folder / "cache"),
        "RHC_TOOLBOX_CFLAGS": SANITIZE,
        "LD_PRELOAD": " ".join([str(shim), *runtimes]),
        "ASAN_OPTIONS": "detect_leaks=0:verify_asan_link_order=0:abort_on_error=1",
        "UBSAN_OPTIONS": "halt_on_error=1:abort_on_error=1:print_stacktrace=1",
    }


@pytest.mark.slow
def test_sanitizers_find_no_out_of_bounds_access(tmp_path: Path) -> None:
    env = sanitizer_env(tmp_path)
    start = time.perf_counter()
    outcomes, stderr = run_cases([*NAMES, "sanitizer-canary"], env=env)
    seconds = time.perf_counter() - start
    failures = []
    for name in NAMES:
        try:
            check_outcome(name, outcomes[name])
        except AssertionError as error:
            failures.append(str(error))
    assert not failures, "\n\n".join(failures)
    assert "runtime error:" not in stderr, stderr[-4000:]
    assert list((tmp_path / "cache").glob("*/librhc_smc_pso.so")), "nothing was compiled"
    canary = outcomes["sanitizer-canary"]
    assert canary["kind"] == "crash" and "AddressSanitizer" in canary["message"], canary
    print(f"sanitizer run: {len(NAMES)} cases in {seconds:.1f} s")


def _main(names: list[str]) -> None:
    """Run cases ``names`` in this process, one JSON line on stdout per case."""
    ctx = Context()
    for name in names:
        try:
            CASES[name].run(ctx)
            kind, message = "ok", ""
        except ValueError as error:
            kind, message = "ValueError", str(error)
        except Exception as error:  # reported, not raised: the next cases still run
            kind, message = type(error).__name__, f"{error}\n{traceback.format_exc()}"
        print(PREFIX + json.dumps({"case": name, "kind": kind, "message": message}), flush=True)


if __name__ == "__main__":
    _main(sys.argv[1:])
