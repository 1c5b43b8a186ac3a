"""IPOPT reference backend: ``casadi.nlpsol('ipopt')`` on the shared symbolic problem,
and its multiple-shooting variant ``ipopt-ms``.

Built once per problem structure from the problem's own Functions (no rewritten model;
:mod:`rhc_toolbox.control.transcription`):

- objective: the smooth tracking cost of Eq. 10 (the collision indicator h is not
  differentiable; collisions enter as constraints instead), plus the soft
  terminal-region penalty when ``terminal_region = "soft"``;
- constraints: the collision margins |p^m − o_i^m|² − d_safe² ≥ (d_safe + ε)² − d_safe²
  for m = 1..M and every other vehicle (DESIGN.md §5, ε = ``collision_margin``, so
  that a solution on the constraint's boundary is not inside d_safe by IPOPT's
  tolerance and charged the shared cost's penalty), and with
  ``terminal_region = "hard"`` Eq. 22 (y_e(T) = 0, x_e(T) ≥ 0);
- bounds: Eq. 12b–c on the decision vector of Eq. 17.

``ipopt`` solves the single-shooting NLP (z of Eq. 17 alone); ``ipopt-ms`` the
multiple-shooting one (poses as variables, tied by the Euler step): the same solver and
options, so the two rows show what the transcription alone changes.

Warm start: as every gradient backend (:mod:`rhc_toolbox.solvers.nlp`). With
``warm_start_duals`` the multipliers come along: after each successful solve the
solver remembers its shifted multipliers under the shifted solution, and a later solve
whose primal warm start is exactly that shifted solution (the next step of the same
vehicle — one solver serves all vehicles of a run) starts from them, with IPOPT's
``warm_start_init_point`` and a small initial barrier parameter.
IPOPT's return status maps to :class:`SolveStatus`; any other failure (an exception
from CasADi, non-finite output) is ``FAILED``. The simulator then applies its fallback.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rhc_toolbox.config.options import IpoptOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.base import SolveStatus
from rhc_toolbox.solvers.nlp import NLPBackend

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


class IpoptSolver(NLPBackend[IpoptOptions]):
    """The gradient reference: IPOPT with collision constraints (see module doc)."""

    name = "ipopt"
    plugin = "ipopt"
    STATUS = STATUS

    def __init__(self, problem: RHCProblem, options: IpoptOptions | None = None) -> None:
        super().__init__(problem, options or IpoptOptions())

    def plugin_options(self) -> dict[str, Any]:
        o = self.options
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
        return {"ipopt": ipopt}

    def _status(self, stats: Mapping[str, Any], iterations: int) -> SolveStatus:
        return STATUS.get(str(stats.get("return_status")), SolveStatus.FAILED)


class MultipleShootingIpoptSolver(IpoptSolver):
    """``ipopt-ms``: IPOPT on the multiple-shooting transcription (see module doc)."""

    name = "ipopt-ms"
    transcription = "multiple"
