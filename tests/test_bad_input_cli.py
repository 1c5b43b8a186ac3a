"""Bad input found by users (issue 20), end to end: one ``rhc-toolbox: error:`` line,
exit code 2, nothing written, found before any work; and the friction around it: output
modes, ``--version``, progress in log files, the Python API's arguments."""

from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import rhc_toolbox
from rhc_toolbox import ScenarioError, load_scenario
from rhc_toolbox.cli import main
from rhc_toolbox.config.scenario import Scenario
from tests.helpers import (
    assert_one_line_error,
    run_cli,
    shared_tmp_dir,
    unprivileged_env,
    unprivileged_prefix,
)

WRITABLE = "must be a folder that can be created and written"
SHORT = ("--set", "duration=0.4", "--set", "solver.particles=4", "--set", "solver.generations=1")
"""A run of two control steps with a tiny swarm."""
NOT_UTF8 = 'name = "caf\xe9"\n'.encode("latin-1")


def _listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture
def a_file(tmp_path: Path) -> Path:
    path = tmp_path / "notes.txt"
    path.write_text("keep me\n", encoding="utf-8")
    return path


def _refused(proc: subprocess.CompletedProcess[str], root: Path, before: list[str]) -> str:
    """One error line (no progress line either), nothing on stdout, nothing new under root."""
    line = assert_one_line_error(proc)
    assert proc.stdout == ""
    assert _listing(root) == before
    return line


# --- (a) an output folder that cannot be written: refused before anything runs --------


@pytest.mark.parametrize("command", ["run", "compare-solvers", "study"])
def test_out_is_a_file(command: str, tmp_path: Path, a_file: Path) -> None:
    target = ("table1", "--quick") if command == "study" else ()
    before = _listing(tmp_path)
    line = _refused(run_cli(command, *target, "--out", str(a_file)), tmp_path, before)
    assert line == f"rhc-toolbox: error: --out: {WRITABLE} (got {str(a_file)!r}: it is a file)"
    assert a_file.read_text(encoding="utf-8") == "keep me\n"


@pytest.mark.parametrize("command", ["run", "compare-solvers", "study"])
def test_out_below_a_file(command: str, tmp_path: Path, a_file: Path) -> None:
    """A read-only place that root cannot write either: below a regular file."""
    target = ("table1", "--quick") if command == "study" else ()
    out = a_file / "sub" / "deeper"
    before = _listing(tmp_path)
    line = _refused(run_cli(command, *target, "--out", str(out)), tmp_path, before)
    assert line == (
        f"rhc-toolbox: error: --out: {WRITABLE} (got {str(out)!r}: {str(a_file)!r} is a file)"
    )


