"""End-to-end CLI: ``run`` on a shortened scenario, ``list``, bad input handling."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rhc_toolbox.cli import main
from rhc_toolbox.config import registry
from tests.helpers import assert_one_line_error, run_cli


def test_run_writes_results_and_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "paper-square",
            "--solver",
            "pso",
            "--seed",
            "3",
            "--out",
            str(out),
            "--plot",
            "--quiet",
            "--set",
            "duration=1.0",
            "--set",
            "solver.particles=10",
            "--set",
            "solver.generations=5",
        ]
    )
    assert code == 0
    figures = ("trajectories.png", "errors.png", "distances.png", "currents.png")
    for name in ("result.npz", "summary.json", *figures):
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 3 and summary["solver"] == "pso" and summary["duration"] == 1.0
    assert "steady_error" in capsys.readouterr().out


def test_animate(tmp_path: Path) -> None:
    out = tmp_path / "anim"
    args = [
        "run",
        "--out",
        str(out),
        "--animate",
        "--quiet",
        "--set",
        "duration=1.0",
        "--set",
        "solver.particles=4",
        "--set",
        "solver.generations=1",
    ]
    assert main(args) == 0
    assert (out / "animation.gif").read_bytes()[:3] == b"GIF"


def test_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    assert "paper-square" in text and "pso" in text
    for name in registry.names(registry.ESTIMATORS):
        assert f"  {name}  " in text


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--estimator", "nope"], "estimator.name"),
        (["--estimator", "observer", "--set", "estimator.lambda_c=1.0"], "estimator.lambda_c"),
        (["--estimator", "observer", "--set", "estimator.lambda_c=0"], "estimator.lambda_c"),
        (["--estimator", "observer", "--set", "estimator.K_c=0"], "estimator.K_c"),
        (["--estimator", "observer", "--set", "estimator.K_c=-0.1"], "estimator.K_c"),
        (["--set", "estimator.K_c=nan"], "estimator.K_c"),
        (["--estimator", "kalman", "--set", "estimator.Q=[1,1,1,-1]"], "estimator.Q"),
        (["--estimator", "kalman", "--set", "estimator.Q=[1,1,1]"], "estimator.Q"),
        (["--estimator", "kalman", "--set", "estimator.R=[0,0]"], "estimator.R"),
        (["--estimator", "kalman", "--set", "estimator.R=[1,2,3,1]"], "estimator.R"),
        (
            ["--estimator", "kalman", "--set", "estimator.position_std_floor=0"],
            "estimator.position_std_floor",
        ),
        (["--estimator", "kalman", "--set", "estimator.gain=1"], "estimator.gain"),
        (
            ["--estimator", "kalman", "--set", "measurement.position_std=-1"],
            "measurement.position_std",
        ),
        (
            ["--estimator", "kalman", "--set", "measurement.position_std=inf"],
            "measurement.position_std",
        ),
        (
            ["--estimator", "kalman", "--set", "measurement.heading_std=nan"],
            "measurement.heading_std",
        ),
    ],
)
def test_bad_estimator_input_names_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], field: str
) -> None:
    out = tmp_path / "out"
    assert main(["run", *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"rhc-toolbox: error: {field}: ")
    assert not out.exists()


def test_run_with_an_estimator_reports_its_current_rmse(tmp_path: Path) -> None:
    out = tmp_path / "kalman"
    args = ["run", "--estimator", "kalman", "--out", str(out), "--quiet", "--set", "duration=0.6"]
    args += ["--set", "solver.particles=4", "--set", "solver.generations=1"]
    args += ["--set", "measurement.position_std=0.05", "--set", "estimator.initial_current_std=0.1"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["estimator"] == "kalman" and summary["position_std"] == 0.05
    assert summary["estimator_options"]["initial_current_std"] == 0.1
    assert len(summary["current_rmse"]["per_vehicle"]) == 4


@pytest.mark.parametrize(
    "args",
    [
        ["run", "no-such-scenario"],
        ["run", "--set", "controller.horizon=0"],
        ["run", "--set", "controller.dt=-1"],
        ["run", "--set", "controller.typo=1"],
        ["run", "--solver", "nope"],
        ["run", "--set", "vehicles.initial=[[0,0,0],[1,1,0],[2,2,0]]"],
        ["run", "--set", "vehicles.u_min=5"],
        ["run", "--set", "controller.gamma=nan"],
        ["run", "--set", "novalue"],
        ["run", "--set", "reference.corner_radius=-1"],
        ["run", "--set", "reference.corner_radius=11"],
        ["run", "--set", "formation.transition_time=-1"],
        ["run", "--set", "formation.transition_time=50"],
        ["run", "--set", "current.speed=1.9"],
        ["compare-solvers", "--set", "current.speed=1.9"],
        ["compare-solvers", "--solvers", "ipopt", "--set", "solver.max_iter=0"],
        ["run", "--estimator", "nope"],
        ["run", "--estimator", "kalman", "--set", "estimator.Q=[1,1,1,-1]"],
        ["run", "--estimator", "kalman", "--set", "measurement.heading_std=nan"],
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(
    tmp_path: Path, args: list[str]
) -> None:
    out = tmp_path / "out"
    assert_one_line_error(run_cli(*args, "--out", str(out)))
    assert not out.exists()


def test_ctrl_c_exits_130_with_one_line_and_leaves_nothing(tmp_path: Path) -> None:
    """SIGINT in the middle of the closed loop (inside the compiled swarm driver)."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rhc_toolbox.cli", "run", "--out", str(out), "--plot"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        # as from a terminal: a shell starts background jobs with SIGINT ignored, and a
        # Python started so never installs its KeyboardInterrupt handler
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stderr is not None
    seen, deadline = b"", time.monotonic() + 120
    while b"step" not in seen and time.monotonic() < deadline:  # the progress bar is up
        chunk = os.read(proc.stderr.fileno(), 256)
        if not chunk:
            break
        seen += chunk
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    rest = proc.communicate(timeout=60)[1]
    text = (seen + rest).decode()
    assert proc.returncode == 130, text[-500:]
    assert "Traceback" not in text
    lines = [line for line in text.replace("\r", "\n").splitlines() if "rhc-toolbox:" in line]
    lines = [line for line in lines if not line.startswith("rhc-toolbox: compiling ")]  # cold cache
    assert lines == ["rhc-toolbox: interrupted; nothing partial was written"]
    assert not out.exists() and not list(tmp_path.iterdir())


