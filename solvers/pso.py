"""Conventional global-best PSO backend (Kennedy & Eberhart 1995; Eq. 13).

Uniform random initialisation inside the input bounds (plus, with
``warm_start = true``, the shifted previous plan as one particle), positions clipped to
the bounds, and no collision handling in the search: no repair, no rejection. The swarm
ranks particles by the one shared cost of Eq. 10 (``problem.cost``, collision penalty
δt·P per close step included, DESIGN.md §3), which it also reports.
"""

from __future__ import annotations

from rhc_toolbox.config.options import PSOOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.swarm import Mode, SwarmBackend, SwarmFunctions


class PSOSolver(SwarmBackend):
    """Global-best PSO on the problem's shared cost."""

    name = "pso"

    def __init__(self, problem: RHCProblem, options: PSOOptions | None = None) -> None:
        super().__init__(problem, options or PSOOptions(), SwarmFunctions(Mode.PLAIN, problem.cost))
