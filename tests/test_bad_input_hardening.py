"""Hardening, second round (issue 34): numbers beyond float range, 64-bit seeds, names
that would leave the output folder or forge a line, bounds from what the code can do
(forecast refresh, Kalman noise, grid speeds, workers, runs, disk), SIGTERM as clean as
Ctrl-C, a full disk and two writers of one folder — each one line and exit 2 before any
work, or a clean exit with nothing left half-written."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rhc_toolbox import cli
from rhc_toolbox.config.convert import SEED_LIMIT, seed_value
from rhc_toolbox.config.parse import MAX_NAME_BYTES, scenario_name
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.experiments import budget, pool
from rhc_toolbox.experiments import study as study_module
from rhc_toolbox.experiments.study import check_disk, check_workers, run_study
from rhc_toolbox.experiments.studyfile import MAX_RUNS_PER_CELL, read_study
from rhc_toolbox.files import output_lock
from rhc_toolbox.scenarios import load_scenario
from rhc_toolbox.world.gridfile import MAX_GRID_SPEED, read_grid
from tests.helpers import HANG_GUARD_S, assert_one_line_error, run_cli, straight_params

HUGE = 10**309  # beyond float range: float(HUGE) raises OverflowError


def one_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """``main(argv)`` in this process: exit 2 and one ``rhc-toolbox: error:`` line."""
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rhc-toolbox: error: "), err
    return lines[0]


# --- numbers and seeds ---------------------------------------------------------------


@pytest.mark.parametrize(
    "field",
    ["duration", "controller.Q", "current.speed", "vehicles.radius", "solver.c1"],
)
def test_an_integer_beyond_float_range_is_a_named_error_not_an_overflow(field: str) -> None:
    value: Any = [HUGE, 1, 1] if field == "controller.Q" else HUGE
    with pytest.raises(ScenarioError) as caught:
        load_scenario("paper-square", **{field: value})
    assert caught.value.field.startswith(field)
    assert "must be a finite number" in caught.value.message
    assert "about 310 digits" in caught.value.message  # not the 310 digits themselves


def test_a_layout_number_beyond_float_range_is_a_named_error() -> None:
    layout = {"shape": "line", "spacing": HUGE}
    with pytest.raises(ScenarioError) as caught:
        load_scenario("paper-square", **{"formation.patterns.line": layout})
    assert caught.value.field.endswith("spacing") and "finite" in caught.value.message


@pytest.mark.parametrize(
    "seed", [-1, SEED_LIMIT, 2**70, HUGE, 10**5000], ids=["-1", "2^64", "2^70", "1e309", "1e5000"]
)
def test_a_seed_outside_64_bits_is_refused_not_wrapped(seed: int) -> None:
    with pytest.raises(ScenarioError) as caught:
        seed_value(seed)
    assert caught.value.message.startswith("must be an integer in 0..2**64 - 1")
    assert len(str(caught.value)) < 120  # a 5,000-digit seed is described by its size


def test_the_largest_64_bit_seed_is_accepted() -> None:
    assert seed_value(SEED_LIMIT - 1) == SEED_LIMIT - 1
    assert load_scenario("paper-square", seed=SEED_LIMIT - 1).seed == SEED_LIMIT - 1


# --- names ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "said"),
    [
        ("../../escape/evil", "'/'"),
        ("a\nrhc-toolbox: error: forged", r"'\n'"),
        ("nul\x00byte", r"'\x00'"),
        (".hidden", "must start with a letter or digit"),
        ("-dash", "must start with a letter or digit"),
        ("with space", "' '"),
        ("a" * (MAX_NAME_BYTES + 1), f"at most {MAX_NAME_BYTES} bytes"),
        ("ä" * 51, "(got 102)"),  # 51 characters, 102 bytes
        ("", "non-empty"),
    ],
)
def test_a_name_that_cannot_be_a_folder_name_is_refused(name: str, said: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario("paper-square", name=name)
    assert caught.value.field == "name" and said in caught.value.message


@pytest.mark.parametrize("name", ["paper-square", "Szenario_ä.2+b", "a" * MAX_NAME_BYTES])
def test_a_name_of_letters_digits_and_punctuation_is_kept(name: str) -> None:
    assert scenario_name(name) == name


def test_a_name_that_escapes_runs_is_one_line_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "deep").mkdir()
    monkeypatch.chdir(tmp_path / "deep")
    proc = run_cli("run", "--set", 'name="../../escape/evil"', "--quiet")
    assert "name: must hold only letters" in assert_one_line_error(proc)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["deep"]


@pytest.mark.parametrize(
    ("text", "shown"),
    [
        ("name: a\nrhc-toolbox: error: forged", r"name: a\nrhc-toolbox: error: forged"),
        ("x\x00y\rz\x1b[2J", r"x\x00y\rz\x1b[2J"),
        ("got " + "7" * 300, "got 777777…777 (300 digits)"),
        ("got 1234567890 and ünïcode", "got 1234567890 and ünïcode"),
    ],
)
def test_an_error_line_is_one_printable_line(text: str, shown: str) -> None:
    assert cli.one_line(text) == shown


# --- bounds from what the code can do ------------------------------------------------

VORTEX = {"circulation": 1.0, "core_radius": 1.0, "centre": [0.0, 0.0]}


@pytest.mark.parametrize("refresh", [1e-300, 0.1, 0.19999])
def test_a_forecast_refresh_shorter_than_a_step_is_refused(refresh: float) -> None:
    """A refresh below δt drew every forecast up to ⌊k·δt/refresh⌋: 18.5 GB at 1e-300."""
    table = {"kind": "vortex", "vortex": VORTEX, "refresh": refresh, "error_speed": 1.0}
    with pytest.raises(ScenarioError) as caught:
        load_scenario("paper-square", forecast=table)
    assert caught.value.field == "forecast.refresh"
    assert "at least controller.dt = 0.2 s" in caught.value.message


@pytest.mark.parametrize("refresh", [0.0, 0.2, 5.0])
def test_a_forecast_refresh_of_zero_or_at_least_a_step_is_accepted(refresh: float) -> None:
    table = {"kind": "vortex", "vortex": VORTEX, "refresh": refresh}
    assert load_scenario("paper-square", forecast=table).forecast.refresh == refresh


@pytest.mark.parametrize(
    ("key", "value", "said"),
    [
        ("Q", [1e308, 1.0, 1.0, 1.0], "within ±1e+06"),
        ("R", [1.0, 2e6], "within ±1e+06"),
        ("initial_current_std", 1e300, "(0, 10] m/s"),
        ("position_std_floor", 1e9, "(0, 1e3] m"),
    ],
)
def test_kalman_noise_beyond_the_physics_is_refused(key: str, value: Any, said: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario("paper-square", **{"estimator.name": "kalman", f"estimator.{key}": value})
    assert caught.value.field == f"estimator.{key}" and said in caught.value.message


def test_kalman_noise_at_the_bound_is_accepted() -> None:
    scenario = load_scenario(
        "paper-square", **{"estimator.name": "kalman", "estimator.Q": [1e6, 1e6, 1.0, 1.0]}
    )
    assert scenario.estimator.name == "kalman"


@pytest.mark.parametrize("speed", [1e300, -101.0, MAX_GRID_SPEED * 1.01])
def test_a_grid_file_faster_than_any_current_is_refused(tmp_path: Path, speed: float) -> None:
    x, y, t = np.linspace(0, 10, 3), np.linspace(0, 10, 3), np.array([0.0, 1.0])
    u = np.zeros((2, 3, 3))
    u[1, 2, 0] = speed
    path = tmp_path / "fast.npz"
    np.savez(path, x=x, y=y, t=t, u=u, v=np.zeros_like(u))
    with pytest.raises(ScenarioError) as caught:
        read_grid(str(path))
    assert f"within ±{MAX_GRID_SPEED:g} m/s" in caught.value.message


def test_a_grid_file_at_the_speed_bound_with_land_is_accepted(tmp_path: Path) -> None:
    x, y, t = np.linspace(0, 10, 3), np.linspace(0, 10, 3), np.array([0.0, 1.0])
    u = np.full((2, 3, 3), -MAX_GRID_SPEED)
    u[0, 0, 0] = np.nan  # land
    path = tmp_path / "ok.npz"
    np.savez(path, x=x, y=y, t=t, u=u, v=np.zeros_like(u))
    assert np.nanmin(read_grid(str(path)).u) == -MAX_GRID_SPEED


@pytest.mark.parametrize("workers", [0, -1, pool.max_workers() + 1, 100_000])
def test_workers_beyond_a_few_per_core_are_refused_with_the_reason(workers: int) -> None:
    with pytest.raises(ScenarioError) as caught:
        check_workers(workers, "--workers")
    cores = pool.usable_cores()
    assert f"must be an integer in 1..{pool.WORKERS_PER_CORE * cores}" in caught.value.message
    assert f"{cores} core" in caught.value.message and "CPU-bound" in caught.value.message


def test_workers_up_to_the_bound_are_accepted() -> None:
    for workers in (None, 1, pool.max_workers()):
        check_workers(workers, "--workers")


TINY = """\
name = "tiny"
base = "paper-square"
runs = 2
workers = {workers}
[set]
duration = 0.4
"solver.name" = "pso"
"solver.particles" = 4
"solver.generations" = 2
"""


def test_a_study_file_asking_for_too_many_workers_is_refused(tmp_path: Path) -> None:
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY.format(workers=pool.max_workers() + 1))
    with pytest.raises(ScenarioError) as caught:
        run_study(spec, tmp_path / "out", progress=False)
    assert caught.value.field == "workers"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("runs", [0, MAX_RUNS_PER_CELL + 1, 1_000_000_000])
def test_runs_beyond_the_bound_are_refused_before_anything_is_planned(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, runs: int
) -> None:
    def no_plan(*args: Any) -> None:
        raise AssertionError("planned before the runs were checked")

    monkeypatch.setattr(study_module, "plan", no_plan)
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY.format(workers=1))
    with pytest.raises(ScenarioError) as caught:
        run_study(spec, tmp_path / "out", runs=runs, progress=False)
    assert caught.value.field == "--runs"
    assert f"1..{MAX_RUNS_PER_CELL}" in caught.value.message


def test_a_study_file_with_too_many_runs_is_refused_at_read(tmp_path: Path) -> None:
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY.format(workers=1).replace("runs = 2", f"runs = {10**12}"))
    with pytest.raises(ScenarioError) as caught:
        read_study(spec)
    assert caught.value.field == "runs" and "(got more)" in caught.value.message


def test_a_study_that_cannot_fit_on_the_disk_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each run may take its record (226 B per vehicle and step, and the pairs) and a
    summary: 2 runs of 2 steps and 4 vehicles need ≤ 2·(2·(4·226 + 6·8 + 16) + 4096) B."""
    spec = read_study(_tiny(tmp_path))
    plans = study_module.plan(spec, False)
    need = 2 * (2 * (4 * 226 + 6 * 8 + 16) + study_module.SUMMARY_BYTES)
    usage = type("Usage", (), {"free": need - 1})
    monkeypatch.setattr(study_module.shutil, "disk_usage", lambda path: usage)
    with pytest.raises(ScenarioError) as caught:
        check_disk(tmp_path, plans)
    assert caught.value.field == "--runs" and "2 runs may need up to" in caught.value.message
    usage.free = need
    check_disk(tmp_path, plans)


