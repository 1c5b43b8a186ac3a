"""RHC backends behind one protocol (``rhc_toolbox.solvers``).

>>> from rhc_toolbox import load_scenario
>>> from rhc_toolbox.problem import RHCProblem
>>> from rhc_toolbox import solvers
>>> problem = RHCProblem.from_scenario(load_scenario("paper-square"))
>>> solver = solvers.make("pso", problem, generations=100)
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Callable, Mapping
from typing import Any

from rhc_toolbox.config import from_mapping, to_plain
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.options import SOLVER_OPTIONS
from rhc_toolbox.problem import RHCProblem
from rhc_toolbox.solvers.base import Solver, SolveResult, SolveStatus
from rhc_toolbox.solvers.ipopt import IpoptSolver
from rhc_toolbox.solvers.pso import PSOSolver
from rhc_toolbox.solvers.rhpso import RHPSOSolver
from rhc_toolbox.solvers.smc_pso import SMCPSOSolver

__all__ = ["SolveResult", "SolveStatus", "Solver", "available", "make", "swarm"]

_FACTORIES: Mapping[str, Callable[[RHCProblem, Any], Solver]] = types.MappingProxyType(
    {"pso": PSOSolver, "rhpso": RHPSOSolver, "smc-pso": SMCPSOSolver, "ipopt": IpoptSolver}
)


def available() -> tuple[str, ...]:
    """Names of the registered backends."""
    return tuple(_FACTORIES)


def make(name: str, problem: RHCProblem, options: Any = None, **overrides: Any) -> Solver:
    """Build backend ``name`` for ``problem``.

    Parameters
    ----------
    name
        A registered backend (see :func:`available`).
    problem
        The shared :class:`~rhc_toolbox.problem.RHCProblem`.
    options
        An instance of the backend's options dataclass (defaults if omitted).
    **overrides
        Individual option fields, validated like a scenario's ``[solver]`` table.

    Raises
    ------
    ScenarioError
        For an unknown name (listing the available ones) or invalid options.
    """
    if name not in _FACTORIES:
        raise ScenarioError(
            "solver.name", f"unknown solver {name!r}; available: {', '.join(available())}"
        )
    cls = SOLVER_OPTIONS[name]
    base = options if options is not None else cls()
    if not isinstance(base, cls):
        raise TypeError(f"options for {name!r} must be {cls.__name__}, got {type(base).__name__}")
    if overrides:
        merged = {**to_plain(base), **overrides}
        base = from_mapping(cls, merged, "solver")
    assert dataclasses.is_dataclass(base)
    return _FACTORIES[name](problem, base)
