"""Generated C: agreement with the CasADi VM, cache keying, the compiled swarm loop,
and the fallback when no compiler exists."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.config.options import PSOOptions, RHPSOOptions, SMCPSOOptions
from rhc_toolbox.control.codegen import CompilerMissingWarning, compile_library
from rhc_toolbox.control.problem import BatchEvaluator, RHCProblem, map_particles
from rhc_toolbox.solvers.collision import collision_repair_function
from rhc_toolbox.solvers.rhpso import heading_repair_function
from rhc_toolbox.solvers.smc import penultimate_function
from rhc_toolbox.solvers.swarm import run_swarm, uniform_particles
from tests.helpers import straight_params


def test_compiled_functions_agree_with_the_virtual_machine(problem: RHCProblem) -> None:
    functions = [
        problem.tracking_cost,
        problem.cost,
        problem.collision_count,
        problem.cost_and_count,
        collision_repair_function(problem, 1e-6),
        heading_repair_function(problem),
        penultimate_function(problem),
    ]
    n = 40
    library = compile_library([map_particles(f, n) for f in functions], "agreement")
    assert library is not None
    rng = np.random.default_rng(0)
    for close in (False, True):
        p = problem.pack(straight_params(problem, others_far=not close))
        Z = uniform_particles(n, problem.lower, problem.upper, rng)
        for f in functions:
            compiled = BatchEvaluator(library.function(f"{f.name()}_x{n}"), n).evaluate(Z, p)
            virtual = problem.batch(f, n).evaluate(Z, p)
            for a, b in zip(compiled, virtual, strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=f.name())


def test_cache_key_follows_the_problem(problem: RHCProblem) -> None:
    same = compile_library([problem.tracking_cost], "keyed")
    again = compile_library([RHCProblem(problem.settings).tracking_cost], "keyed")
    assert same is not None and again is not None and same.path == again.path
    for change in ({"gamma": 3.0}, {"horizon": 11}, {"n_others": 2}, {"Q": (0.2, 0.2, 0.03)}):
        other = RHCProblem(dataclasses.replace(problem.settings, **change))
        lib = compile_library([other.tracking_cost], "keyed")
        assert lib is not None and lib.path != same.path, change


@pytest.mark.parametrize(
    ("name", "options"),
    [
        ("pso", PSOOptions(particles=12, generations=9)),
        ("rhpso", RHPSOOptions(particles=12, generations=9)),
        ("smc-pso", SMCPSOOptions(particles=12, generations=9, candidates=12)),
    ],
)
def test_compiled_loop_matches_numpy_loop(
    problem: RHCProblem, name: str, options: PSOOptions
) -> None:
    solver = solvers.make(name, problem, options)
    assert solver.compiled  # type: ignore[attr-defined]
    p = problem.pack(straight_params(problem, others_far=False))
    rng = np.random.default_rng(5)
    X = uniform_particles(options.particles, problem.lower, problem.upper, rng)
    randoms = rng.random((options.generations, 2, *X.shape))
    c_out, _ = solver.driver.run(  # type: ignore[attr-defined]
        X.copy(), p, problem.lower, problem.upper, options, 1, True, randoms
    )
    clock = solvers.swarm.Clock()
    py_out = run_swarm(
        lambda Z: solver.objective(Z, p, clock),  # type: ignore[attr-defined]
        X.copy(), problem.lower, problem.upper, options, rng, randoms,
    )  # fmt: skip
    np.testing.assert_allclose(c_out.best, py_out.best, rtol=1e-12, atol=1e-12)
    assert c_out.best_cost == pytest.approx(py_out.best_cost, rel=1e-12)


def test_missing_compiler_falls_back_with_one_warning(
    problem: RHCProblem, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("RHC_TOOLBOX_CACHE", str(tmp_path / "cache"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        solver = solvers.make("pso", problem, particles=8, generations=3)
    assert [w.category for w in caught] == [CompilerMissingWarning]
    assert not solver.compiled  # type: ignore[attr-defined]
    result = solver.solve(straight_params(problem), None, np.random.default_rng(0))
    assert result.status.ok


def test_compiled_can_be_switched_off(problem: RHCProblem) -> None:
    solver = solvers.make("smc-pso", problem, particles=8, generations=3, compiled=False)
    assert not solver.compiled  # type: ignore[attr-defined]
    assert solver.solve(straight_params(problem), None, np.random.default_rng(0)).status.ok
