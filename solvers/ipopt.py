"""IPOPT reference backend: ``casadi.nlpsol('ipopt')`` on the shared symbolic problem.

Built once per problem structure from the problem's own Functions (no rewritten model):

- objective: the smooth tracking cost of Eq. 10 (the collision indicator h is not
  differentiable; collisions enter as constraints instead), plus the soft
  terminal-region penalty when ``terminal_region = "soft"``;
- constraints: the collision margins |p^m − o_i^m|² − d_safe² ≥ (d_safe + ε)² − d_safe²
  for m = 1..M and every other vehicle (DESIGN.md §5, ε = ``collision_margin``, so
  that a solution on the constraint's boundary is not inside d_safe by IPOPT's
  tolerance and charged the shared cost's penalty), and with
  ``terminal_region = "hard"`` Eq. 22 (y_e(T) = 0, x_e(T) ≥ 0);
- bounds: Eq. 12b–c on the decision vector of Eq. 17.

Warm start: the caller's shifted previous plan (the simulator passes one) or, without
one, the terminal controller of Eq. 19 held over the horizon. With
``warm_start_duals`` the multipliers come along: after each successful solve the
solver remembers its shifted multipliers under the shifted solution, and a later solve
whose primal warm start is exactly that shifted solution (the next step of the same
vehicle — one solver serves all vehicles of a run) starts from them, with IPOPT's
``warm_start_init_point`` and a small initial barrier parameter.
IPOPT's return status maps to :class:`SolveStatus`; any other failure (an exception
from CasADi, non-finite output) is ``FAILED``. The simulator then applies its fallback.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Mapping

import casadi as ca
import numpy as np

from rhc_toolbox.config.options import IpoptOptions
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.solvers.base import FloatArray, SolveDiagnostics, SolveResult, SolveStatus

STATUS: Mapping[str, SolveStatus] = {
    "Solve_Succeeded": SolveStatus.SUCCESS,
    "Solved_To_Acceptable_Level": SolveStatus.ACCEPTABLE,
    "Maximum_Iterations_Exceeded": SolveStatus.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": SolveStatus.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": SolveStatus.TIME_LIMIT,
    "Infeasible_Problem_Detected": SolveStatus.INFEASIBLE,
    "Restoration_Failed": SolveStatus.INFEASIBLE,
    "Invalid_Number_Detected": SolveStatus.NUMERICAL_ERROR,
    "Invalid_Problem_Definition": SolveStatus.FAILED,
    "Not_Enough_Degrees_Of_Freedom": SolveStatus.FAILED,
}
"""IPOPT return status → toolbox status; anything else is ``FAILED``."""


class IpoptSolver:
    """The gradient reference: IPOPT with collision constraints (see module doc)."""

    name = "ipopt"
    DUAL_MEMORY = 64
    """How many vehicles' shifted multipliers are remembered (oldest dropped first)."""

    def __init__(self, problem: RHCProblem, options: IpoptOptions | None = None) -> None:
        self.problem = problem
        self.options = options or IpoptOptions()
        self.builds = 0
        self._last_history: FloatArray = np.zeros(0)
        self._keep_history = False
        self.dual_warm_starts = 0
        self._duals: OrderedDict[bytes, tuple[FloatArray, FloatArray]] = OrderedDict()
        self._build()

    def reset(self) -> None:
        """Forget remembered multipliers: the next run starts as if on a fresh solver."""
        self._duals.clear()

    def _build(self) -> None:
        o, s = self.options, self.problem.settings
        sym = self.problem.symbols
        z, p = sym.z, sym.p
        f = self.problem.tracking_cost(z, p)
        residual = self.problem.terminal_residuals(z, p)  # [y_e(T), x_e(T)]
        g = [self.problem.collision_margins(z, p)]
        clearance = (s.d_safe + o.collision_margin) ** 2 - s.d_safe**2
        lbg = [np.full(s.n_others * s.horizon, clearance)]
        ubg = [np.full(s.n_others * s.horizon, np.inf)]
        if o.terminal_region == "soft":
            f = f + o.terminal_weight * (residual[0] ** 2 + ca.fmin(0, residual[1]) ** 2)
        elif o.terminal_region == "hard":
            g.append(residual)
            lbg.append(np.array([0.0, 0.0]))
            ubg.append(np.array([0.0, np.inf]))
        self._lbg = np.concatenate(lbg)
        self._ubg = np.concatenate(ubg)
        ipopt: dict[str, str | int | float] = {
            "max_iter": o.max_iter,
            "tol": o.tol,
            "max_cpu_time": o.max_cpu_time,
            "print_level": o.print_level,
            "linear_solver": o.linear_solver,
            "sb": "yes",
        }
        if o.warm_start_duals:
            ipopt.update({"warm_start_init_point": "yes", "mu_init": 1e-3})
        self._solver = ca.nlpsol(
            "rhc_ipopt",
            "ipopt",
            {"x": z, "p": p, "f": f, "g": ca.vertcat(*g)},
            {"ipopt": ipopt, "print_time": False, "error_on_fail": False},
        )
        self.builds += 1

    def _run(self, args: dict[str, ca.DM]) -> tuple[SolveStatus, int, int, FloatArray]:
        """Call IPOPT: (status, iterations, objective evaluations, primal solution)."""
        self._last_history = np.zeros(0)
        try:
            out = self._solver(**args)
        except RuntimeError:
            return SolveStatus.FAILED, 0, 0, np.asarray(args["x0"], dtype=float).ravel()
        stats = self._solver.stats()
        if self._keep_history:
            self._last_history = np.asarray(
                stats.get("iterations", {}).get("obj", []), dtype=np.float64
            )
        status = STATUS.get(str(stats.get("return_status")), SolveStatus.FAILED)
        iterations = int(stats.get("iter_count", 0))
        evaluations = int(stats.get("n_call_nlp_f", iterations + 1))
        z = np.asarray(out["x"], dtype=float).ravel()
        if status.ok and self.options.warm_start_duals:
            self._remember_duals(z, out["lam_x"], out["lam_g"])
        return status, iterations, evaluations, z

    def _remember_duals(self, z: FloatArray, lam_x: ca.DM, lam_g: ca.DM) -> None:
        """Store the shifted multipliers under the shifted (clipped) solution."""
        problem, n_o = self.problem, self.problem.settings.n_others
        M = problem.horizon
        g = np.asarray(lam_g, dtype=float).ravel()
        margins = g[: M * n_o].reshape(M, n_o)
        shifted_g = np.concatenate([margins[1:].ravel(), margins[-1:].ravel(), g[M * n_o :]])
        key = problem.shift(problem.clip(z)).tobytes()
        self._duals[key] = (problem.shift(np.asarray(lam_x, dtype=float).ravel()), shifted_g)
        while len(self._duals) > self.DUAL_MEMORY:
            self._duals.popitem(last=False)

    def solve(
        self,
        params: ProblemParameters,
        warm_start: FloatArray | None = None,
        rng: np.random.Generator | None = None,
        *,
        diagnostics: bool = False,
    ) -> SolveResult:
        """One IPOPT solve from the warm start (``rng`` is unused: IPOPT is deterministic).

        With ``diagnostics`` the result carries
        :class:`~rhc_toolbox.solvers.base.SolveDiagnostics`: IPOPT's objective (the
        smooth tracking cost it minimises) at iterations 0..n from the solver's stats
        (``iterations`` → ``obj``; empty when IPOPT was not called) and the clearance of
        the returned plan.
        """
        start = time.perf_counter()
        problem = self.problem
        p = problem.pack(params)
        x0 = problem.clip(np.asarray(warm_start, dtype=float)) if warm_start is not None else None
        if x0 is None or not np.isfinite(x0).all():
            x0 = problem.terminal_plan(params)  # finite by construction
        args: dict[str, ca.DM] = {
            "x0": ca.DM(x0),
            "p": ca.DM(p),
            "lbx": ca.DM(problem.lower),
            "ubx": ca.DM(problem.upper),
            "lbg": ca.DM(self._lbg),
            "ubg": ca.DM(self._ubg),
        }
        duals = self._duals.get(np.asarray(x0, dtype=float).tobytes())
        if self.options.warm_start_duals and duals is not None:
            args.update({"lam_x0": ca.DM(duals[0]), "lam_g0": ca.DM(duals[1])})
            self.dual_warm_starts += 1
        self._last_history, self._keep_history = np.zeros(0), diagnostics
        if np.isfinite(p).all():
            status, iterations, evaluations, z = self._run(args)
        else:  # IPOPT would only report NaNs from deep inside; say it here, do not call it
            status, iterations, evaluations, z = SolveStatus.NUMERICAL_ERROR, 0, 0, x0
        if not np.isfinite(z).all():
            status = SolveStatus.NUMERICAL_ERROR if status.ok else status
            z = x0
        z = problem.clip(z)
        cost = problem.evaluate_cost(z, p)
        if status.ok and not np.isfinite(cost):
            status = SolveStatus.NUMERICAL_ERROR
        wall = time.perf_counter() - start
        return SolveResult(
            inputs=problem.split(z),
            cost=cost,
            status=status,
            iterations=iterations,
            evaluations=evaluations,
            wall_time_s=wall,
            diagnostics=(
                SolveDiagnostics.of_plan(problem, z, p, self._last_history) if diagnostics else None
            ),
        )
