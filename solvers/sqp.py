"""``sqp``: CasADi's line-search SQP method (``nlpsol('sqpmethod')``) on the
single-shooting NLP that ``ipopt`` solves (beyond the paper; issue 23).

Each iteration solves a QP (``qpsol``, qpOASES by default) on the exact Hessian of the
Lagrangian or a limited-memory BFGS approximation. sqpmethod has no time limit; the
frame's iteration callback stops it once ``max_cpu_time`` has passed (status
``time_limit``) and records its objective per iteration for the diagnostics.

CasADi's qpOASES interface hot-starts every QP from the previous call's working set,
state that outlives a solve: in closed loop, after one failed solve the following ones
kept failing (``Search_Direction_Becomes_Too_Small`` after one iteration, 1,592 of a
run's 3,200 solves when the solver had served one run before, 4 on a fresh solver). The
backend therefore starts from a fresh plugin after every failed solve and at every
run's start (:attr:`~rhc_toolbox.solvers.nlp.NLPBackend.FRESH_AFTER_FAILURE`), so a run
is the same whatever the solver solved before it. A rebuilt qpOASES prints its QPs'
errors to standard output whatever its print level, so every call runs with standard
output sent to the null device (:func:`~rhc_toolbox.solvers.nlp.quiet_stdout`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rhc_toolbox.config.options import SQPOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.base import SolveStatus
from rhc_toolbox.solvers.nlp import NLPBackend

QP_QUIET: Mapping[str, Mapping[str, Any]] = {
    "qpoases": {"printLevel": "none", "error_on_fail": False},
    "qrqp": {
        "print_iter": False,
        "print_header": False,
        "print_info": False,
        "error_on_fail": False,
    },
}
"""Options that keep each QP solver silent and let the SQP method handle its failures."""


class SQPSolver(NLPBackend[SQPOptions]):
    """sqpmethod with a QP solver of CasADi's wheel (see the module doc)."""

    name = "sqp"
    plugin = "sqpmethod"
    RECORD_ITERATIONS = True
    FRESH_AFTER_FAILURE = True  # qpOASES hot-starts from its last working set
    QUIET_SOLVES = True  # a rebuilt qpOASES prints its QPs' errors, whatever its level
    STATUS: Mapping[str, SolveStatus] = {
        "Solve_Succeeded": SolveStatus.SUCCESS,
        "Maximum_Iterations_Exceeded": SolveStatus.MAX_ITERATIONS,
        "User_Requested_Stop": SolveStatus.TIME_LIMIT,
    }

    def __init__(self, problem: RHCProblem, options: SQPOptions | None = None) -> None:
        super().__init__(problem, options or SQPOptions())

    def plugin_options(self) -> dict[str, Any]:
        o = self.options
        return {
            "qpsol": o.qpsol,
            "qpsol_options": dict(QP_QUIET[o.qpsol]),
            "hessian_approximation": o.hessian,
            "max_iter": o.max_iter,
            "tol_pr": o.tol,
            "tol_du": o.tol,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
        }