@pytest.mark.parametrize(
    ("command", "module", "work"),
    [
        ("run", "rhc_toolbox.sim.loop", "simulate"),
        ("compare-solvers", "rhc_toolbox.experiments.compare", "compare_solvers"),
        ("study", "rhc_toolbox.experiments.study", "plan"),
    ],
)
def test_refused_before_any_work(
    command: str,
    module: str,
    work: str,
    a_file: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The check comes first: the simulation (recording run, study plan) never starts."""
    import importlib

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError(f"{work} ran")

    monkeypatch.setattr(importlib.import_module(module), work, never)
    target = ["table1", "--quick"] if command == "study" else []
    assert main([command, *target, "--out", str(a_file / "sub")]) == 2
    assert capsys.readouterr().err.startswith(f"rhc-toolbox: error: --out: {WRITABLE} ")


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
@pytest.mark.parametrize("command", ["run", "compare-solvers", "study"])
def test_out_below_proc(command: str) -> None:
    """/proc refuses new entries, even to root."""
    target = ("table1", "--quick") if command == "study" else ()
    line = assert_one_line_error(run_cli(command, *target, "--out", "/proc/x"))
    assert line.startswith(
        f"rhc-toolbox: error: --out: {WRITABLE} (got '/proc/x': cannot create files in /proc: "
    )
    assert not os.path.lexists("/proc/x")


def test_out_in_a_read_only_folder() -> None:
    """Run as an unprivileged user (root ignores permission bits: as root, the CLI runs
    as nobody through setpriv)."""
    prefix, why_not = unprivileged_prefix()
    if prefix is None:
        pytest.skip(f"needs an unprivileged user: {why_not}")
    folder = shared_tmp_dir()
    locked = folder / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        command = [*prefix, sys.executable, "-m", "rhc_toolbox.cli", "run"]
        proc = subprocess.run(
            [*command, "--out", str(locked / "out")],
            capture_output=True,
            text=True,
            check=False,
            env=unprivileged_env(folder),
        )
        line = assert_one_line_error(proc)
        assert f"cannot create files in {locked}: Permission denied" in line
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)
        shutil.rmtree(folder)


def test_an_output_file_that_is_a_folder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "summary.json").mkdir(parents=True)
    before = _listing(tmp_path)
    line = _refused(run_cli("run", "--out", str(out)), tmp_path, before)
    assert line == (
        f"rhc-toolbox: error: --out: {WRITABLE} "
        f"(got {str(out)!r}: {str(out / 'summary.json')!r} is a folder, not a file)"
    )


def test_study_runs_that_is_a_file(tmp_path: Path) -> None:
    (tmp_path / "runs").write_text("", encoding="utf-8")
    line = assert_one_line_error(run_cli("study", "table1", "--quick", "--out", str(tmp_path)))
    assert line.endswith(f"{str(tmp_path / 'runs')!r} is not a folder)")


def test_run_study_checks_its_folder_from_python(a_file: Path) -> None:
    with pytest.raises(ScenarioError, match=r"^--out: must be a folder") as caught:
        rhc_toolbox.run_study("table1", a_file / "study", quick=True, progress=False)
    assert caught.value.field == "--out"


# --- (b) outputs follow the umask -------------------------------------------------------


@pytest.fixture
def umask_027() -> Iterator[None]:
    old = os.umask(0o027)
    try:
        yield
    finally:
        os.umask(old)


@pytest.mark.usefixtures("umask_027")
def test_run_outputs_follow_the_umask(tmp_path: Path) -> None:
    out = tmp_path / "new" / "run"
    proc = run_cli("run", "--out", str(out), "--quiet", *SHORT)
    assert proc.returncode == 0, proc.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    assert stat.S_IMODE(out.parent.stat().st_mode) == 0o750
    for name in ("result.npz", "summary.json"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o640, name
    assert _listing(tmp_path) == ["new", "new/run", "new/run/result.npz", "new/run/summary.json"]


# --- (c) --version ------------------------------------------------------------------


def test_version() -> None:
    proc = run_cli("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == f"rhc-toolbox {rhc_toolbox.__version__}\n"


# --- (d) progress in a log file: plain lines, no carriage returns ---------------------


def test_progress_to_a_pipe_is_plain_lines(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = run_cli("run", "--solver", "pso", "--out", str(out), *SHORT)
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr and "\x1b" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert lines, "no progress shown"
    assert all(line.startswith("run paper-square [pso]: ") for line in lines), lines
    assert lines[-1].startswith("run paper-square [pso]: 2/2 steps, ")
    assert lines[-1].endswith(" elapsed")


# --- (e) a scenario or study file that is not UTF-8 text -----------------------------


@pytest.mark.parametrize(
    ("args", "kind"),
    [
        (["run", "{file}"], "scenario"),
        (["check-gains", "{file}"], "scenario"),
        (["compare-solvers", "{file}"], "scenario"),
        (["study", "{file}"], "study"),
    ],
)
def test_a_file_that_is_not_utf8(args: list[str], kind: str, tmp_path: Path) -> None:
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(NOT_UTF8)
    out = [] if args[0] == "check-gains" else ["--out", str(tmp_path / "out")]  # no --out there
    line = assert_one_line_error(run_cli(*(a.format(file=bad) for a in args), *out))
    assert line == (
        f"rhc-toolbox: error: {kind}: {bad} is not UTF-8 text (byte 0xe9 at offset 11); "
        f"a {kind} file must be UTF-8 TOML"
    )
    assert _listing(tmp_path) == ["latin1.toml"]


def test_load_scenario_of_a_file_that_is_not_utf8(tmp_path: Path) -> None:
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(NOT_UTF8)
    with pytest.raises(ScenarioError, match="is not UTF-8 text") as caught:
        load_scenario(bad)
    assert caught.value.field == "scenario"


# --- seeds on the command line -------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["run", "--seed", "-1"], "seed: must be an integer in 0..2**64 - 1 (got -1)"),
        (["compare-solvers", "--seed", "-3"], "seed: must be an integer in 0..2**64 - 1 (got -3)"),
        (["check-gains", "--seed", "-1"], "--seed: must be an integer in 0..2**64 - 1 (got -1)"),
    ],
)
def test_negative_seeds(args: list[str], line: str, tmp_path: Path) -> None:
    out = ["--out", str(tmp_path / "out")] if args[0] != "check-gains" else []
    assert assert_one_line_error(run_cli(*args, *out)) == f"rhc-toolbox: error: {line}"
    assert _listing(tmp_path) == []


# --- (f) the Python API: names, seeds, numpy values, one backend name -----------------


@pytest.fixture(scope="module")
def short_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper scenario as a file, cut to two control steps with a tiny swarm."""
    text = (Path(__file__).parents[1] / "scenarios" / "paper_square.toml").read_text("utf-8")
    text = text.replace("duration = 160.0", "duration = 0.4", 1)
    assert "duration = 0.4" in text
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_simulate_takes_a_name_or_a_path(short_file: Path) -> None:
    result = rhc_toolbox.simulate(short_file, solver="pso", seed=np.int64(3))
    assert result.scenario.duration == 0.4 and result.seed == 3 and type(result.seed) is int
    assert rhc_toolbox.simulate(str(short_file), solver="pso", seed=3).seed == 3


def test_check_gains_takes_a_name() -> None:
    report = rhc_toolbox.check_gains("paper-square", symbolic_points=0, empirical_samples=0)
    assert report.holds and report.scenario == "paper-square"


def test_closed_loop_takes_a_name() -> None:
    from rhc_toolbox.sim.loop import ClosedLoop

    loop = ClosedLoop("paper-square", solver="pso")
    paper = load_scenario("paper-square")
    assert loop.scenario.name == "paper-square" and loop.solver_name == "pso"
    assert loop.scenario.controller == paper.controller and loop.steps == paper.steps


def test_a_name_that_is_no_scenario() -> None:
    with pytest.raises(ScenarioError, match=r"^scenario: no bundled scenario or file named"):
        rhc_toolbox.simulate("paper-squar")
    with pytest.raises(ScenarioError, match=r"^scenario: must be a Scenario, a bundled"):
        not_a_scenario: Any = 42
        rhc_toolbox.check_gains(not_a_scenario)


@pytest.mark.parametrize("seed", ["abc", 1.5, -1, True, np.float64(2.0)])
def test_bad_seeds_are_refused_before_anything_is_built(
    seed: Any, monkeypatch: pytest.MonkeyPatch, short: Scenario
) -> None:
    import rhc_toolbox.sim.loop as loop_module

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("the closed loop was built")

    monkeypatch.setattr(loop_module, "ClosedLoop", never)
    with pytest.raises(ScenarioError) as caught:
        rhc_toolbox.simulate(short, seed=seed)
    assert str(caught.value) == f"seed: must be an integer in 0..2**64 - 1 (got {seed!r})"
    assert caught.value.field == "seed"
    with pytest.raises(ScenarioError, match=r"^seed: must be an integer in 0\.\.2\*\*64 - 1"):
        rhc_toolbox.check_gains(short, seed=seed, symbolic_points=0)
    with pytest.raises(ScenarioError, match=r"^seed: must be an integer in 0\.\.2\*\*64 - 1"):
        rhc_toolbox.compare_solvers(short, "pso", seed=seed)


def test_closed_loop_reset_checks_the_seed(short: Scenario) -> None:
    from rhc_toolbox.sim.loop import ClosedLoop

    loop = ClosedLoop(short, solver="pso")
    with pytest.raises(
        ScenarioError, match=r"^seed: must be an integer in 0\.\.2\*\*64 - 1 \(got -2\)"
    ):
        loop.reset(-2)
    loop.reset(np.uint8(7))
    assert loop.seed == 7 and type(loop.seed) is int


def test_numpy_values_count_as_the_numbers_they_hold() -> None:
    plain = load_scenario(
        "paper-square",
        duration=2.0,
        seed=3,
        **{"controller.horizon": 12, "controller.Q": [0.3, 0.3, 0.03], "solver.c1": 1.5},
    )
    numpy = load_scenario(
        "paper-square",
        duration=np.float32(2.0),
        seed=np.int64(3),
        **{
            "controller.horizon": np.int64(12),
            "controller.Q": np.array([0.3, 0.3, 0.03]),
            "solver.c1": np.float64(1.5),
        },
    )
    assert numpy == plain and numpy.to_dict() == plain.to_dict()
    assert type(numpy.controller.horizon) is int and type(numpy.seed) is int
    assert all(type(q) is float for q in numpy.controller.Q)
    initial = np.array(load_scenario("paper-square").vehicles.initial)
    assert load_scenario("paper-square", **{"vehicles.initial": initial}).vehicles.initial == (
        load_scenario("paper-square").vehicles.initial
    )


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"controller.horizon": np.bool_(True)}, "controller.horizon: must be an integer"),
        ({"controller.horizon": np.float64(12.0)}, "controller.horizon: must be an integer"),
        ({"controller.dt": np.bool_(True)}, "controller.dt: must be a number (got True)"),
        ({"controller.dt": np.float64("nan")}, "controller.dt: must be a finite number"),
        ({"controller.Q": np.array([0.2, np.inf, 0.1])}, "controller.Q[1]: must be a finite"),
        ({"controller.Q": np.zeros((2, 2))}, "controller.Q: must have exactly 3 entries"),
        ({"seed": np.int64(-1)}, "seed: must be an integer in 0..2**64 - 1 (got -1)"),
        ({"duration": np.bool_(True)}, "duration: must be a number (got True)"),
    ],
)
def test_numpy_values_are_still_validated(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(ScenarioError, match=f"^{re.escape(message)}"):
        load_scenario("paper-square", **overrides)


def test_solver_options_take_numpy_values() -> None:
    from rhc_toolbox import solvers
    from rhc_toolbox.config.convert import options_of
    from rhc_toolbox.control.problem import RHCProblem

    problem = RHCProblem.from_scenario(load_scenario("paper-square"))
    backend = solvers.make("pso", problem, generations=np.int32(7), c1=np.float32(1.5))
    options = options_of(backend)
    assert options["generations"] == 7 and type(options["generations"]) is int
    assert options["c1"] == 1.5 and type(options["c1"]) is float


def test_compare_solvers_takes_one_name_as_a_string(short_file: Path) -> None:
    with pytest.raises(ScenarioError, match=r"unknown solver 'nope'"):
        rhc_toolbox.compare_solvers(short_file, "nope")
    scenario = load_scenario(short_file, **{"solver.particles": 4, "solver.generations": 1})
    comparison = rhc_toolbox.compare_solvers(scenario, "pso", snapshots=1, source="pso")
    assert {row.solver for row in comparison.rows} == {"pso"}
    assert len(comparison.rows) == 1