def _tiny(tmp_path: Path) -> Path:
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY.format(workers=1))
    return spec


def test_a_pool_of_one_task_runs_it_in_this_process() -> None:
    """No idle process is forked for fewer tasks than workers (30 for 8 runs before)."""
    assert list(pool.pool_outcomes([0], 8, _pid)) == [os.getpid()]


def _pid(task: int) -> int:
    return os.getpid()


# --- a full disk ---------------------------------------------------------------------


def test_a_full_disk_is_one_line_and_leaves_nothing_partial(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from rhc_toolbox.sim.result import SimulationResult

    def full(self: SimulationResult, folder: Path) -> None:
        (Path(folder) / "result.npz").write_bytes(b"half")
        raise OSError(errno.ENOSPC, "No space left on device", str(folder / "result.npz"))

    monkeypatch.setattr(SimulationResult, "save", full)
    out = tmp_path / "run"
    argv = ["run", "--set", "duration=0.4", "--quiet", "--out", str(out)]
    line = one_error(capsys, argv)
    assert line.startswith("rhc-toolbox: error: disk full writing ")
    assert "No space left on device; nothing partial was written" in line
    assert list(tmp_path.iterdir()) == []  # no staging folder, no lock, no run folder


def test_another_os_error_is_not_taken_for_a_full_disk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rhc_toolbox.sim.result import SimulationResult

    def broken(self: SimulationResult, folder: Path) -> None:
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(SimulationResult, "save", broken)
    with pytest.raises(OSError, match="Input/output error"):
        cli.main(["run", "--set", "duration=0.4", "--quiet", "--out", str(tmp_path / "r")])


# --- two writers of one folder -------------------------------------------------------


def test_a_second_writer_of_one_folder_refuses_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The second ``run`` into a folder another command is writing refuses (a lock); the
    first keeps writing. The lock is gone once the first ends."""
    from rhc_toolbox.sim import loop

    def never(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("simulated although the folder is another command's")

    out = tmp_path / "run"
    argv = ["run", "--set", "duration=0.4", "--quiet", "--out", str(out)]
    with output_lock(out, "--out"):
        monkeypatch.setattr(loop, "simulate", never)
        line = one_error(capsys, argv)
        assert line == (
            f"rhc-toolbox: error: --out: another rhc-toolbox command is writing {str(out)!r}; "
            "wait for it to end or give another folder"
        )
        monkeypatch.undo()
    assert not (tmp_path / ".run.lock").exists()
    assert cli.main(argv) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_lock_is_released_when_its_holder_dies(tmp_path: Path) -> None:
    """A killed holder (no clean-up at all) never leaves the folder locked: the kernel
    drops an flock with its process."""
    target = tmp_path / "out"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time, pathlib\n"
            "from rhc_toolbox.files import output_lock\n"
            f"with output_lock(pathlib.Path({str(target)!r}), '--out'):\n"
            "    print('held', flush=True); time.sleep(600)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    with pytest.raises(ScenarioError), output_lock(target, "--out"):
        pass
    holder.kill()
    holder.wait(timeout=HANG_GUARD_S)
    with output_lock(target, "--out"):
        pass


# --- SIGTERM -------------------------------------------------------------------------


def test_sigterm_during_run_plot_leaves_no_staging_folder(tmp_path: Path) -> None:
    """SIGTERM is taken like Ctrl-C: exit 143, one line, and no hidden ``.NAME.*``
    staging folder (which ``summarize`` counted as a run) nor lock left."""
    out = tmp_path / "plotrun"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rhc_toolbox.cli",
            "run",
            "--plot",
            "--set",
            "duration=600",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stderr is not None
    seen, deadline = b"", time.monotonic() + HANG_GUARD_S
    while time.monotonic() < deadline and not re.search(rb"\d+/\d+ steps|\| *\d+/", seen):
        chunk = os.read(proc.stderr.fileno(), 256)
        if not chunk:
            break
        seen += chunk
    proc.send_signal(signal.SIGTERM)
    rest = proc.communicate(timeout=HANG_GUARD_S)[1]
    text = (seen + rest).decode()
    assert proc.returncode == 143, text[-800:]
    assert "Traceback" not in text
    lines = [line for line in text.replace("\r", "\n").splitlines() if "rhc-toolbox:" in line]
    assert lines == ["rhc-toolbox: terminated; nothing partial was written"], lines
    assert list(tmp_path.iterdir()) == []


# --- an estimate before a long run ---------------------------------------------------


def test_a_run_estimated_over_a_minute_is_announced_before_it_starts(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """10,000 particles × 10,000 generations: 800 steps × 4 solves of 10,001 · 10,000
    evaluations of 10 steps, about 35 h at 39 ns each — said before the first solve."""
    from rhc_toolbox.sim import loop

    def stop(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(loop, "simulate", stop)
    big = ["--set", "solver.particles=10000", "--set", "solver.generations=10000"]
    argv = ["run", *big, "--set", "solver.candidates=10000", "--out", str(tmp_path / "r")]
    assert cli.main(argv) == 130
    first = capsys.readouterr().err.splitlines()[0]
    seconds = 800 * 4 * 10_001 * 10_000 * 10 * budget.SECONDS_PER_EVALUATION_STEP
    assert first.startswith(f"rhc-toolbox: this run takes about {seconds / 3600:.1f} h ")
    assert "(800 steps × 4 solves of" in first


def test_a_short_run_starts_without_an_estimate(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from rhc_toolbox.sim import loop

    def stop(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(loop, "simulate", stop)
    assert cli.main(["run", "--out", str(tmp_path / "r")]) == 130
    assert "takes about" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("solver", "evaluations"),
    [("pso", (50 + 1) * 50), ("smc-pso", (50 + 1) * 50), ("mppi", None), ("ipopt", None)],
)
def test_the_evaluations_of_a_solve_follow_the_budget_protocol(
    solver: str, evaluations: int | None
) -> None:
    scenario = load_scenario("paper-square", **{"solver.name": solver})
    options = scenario.solver.options
    if solver == "mppi":  # a sampler: particles · L + 2 (the nominal before and after)
        evaluations = options.particles * options.generations + 2
    assert budget.evaluations_per_solve(solver, options) == evaluations
    estimate = budget.estimated_run_seconds(scenario)
    if evaluations is None:
        assert estimate is None
    else:
        per_step = budget.SECONDS_PER_EVALUATION_STEP * scenario.controller.horizon
        assert estimate == pytest.approx(scenario.steps * 4 * evaluations * per_step)


# --- complex numbers -----------------------------------------------------------------


@pytest.fixture(scope="module")
def problem() -> Any:
    from rhc_toolbox.control.problem import RHCProblem

    return RHCProblem.from_scenario(load_scenario("paper-square", duration=0.4))


@pytest.mark.parametrize("call", ["split", "join", "shift", "trajectory", "evaluate_cost"])
def test_complex_decision_vectors_are_refused_not_truncated(problem: Any, call: str) -> None:
    """``numpy.asarray(z, dtype=float)`` dropped the imaginary part with a warning."""
    import warnings

    z = np.zeros(problem.n_z, dtype=complex)
    z[0] = 1 + 2j
    p = np.zeros(problem.n_p)
    arguments = {"split": (z,), "join": (z.reshape(-1, 2),), "shift": (z,)}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a ComplexWarning would fail here instead
        with pytest.raises(ValueError, match=r"expected real numbers \(got dtype complex128\)"):
            getattr(problem, call)(*arguments.get(call, (z, p)))


def test_complex_parameters_are_refused_naming_the_field(problem: Any) -> None:
    import dataclasses

    params = straight_params(problem)
    bad = dataclasses.replace(params, current=params.current + 1j)
    with pytest.raises(ValueError, match=r"ProblemParameters\.current: expected real"):
        problem.pack(bad)
    assert problem.pack(params).dtype == np.float64  # the real one still packs


def test_a_closed_pipe_is_not_an_error_nor_taken_for_a_full_disk(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``rhc-toolbox list | head -1``: the reader gone, writing raises BrokenPipeError (an
    OSError, whose full-disk handler must not take it): exit 0, nothing on stderr."""
    import io

    read, write = os.pipe()
    os.close(read)
    stdout = io.TextIOWrapper(os.fdopen(write, "wb"), line_buffering=True)
    monkeypatch.setattr(sys, "stdout", stdout)
    try:
        assert cli.main(["list"]) == 0
    finally:
        monkeypatch.undo()
        with contextlib.suppress(OSError):
            stdout.close()


def test_a_lock_that_cannot_be_created_is_one_named_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A folder whose parent cannot be written (root ignores permission bits, so the
    refusal is simulated): the lock's ScenarioError names the field, not an OSError."""

    def refuse(self: Path, *args: Any, **kwargs: Any) -> None:
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(Path, "touch", refuse)
    with pytest.raises(ScenarioError) as caught, output_lock(tmp_path / "out", "--out"):
        pass
    assert caught.value.field == "--out" and "Permission denied" in caught.value.message
