"""Conventional global-best PSO backend (Kennedy & Eberhart 1995; Eq. 13).

Uniform random initialisation inside the input bounds (plus, with
``warm_start = true``, the shifted previous plan as one particle), positions clipped to
the bounds, and no collision handling in the search: no repair, no rejection.

What it ranks particles by is ``options.objective``:

- ``"tracking"``: the smooth tracking cost alone (``problem.tracking_cost``), a search
  that does not take collisions into account — the paper's conventional PSO
  ("collisions occur in all results"), used for the "conventional PSO" cells of the
  bundled ``table1``, ``fig8`` and ``paper`` studies;
- ``"shared"`` (the default): the one shared cost of Eq. 10 (``problem.cost``, collision
  penalty δt·P per close step included, DESIGN.md §3). The penalty alone rejects
  crossing particles, which makes this an RHPSO-like method without the yaw-rate repair
  ("pso (shared)" in the tables).

Either way the result reports the shared cost of the plan found.
"""

from __future__ import annotations

from rhc_toolbox.config.options import PSOOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.swarm import Mode, SwarmBackend, SwarmFunctions, ranking


class PSOSolver(SwarmBackend):
    """Global-best PSO on the shared cost or, with ``objective = "tracking"``, on the
    tracking cost alone (see the module doc)."""

    name = "pso"

    def __init__(self, problem: RHCProblem, options: PSOOptions | None = None) -> None:
        opts = options or PSOOptions()
        functions = SwarmFunctions(Mode.PLAIN, ranking(problem, opts, with_count=False))
        super().__init__(problem, opts, functions)