def test_ctrl_c_while_writing_figures_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import rhc_toolbox.plots.runs as plotting

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(plotting, "plot_distances", interrupted)
    out = tmp_path / "out"
    args = ["run", "--out", str(out), "--plot", "--quiet", "--set", "duration=0.4"]
    assert main([*args, "--set", "solver.particles=4", "--set", "solver.generations=1"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.iterdir())  # no staging folder either


def test_check_gains_paper_prints_the_table_and_exits_0(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["check-gains", "paper-square", "--samples", "200"]) == 0
    out = capsys.readouterr().out
    for text in ("Eq. 21 (x_e)", "Eq. 21 (ψ_e)", "Eq. 24", "Eq. 25", "margin", "admissible"):
        assert text in out
    assert "K_x ∈ [0.1002, 49.9]" in out and "+0.08" in out
    assert out.rstrip().endswith("all conditions hold")


@pytest.mark.parametrize(
    ("override", "equation"),
    [("controller.K_x=60", "Eq. 21"), ("controller.K_psi=0.6", "Eq. 25")],
)
def test_check_gains_failure_exits_1_naming_the_equation(
    capsys: pytest.CaptureFixture[str], override: str, equation: str
) -> None:
    assert main(["check-gains", "--set", override, "--samples", "0"]) == 1
    captured = capsys.readouterr()
    assert f"FAILED: {equation}" in captured.out
    assert f"failed: {equation}" in captured.err


def test_check_gains_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-gains", "--json", "--samples", "0", "--set", "controller.K_x=60"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["holds"] is False and data["failures"] == ["Eq. 21 (x_e)"]
    assert data["empirical"] is None and data["symbolic"]["points"] == 1000


@pytest.mark.parametrize(
    "args",
    [
        ["check-gains", "--set", "controller.K_x=abc"],
        ["check-gains", "--set", "controller.K_psi=-1"],
        ["check-gains", "--samples", "-3"],
    ],
)
def test_check_gains_bad_input_exits_2_with_one_line(args: list[str]) -> None:
    proc = run_cli(*args)
    assert_one_line_error(proc)
    assert proc.stdout == ""


def test_run_warns_in_one_line_on_a_violated_condition(tmp_path: Path) -> None:
    args = ["run", "--quiet", "--out", str(tmp_path), "--set", "duration=0.4"]
    proc = subprocess.run(
        [sys.executable, "-m", "rhc_toolbox.cli", *args, "--set", "controller.K_psi=0.6"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0
    warned = [line for line in proc.stderr.splitlines() if "warning" in line]
    assert len(warned) == 1 and warned[0].startswith("rhc-toolbox: warning: ")
    assert "Eq. 25" in warned[0]
