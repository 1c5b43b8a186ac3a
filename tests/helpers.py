"""Helpers shared by several test modules."""

from __future__ import annotations

import dataclasses
import os
import pwd
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rhc_toolbox.control.problem import ProblemParameters, ProblemSettings, RHCProblem
from rhc_toolbox.experiments.runs import CellRuns

ASYMMETRIC = ProblemSettings(
    horizon=1,
    dt=0.2,
    gamma=2.0,
    Q=(0.3, 0.2, 0.05),
    R=(0.04, 0.07),
    collision_penalty=50.0,
    d_safe=1.4,
    u_min=0.0,
    u_max=2.0,
    omega_max=0.9,
    K_x=0.2,
    K_psi=0.35,
    n_others=0,
)
"""Problem settings in which no two weights, gains or bounds are equal (issue 26), so a
swapped pair or a dropped term changes an analytic answer; tests replace what they vary."""


def asymmetric_settings(**changes: Any) -> ProblemSettings:
    """:data:`ASYMMETRIC` with ``changes`` (``dataclasses.replace``)."""
    return dataclasses.replace(ASYMMETRIC, **changes)


def hand_pso_generation(
    X: np.ndarray,
    V: np.ndarray,
    Y: np.ndarray,
    g: int,
    r: np.ndarray,
    w: float,
    c: tuple[float, float],
    box: tuple[np.ndarray, np.ndarray],
) -> tuple[int, int]:
    """One generation of Eq. 13 written from the formula, in place on ``X`` and ``V``:
    v ← w v + c1 r1 (y − x) + c2 r2 (y_g − x), |v| ≤ 0.5(upper − lower) per component,
    x ← x + v; a component that lands *outside* the box is put on its bound with its
    velocity reversed and halved, one that lands exactly on it is kept. ``r`` is
    (2, n, d): r1, r2. Returns how many components landed on a bound exactly and how many
    were put back on one."""
    (c1, c2), (lower, upper) = c, box
    vmax = 0.5 * (upper - lower)
    on_bound = reflected = 0
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            v = w * V[i, j] + c1 * r[0, i, j] * (Y[i, j] - X[i, j])
            v += c2 * r[1, i, j] * (Y[g, j] - X[i, j])
            v = min(max(v, -vmax[j]), vmax[j])
            x = X[i, j] + v
            if x < lower[j] or x > upper[j]:
                X[i, j] = lower[j] if x < lower[j] else upper[j]
                V[i, j] = -0.5 * v
                reflected += 1
            else:
                on_bound += x in (lower[j], upper[j])
                X[i, j], V[i, j] = x, v
    return on_bound, reflected


def straight_params(problem: RHCProblem, others_far: bool = True) -> ProblemParameters:
    """Vehicle at the origin heading +x, desired path 1 m ahead moving at 0.5 m/s."""
    M, dt = problem.horizon, problem.settings.dt
    steps = np.arange(M + 1)
    eta_d = np.column_stack([1.0 + 0.5 * dt * steps, np.zeros(M + 1), np.zeros(M + 1)])
    n_o = problem.settings.n_others
    offsets = 50.0 + 10.0 * np.arange(n_o) if others_far else np.zeros(n_o)
    others = np.zeros((n_o, M + 1, 2))
    others[:, :, 1] = offsets[:, None]
    return ProblemParameters(
        eta0=np.zeros(3),
        eta_d=eta_d,
        u_d=np.full(M + 1, 0.5),
        omega_d=np.zeros(M),
        current=np.array([0.1, -0.05]),
        others=others,
    )


HANG_GUARD_S = 300.0
"""A command that has not ended after this long (s) hangs: a guard far above any slowdown
under load, never a speed check (no test asserts a wall time)."""


def run_cli(*args: str, timeout: float | None = None) -> subprocess.CompletedProcess[str]:
    """``python -m rhc_toolbox.cli ARGS`` in a subprocess, output captured.

    ``timeout`` (s) is a hang guard only (:class:`subprocess.TimeoutExpired` when the
    command has not ended by then), never a measure of speed: no test asserts a wall time.
    """
    return subprocess.run(
        [sys.executable, "-m", "rhc_toolbox.cli", *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=timeout,
    )


def unprivileged_prefix() -> tuple[list[str] | None, str]:
    """A command prefix that drops root's privileges (root ignores permission bits), and
    why there is none: ``[]`` when not root; ``setpriv`` to the user nobody when root and
    nobody can import this checkout's rhc_toolbox; else ``None`` and the reason."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return [], ""
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        return None, "running as root, and no setpriv to drop privileges"
    try:
        nobody = pwd.getpwnam("nobody")
    except KeyError:
        return None, "running as root, and no user nobody to drop privileges to"
    prefix = [setpriv, f"--reuid={nobody.pw_uid}", f"--regid={nobody.pw_gid}", "--clear-groups"]
    probe = subprocess.run(
        [*prefix, "--", sys.executable, "-c", "import rhc_toolbox"],
        capture_output=True,
        env={**os.environ, "HOME": tempfile.gettempdir(), "MPLCONFIGDIR": tempfile.gettempdir()},
        check=False,
    )
    if probe.returncode != 0:
        return None, "running as root, and the user nobody cannot read this checkout"
    return [*prefix, "--"], ""


def shared_tmp_dir() -> Path:
    """A fresh temporary folder every user can enter (pytest's tmp_path is root's only),
    with a ``home`` inside that every user can write (see :func:`unprivileged_env`)."""
    folder = Path(tempfile.mkdtemp(prefix="rhc-toolbox-test-"))
    folder.chmod(0o755)
    (folder / "home").mkdir()
    (folder / "home").chmod(0o777)
    return folder


def unprivileged_env(folder: Path) -> dict[str, str]:
    """This environment with ``HOME`` and matplotlib's config in ``folder/home``."""
    home = folder / "home"
    return {**os.environ, "HOME": str(home), "MPLCONFIGDIR": str(home / "mpl")}


def assert_one_line_error(proc: subprocess.CompletedProcess[str]) -> str:
    """Bad input: exit 2, one ``rhc-toolbox: error:`` line on stderr, no traceback."""
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rhc-toolbox: error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    return lines[0]


def hand_made_runs(cell: Any, colliding: Sequence[int], steady: Sequence[float]) -> CellRuns:
    """A cell's runs on seeds 0..len(steady) − 1 with these steady errors; the seeds in
    ``colliding`` with a collision event (what the paired reports read)."""
    seeds = list(range(len(steady)))
    summaries = tuple(
        {"seed": k, "collision_events": [{}] if k in colliding else [], "steady_error": v}
        for k, v in zip(seeds, steady, strict=True)
    )
    return CellRuns(cell, len(seeds), summaries, tuple(seeds), ())
