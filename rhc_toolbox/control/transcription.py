"""NLP transcriptions of the one problem for the gradient backends (DESIGN.md §5).

Both are generated from the same :class:`~rhc_toolbox.control.problem.RHCProblem`, never
from a second model or cost:

- ``single`` shooting: the decision vector is z of Eq. 17 and the poses are the
  problem's rollout of Eq. 1 (what ``ipopt`` has always solved);
- ``multiple`` shooting: the poses η^0..η^M are decision variables too, tied by the
  gap-closing constraints η^{m+1} − f(η^m, v^m) = 0 of the same Euler step
  (:func:`rhc_toolbox.world.model.euler_step`) and η^0 = the measured pose; the cost and
  the collision margins are the problem's :attr:`~RHCProblem.poses` Functions. The
  variables are in stage order [η^0, v^0, η^1, v^1, …, η^M] (v^m = [u^m, ω^m]) and the
  constraints too (gap m, then stage m's other constraints), with the gap rows flagged
  as equalities: the structure fatrop's ``structure_detection = "auto"`` reads.

In both, the collisions are the smooth constraints |p^m − o_i^m|² − d_safe² ≥
(d_safe + ε)² − d_safe² (m = 1..M, ε the collision margin), and the terminal region Ω of
Eq. 22 is off, a soft penalty or hard constraints.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import numpy.typing as npt

from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.world import model

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
TRANSCRIPTIONS = ("single", "multiple")
TERMINAL_REGIONS = ("off", "soft", "hard")


@dataclass(frozen=True)
class Transcription:
    """One NLP: min f(x, p) s.t. lbg ≤ g(x, p) ≤ ubg, lbx ≤ x ≤ ubx.

    Attributes
    ----------
    kind
        ``"single"`` or ``"multiple"`` (see the module doc).
    x, p
        The NLP's decision symbols and the problem's parameter symbols.
    f, g
        Objective and constraints (expressions of x and p).
    lbg, ubg
        Constraint bounds.
    equality
        Which rows of g are equalities (fatrop's structure detection reads it).
    z_index
        Where z of Eq. 17 sits in x: ``z = x[z_index]``.
    pose_index
        Where the poses η^0..η^M sit in x (empty for single shooting), (M+1) × 3.
    shift_x, shift_g
        The warm start's one-step shift as indices: entry i of the shifted vector is
        entry ``shift_x[i]`` (``shift_g[i]``) of the solved one, each step replaced by
        the next and the last repeated (for the multipliers).
    """

    kind: str
    x: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    lbg: FloatArray
    ubg: FloatArray
    equality: tuple[bool, ...]
    z_index: IntArray
    pose_index: IntArray
    shift_x: IntArray
    shift_g: IntArray

    @property
    def n_x(self) -> int:
        """Number of NLP decision variables."""
        return int(self.x.numel())

    def bounds(self, problem: RHCProblem) -> tuple[FloatArray, FloatArray]:
        """(lbx, ubx): Eq. 12b–c on the inputs, the poses free."""
        lower, upper = np.full(self.n_x, -np.inf), np.full(self.n_x, np.inf)
        lower[self.z_index], upper[self.z_index] = problem.lower, problem.upper
        return lower, upper

    def initial(self, problem: RHCProblem, z: FloatArray, p: FloatArray) -> FloatArray:
        """The NLP's start from plan ``z``: z itself, and its rollout's poses."""
        x = np.zeros(self.n_x)
        x[self.z_index] = z
        if self.pose_index.size:
            x[self.pose_index] = problem.trajectory(z, p)
        return x

    def plan(self, x: npt.ArrayLike) -> FloatArray:
        """The plan z of Eq. 17 in an NLP solution ``x``."""
        return np.asarray(x, dtype=float).ravel()[self.z_index]


def _shift(labels: list[tuple[str, int, int]]) -> IntArray:
    """Indices of the one-step shift of entries labelled (kind, step, slot)."""
    where = {label: i for i, label in enumerate(labels)}
    last: dict[str, int] = {}
    for kind, step, _ in labels:
        last[kind] = max(last.get(kind, step), step)
    return np.array(
        [where[(kind, min(step + 1, last[kind]), slot)] for kind, step, slot in labels],
        dtype=np.int64,
    )


def transcribe(
    problem: RHCProblem,
    kind: str = "single",
    collision_margin: float = 1e-3,
    terminal_region: str = "off",
    terminal_weight: float = 10.0,
) -> Transcription:
    """The NLP of ``problem`` in transcription ``kind`` (see the module doc).

    Raises
    ------
    ValueError
        For an unknown ``kind`` or ``terminal_region``.
    """
    if kind not in TRANSCRIPTIONS:
        raise ValueError(f"transcription must be one of {TRANSCRIPTIONS} (got {kind!r})")
    if terminal_region not in TERMINAL_REGIONS:
        raise ValueError(f"terminal_region must be one of {TERMINAL_REGIONS}")
    s, sym = problem.settings, problem.symbols
    M, n_o = s.horizon, s.n_others
    clearance = (s.d_safe + collision_margin) ** 2 - s.d_safe**2
    z, p = sym.z, sym.p
    if kind == "single":
        x = z
        f = problem.tracking_cost(z, p)
        margins = problem.collision_margins(z, p)
        residual = problem.terminal_residuals(z, p)
        z_index = np.arange(2 * M, dtype=np.int64)
        pose_index = np.zeros((0, 3), dtype=np.int64)
        x_labels = [("v", m, b) for b in range(2) for m in range(M)]
    else:
        X = ca.SX.sym("eta", 3, M + 1)
        parts, x_labels = [], []
        for m in range(M + 1):
            parts.append(X[:, m])
            x_labels += [("eta", m, j) for j in range(3)]
            if m < M:
                parts.append(ca.vertcat(z[m], z[M + m]))
                x_labels += [("v", m, b) for b in range(2)]
        x = ca.vertcat(*parts)
        stage = 5
        z_index = np.array(
            [stage * m + 3 for m in range(M)] + [stage * m + 4 for m in range(M)], dtype=np.int64
        )
        pose_index = np.array([[stage * m + j for j in range(3)] for m in range(M + 1)])
        f = problem.poses.tracking_cost(X, z, p)
        margins = problem.poses.collision_margins(X, z, p)
        residual = problem.poses.terminal_residuals(X, z, p)
    rows: list[ca.SX] = []
    lbg: list[float] = []
    ubg: list[float] = []
    equality: list[bool] = []
    g_labels: list[tuple[str, int, int]] = []

    def add(expr: ca.SX, low: float, high: float, label: tuple[str, int, int]) -> None:
        rows.append(expr)
        lbg.append(low)
        ubg.append(high)
        equality.append(low == high)
        g_labels.append(label)

    def add_margins(m: int) -> None:  # step m = 1..M
        for i in range(n_o):
            add(margins[(m - 1) * n_o + i], clearance, np.inf, ("margin", m, i))

    if kind == "single":
        for m in range(1, M + 1):
            add_margins(m)
    else:
        for m in range(M):
            current = problem.predicted_current(X[:2, m], m, p)
            step = model.euler_step(X[:, m], ca.vertcat(z[m], z[M + m]), current, s.dt)
            for j in range(3):  # gap m first: fatrop's stage order
                add(X[j, m + 1] - step[j], 0.0, 0.0, ("gap", m, j))
            if m == 0:
                for j in range(3):
                    add(X[j, 0] - sym.etas[0][j], 0.0, 0.0, ("initial", 0, j))
            else:
                add_margins(m)
        add_margins(M)
    if terminal_region == "soft":
        f = f + terminal_weight * (residual[0] ** 2 + ca.fmin(0, residual[1]) ** 2)
    elif terminal_region == "hard":
        add(residual[0], 0.0, 0.0, ("terminal", 0, 0))
        add(residual[1], 0.0, np.inf, ("terminal", 0, 1))
    return Transcription(
        kind=kind,
        x=x,
        p=p,
        f=f,
        g=ca.vertcat(*rows) if rows else ca.SX(0, 1),
        lbg=np.array(lbg, dtype=float),
        ubg=np.array(ubg, dtype=float),
        equality=tuple(equality),
        z_index=z_index,
        pose_index=pose_index,
        shift_x=_shift(x_labels),
        shift_g=_shift(g_labels) if g_labels else np.zeros(0, dtype=np.int64),
    )
