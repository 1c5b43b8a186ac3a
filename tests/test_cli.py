"""End-to-end CLI: ``run`` on a shortened scenario, ``list``, bad input handling."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rhc_toolbox.cli import main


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
    for name in ("result.npz", "summary.json", "trajectories.png", "errors.png", "distances.png"):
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
    assert "paper-square" in text and "pso" in text and "truth" in text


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
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(
    tmp_path: Path, args: list[str]
) -> None:
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "rhc_toolbox.cli", *args, "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rhc-toolbox: error: ")
    assert "Traceback" not in proc.stderr
    assert not out.exists()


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
    proc = subprocess.run(
        [sys.executable, "-m", "rhc_toolbox.cli", *args],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rhc-toolbox: error: ")
    assert "Traceback" not in proc.stderr and proc.stdout == ""
