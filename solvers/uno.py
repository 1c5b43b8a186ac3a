"""``uno``: CasADi's Uno plugin (Vanaret & Leyffer: a unified framework of SQP and
interior-point methods; its default preset) on the single-shooting NLP that ``ipopt``
solves (beyond the paper; issue 23).

Uno takes an iteration limit, tolerances and a time limit. It reports no objective per
iteration through CasADi, so the diagnostics' history is the objective at the start and
at the answer.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rhc_toolbox.config.options import UnoOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.base import SolveStatus
from rhc_toolbox.solvers.nlp import NLPBackend


class UnoSolver(NLPBackend[UnoOptions]):
    """Uno on the single-shooting transcription (see the module doc)."""

    name = "uno"
    plugin = "uno"
    STATUS: Mapping[str, SolveStatus] = {
        "Converged with feasible KKT point": SolveStatus.SUCCESS,
        "Converged with infeasible stationary point": SolveStatus.INFEASIBLE,
    }

    def __init__(self, problem: RHCProblem, options: UnoOptions | None = None) -> None:
        super().__init__(problem, options or UnoOptions())

    def plugin_options(self) -> dict[str, Any]:
        o = self.options
        return {
            "uno": {
                "max_iterations": o.max_iter,
                "primal_tolerance": o.tol,
                "dual_tolerance": o.tol,
                "time_limit": o.max_cpu_time,
                "logger": "SILENT",
                "print_solution": False,
            }
        }
