"""Sizes and counts from the command line (issue 20): every limit refused in one line with
exit 2 and nothing written, at load time; the limit itself accepted; a backend's errors
named by its own keys; the notice before a long compile; an interrupted compile leaves
nothing in the cache."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers import HANG_GUARD_S, assert_one_line_error, run_cli


def sets(*assignments: str) -> list[str]:
    """``--set`` arguments of ``assignments``."""
    return [arg for kv in assignments for arg in ("--set", kv)]


REFUSED = [
    (
        ["--set", "controller.horizon=101"],
        "controller.horizon: must be an integer in 1..100 (got 101)",
    ),
    (["--set", "controller.horizon=1000000"], "controller.horizon: must be an integer in 1..100"),
    (["--set", "duration=86401"], "duration: must be a number in (0, 86400] s"),
    (["--set", "duration=1e7"], "at most 24 h of simulated time (got 1e+07)"),
    (
        ["--set", "duration=86400", "--set", "controller.dt=0.01"],
        "duration: with controller.dt = 0.01 s and 4 vehicles the run would record 7.8 GiB "
        "(limit 1 GiB): duration must be in (0, 11092.37] s (got 86400)",
    ),
    (
        ["swarm16-gyre", "--set", "vehicles.count=65"],
        "vehicles.count: must be an integer in 1..64 (got 65)",
    ),
    (
        ["swarm16-gyre", "--set", "vehicles.count=200"],
        "vehicles.count: must be an integer in 1..64",
    ),
    (
        ["swarm16-gyre", "--set", "vehicles.count=64", "--set", "controller.horizon=11"],
        "controller.horizon: horizon × (vehicles + 1) must be ≤ 650, the generated C grows with "
        "it and compiles for minutes beyond: with 64 vehicles, horizon must be in 1..10 "
        "(got 11, size 715)",
    ),
    (["--set", "solver.particles=10001"], "solver.particles: must be an integer in 2..10000"),
    (
        ["--solver", "pso", "--set", "solver.particles=1000000"],
        "solver.particles: must be an integer in 2..10000 (got 1000000)",
    ),
    (["--set", "solver.candidates=10001"], "solver.candidates: must be an integer in 2..10000"),
    (["--set", "solver.generations=0"], "solver.generations: must be an integer in 1..10000"),
    (["--solver", "pso", "--set", "solver.generations=0"], "solver.generations: must be an"),
    (["--solver", "rhpso", "--set", "solver.generations=10001"], "(got 10001)"),
    (["--set", "solver.smc_iterations=-1"], "solver.smc_iterations: must be an integer in 0..1000"),
    (["--set", "solver.smc_iterations=1001"], "(0: no SMC rounds) (got 1001)"),
    (["--solver", "ipopt", "--set", "solver.max_iter=0"], "solver.max_iter: must be an integer in"),
    (["--solver", "ipopt", "--set", "solver.max_iter=3000000000"], "in 1..10000 (got 3000000000)"),
    # a key the chosen backend does not read: an invalid value is still an error
    (["--solver", "pso", "--set", "solver.candidates=0"], "solver.candidates: must be an integer"),
    # the chosen backend's own error comes first (pso is registered before ipopt)
    (
        ["--solver", "ipopt", "--set", "solver.max_iter=0", "--set", "solver.particles=1"],
        "solver.max_iter:",
    ),
    # smc-pso chosen: its own relation names its own key
    (["--set", "solver.particles=200"], "solver.candidates: must be ≥ particles = 200 (got 100)"),
]


@pytest.mark.parametrize(("args", "words"), REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_a_size_beyond_its_limit_is_refused_in_one_line(
    tmp_path: Path, args: list[str], words: str
) -> None:
    out = tmp_path / "out"
    line = assert_one_line_error(run_cli("run", *args, "--out", str(out)))
    assert words in line
    assert not out.exists() and not list(tmp_path.iterdir())


ACCEPTED = [
    ["--set", "controller.horizon=100"],
    ["--set", "duration=86400"],
    ["--set", "duration=11092.37", "--set", "controller.dt=0.01"],  # the record's limit
    ["swarm16-gyre", "--set", "vehicles.count=64"],
    ["swarm16-gyre", "--set", "vehicles.count=12", "--set", "controller.horizon=50"],
    ["--set", "solver.particles=10000", "--set", "solver.candidates=10000"],
    ["--set", "solver.generations=10000", "--set", "solver.smc_iterations=1000"],
    ["--set", "solver.generations=1"],
    ["--set", "solver.smc_iterations=0"],  # the ablation's "SMC off"
    ["--set", "solver.name=ipopt", "--set", "solver.max_iter=10000"],
    # pso does not read candidates: smc-pso's candidates ≥ particles is not its concern
    ["--set", "solver.name=pso", "--set", "solver.particles=200"],
    ["--set", "solver.name=pso", "--set", "solver.particles=10000"],
    # kalman does not read the observer's keys, whose combination is unstable
    sets("estimator.name=kalman", "estimator.lambda_c=0.5", "estimator.K_c=10"),
]


@pytest.mark.parametrize("args", ACCEPTED, ids=[" ".join(a) for a in ACCEPTED])
def test_a_size_at_its_limit_loads(args: list[str]) -> None:
    """Loaded and checked by check-gains (which takes ``--set``, builds no solver and
    exits 0 or 1), not run: a run at the limit takes minutes, which the limits are about."""
    proc = run_cli("check-gains", *args, "--samples", "0", "--json")
    assert proc.returncode in (0, 1), proc.stderr
    assert "error" not in proc.stderr
    assert "holds" in json.loads(proc.stdout)


def test_the_observer_refuses_the_unstable_pair_it_reads(tmp_path: Path) -> None:
    args = ["--estimator", "observer", "--set", "estimator.lambda_c=0.5"]
    line = assert_one_line_error(run_cli("run", *args, "--set", "estimator.K_c=10"))
    assert "estimator.K_c: with lambda_c = 0.5 the observer is unstable" in line


def test_compare_solvers_refuses_a_listed_backend_before_recording(tmp_path: Path) -> None:
    """pso records; smc-pso is listed and does not accept 200 particles with 100 candidates."""
    out = tmp_path / "out"
    args = ["--source", "pso", "--solvers", "pso,smc-pso", "--set", "solver.particles=200"]
    line = assert_one_line_error(
        run_cli("compare-solvers", *args, "--out", str(out), timeout=HANG_GUARD_S)
    )
    assert "solver.candidates: must be ≥ particles = 200 (got 100)" in line
    assert not out.exists()  # refused before pso recorded anything


def _fake_compiler(folder: Path, body: str) -> Path:
    script = folder / "fake-cc"
    script.write_text(f"#!/bin/sh\n{body}\n", encoding="utf-8")
    script.chmod(0o755)
    return script


def test_a_long_compile_is_announced_once_on_a_cache_miss(tmp_path: Path) -> None:
    """A compiler that fails: the notice (estimated from the source, ≈ 0.8 MB here) comes
    once before the two attempts, then the fallback warning; the run completes."""
    env = {
        **os.environ,
        "CC": str(_fake_compiler(tmp_path, "exit 1")),
        "RHC_TOOLBOX_CACHE": str(tmp_path / "cache"),
    }
    args = sets("controller.horizon=50", "duration=0.2", "solver.particles=4")
    args += sets("solver.candidates=4", "solver.generations=1")
    proc = subprocess.run(
        [sys.executable, "-m", "rhc_toolbox.cli", "run", "--quiet", *args],
        capture_output=True,
        text=True,
        check=False,
        env=env,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2, proc.stderr
    notice, warning = lines
    assert notice.startswith(
        "rhc-toolbox: compiling the smc-pso solver (horizon 50, 3 other vehicles, 4 particles) "
        "(first use of this problem size, about "
    )
    estimate = float(notice.rsplit("about ", 1)[1].removesuffix(" s)"))  # from the size
    assert 10 < estimate < 60
    assert warning.startswith("rhc-toolbox: warning: compiling rhc_smc_pso failed")


def test_ctrl_c_during_a_compile_leaves_nothing_in_the_cache(tmp_path: Path) -> None:
    cache, out = tmp_path / "cache", tmp_path / "out"
    env = {
        **os.environ,
        "CC": str(_fake_compiler(tmp_path, "exec sleep 120")),
        "RHC_TOOLBOX_CACHE": str(cache),
    }
    proc = subprocess.Popen(
        [sys.executable, "-m", "rhc_toolbox.cli", "run", "--quiet", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 120
    while not list(cache.glob("*/.tmp-*.so")) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert list(cache.glob("*/.tmp-*.so")), "the compile never started"
    proc.send_signal(signal.SIGINT)
    stderr = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, stderr
    lines = [line for line in stderr.splitlines() if not line.startswith("rhc-toolbox: compiling")]
    assert lines == ["rhc-toolbox: interrupted; nothing partial was written"]
    assert not out.exists()
    assert [p for p in cache.rglob("*") if p.is_file()] == []
