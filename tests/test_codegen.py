"""Generated C: agreement with the CasADi VM, cache keying, the compiled swarm loop,
and the fallback when no compiler exists."""

from __future__ import annotations

import dataclasses
import itertools
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.config.options import PSOOptions, RHPSOOptions, SMCPSOOptions
from rhc_toolbox.control import codegen
from rhc_toolbox.control.codegen import CompilerMissingWarning, compile_library
from rhc_toolbox.control.problem import BatchEvaluator, RHCProblem, map_particles
from rhc_toolbox.solvers.base import REPAIR_STATS, RepairStats
from rhc_toolbox.solvers.collision import collision_repair_function
from rhc_toolbox.solvers.rhpso import heading_repair_function
from rhc_toolbox.solvers.smc import penultimate_function
from rhc_toolbox.solvers.swarm import RepairTally, run_swarm, uniform_particles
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


def twice() -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function("twice", [x], [2 * x])


def fake_compiler(folder: Path, body: str) -> Path:
    """A ``$CC`` that runs the shell ``body`` (called with the toolbox's flags, the
    source, ``-o`` and the library)."""
    script = folder / "fake-cc"
    script.write_text(f"#!/bin/sh\n{body}\n", encoding="utf-8")
    script.chmod(0o755)
    return script


def test_the_estimate_follows_the_documented_fit() -> None:
    estimate = codegen.estimated_compile_seconds
    assert estimate(0) == 0.0
    assert estimate(1_000_000) == pytest.approx(codegen.COMPILE_SECONDS_PER_MB)
    sizes = [82_081, 189_276, 539_326, 1_110_063, 1_619_376, 2_181_634]  # sources of the fit
    measured = [0.86, 3.17, 10.17, 27.87, 49.39, 132.99]  # s, their gcc wall times
    for size, seconds in zip(sizes, measured, strict=True):
        assert seconds / 1.5 < estimate(size) < seconds * 1.5, size
    assert all(estimate(a) < estimate(b) for a, b in itertools.pairwise(sizes))


def test_a_long_compile_is_announced_on_a_cache_miss_only(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("RHC_TOOLBOX_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(codegen, "NOTICE_SECONDS", 0.0)
    assert compile_library([twice()], "announced", what="the doubling function") is not None
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1
    assert err[0].startswith(
        "rhc-toolbox: compiling the doubling function (first use of this problem size, about "
    )
    assert compile_library([twice()], "announced") is not None  # cached: silent
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(codegen, "NOTICE_SECONDS", 3.0)
    assert compile_library([twice()], "quick") is not None  # a miss, but estimated < 3 s
    assert capsys.readouterr().err == ""


def test_a_failed_compile_leaves_nothing_in_the_cache(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("RHC_TOOLBOX_CACHE", str(cache))
    monkeypatch.setenv("CC", str(fake_compiler(tmp_path, "echo broken >&2; exit 1")))
    with pytest.warns(CompilerMissingWarning, match="broken"):
        assert compile_library([twice()], "failing") is None
    assert [p for p in cache.rglob("*") if p.is_file()] == []


COMPILE = (
    "import casadi as ca; from rhc_toolbox.control.codegen import compile_library; "
    "x = ca.SX.sym('x'); compile_library([ca.Function('twice', [x], [2 * x])], 'killed')"
)


def interrupted_compile(tmp_path: Path, sig: signal.Signals) -> Path:
    """Start a compile with a compiler that sleeps, send ``sig`` once its temporaries are
    in the cache and return the cache folder."""
    cache = tmp_path / "cache"
    env = {
        **os.environ,
        "CC": str(fake_compiler(tmp_path, "exec sleep 120")),
        "RHC_TOOLBOX_CACHE": str(cache),
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", COMPILE],
        env=env,
        stderr=subprocess.PIPE,
        start_new_session=True,  # its own process group: the sleeping compiler goes too
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while len(list(cache.glob("*/.tmp-*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(list(cache.glob("*/.tmp-*"))) == 2, "the compile never started"
    if sig == signal.SIGKILL:  # the process and the compiler at once, as a crash would
        os.killpg(proc.pid, sig)
    else:  # Ctrl-C reaches Python, which stops the compiler itself
        proc.send_signal(sig)
    proc.communicate(timeout=60)
    assert proc.returncode == -sig
    return cache


def test_ctrl_c_during_a_compile_leaves_no_file(tmp_path: Path) -> None:
    cache = interrupted_compile(tmp_path, signal.SIGINT)
    assert [p for p in cache.rglob("*") if p.is_file()] == []


def test_a_killed_compile_leaves_only_temporaries_which_are_swept_later(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    cache = interrupted_compile(tmp_path, signal.SIGKILL)
    left = sorted(p for p in cache.rglob("*") if p.is_file())
    assert len(left) == 2 and all(p.name.startswith(".tmp-") for p in left), left
    assert not list(cache.glob("*/libkilled.so")) and not list(cache.glob("*/killed.c"))
    assert (
        max(p.stat().st_size for p in left if p.suffix == ".so") == 0
    )  # the library never written
    folder = left[0].parent
    legacy = [folder / ".libkilled.abcdefgh.so", folder / "killed.c"]  # earlier versions'
    for path in legacy:
        path.write_text("partial", encoding="utf-8")
    fresh = folder / ".tmp-fresh.c"  # a compile running now in another process
    fresh.write_text("int x;", encoding="utf-8")
    hours_ago = time.time() - 2 * 3600
    for path in [*left, *legacy]:
        os.utime(path, (hours_ago, hours_ago))
    monkeypatch.setenv("RHC_TOOLBOX_CACHE", str(cache))
    assert compile_library([twice()], "next") is not None  # a miss: sweeps the cache
    remaining = {p.name for p in cache.rglob("*") if p.is_file()}
    assert remaining == {".tmp-fresh.c", "next.c", "libnext.so"}


def test_compiled_loop_counts_the_repairs_the_numpy_loop_counts(problem: RHCProblem) -> None:
    """The driver's repair statistics (after the history in its diagnostics buffer) are
    the numpy loop's :class:`RepairTally` for the same particles and random numbers."""
    options = SMCPSOOptions(particles=16, generations=12, candidates=16)
    solver = solvers.make("smc-pso", problem, options)
    p = problem.pack(straight_params(problem, others_far=False))
    rng = np.random.default_rng(7)
    X = uniform_particles(options.particles, problem.lower, problem.upper, rng)
    randoms = rng.random((options.generations, 2, *X.shape))
    L = options.generations
    buffer = np.zeros(L + 1 + REPAIR_STATS)
    solver.driver.run(  # type: ignore[attr-defined]
        X.copy(), p, problem.lower, problem.upper, options, 1, True, randoms, history=buffer
    )
    tally = RepairTally(options.particles)
    history = np.zeros(L + 1)
    clock = solvers.swarm.Clock()
    run_swarm(
        lambda Z: solver.objective(Z, p, clock, tally),  # type: ignore[attr-defined]
        X.copy(), problem.lower, problem.upper, options, rng, randoms, history, tally,
    )  # fmt: skip
    np.testing.assert_allclose(buffer[: L + 1], history, rtol=1e-12)
    c_stats, py_stats = (RepairStats.from_values(v) for v in (buffer[L + 1 :], tally.values()))
    assert c_stats.attempted > 0  # the test sees repairs
    for name in ("attempted_by_depth", "applied_by_depth", "attempted_by_step", "applied_by_step"):
        np.testing.assert_array_equal(getattr(c_stats, name), getattr(py_stats, name))
    assert (c_stats.attempted, c_stats.applied, c_stats.best_repaired) == (
        py_stats.attempted,
        py_stats.applied,
        py_stats.best_repaired,
    )
    np.testing.assert_allclose(
        [c_stats.best_du0, c_stats.best_domega0], [py_stats.best_du0, py_stats.best_domega0],
        rtol=1e-12, atol=1e-12,
    )  # fmt: skip
