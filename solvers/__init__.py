"""RHC backends behind one protocol (``rhc_toolbox.solvers``).

The backends are registered once, as specs, in :data:`rhc_toolbox.config.registry.BACKENDS`;
:func:`make` and :func:`available` read that registry.

>>> from rhc_toolbox import load_scenario
>>> from rhc_toolbox.control.problem import RHCProblem
>>> from rhc_toolbox import solvers
>>> problem = RHCProblem.from_scenario(load_scenario("paper-square"))
>>> solver = solvers.make("pso", problem, generations=100)
"""

from __future__ import annotations

from typing import Any

from rhc_toolbox.config import registry
from rhc_toolbox.config.convert import from_mapping, to_plain
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.base import (
    InitialSwarm,
    RepairStats,
    SolveDiagnostics,
    Solver,
    SolveResult,
    SolveStatus,
)

__all__ = [
    "InitialSwarm",
    "RepairStats",
    "SolveDiagnostics",
    "SolveResult",
    "SolveStatus",
    "Solver",
    "available",
    "make",
    "spec",
]


def available() -> tuple[str, ...]:
    """Names of the registered backends."""
    return registry.names(registry.BACKENDS)


def spec(name: str) -> registry.Spec:
    """The registered spec of backend ``name`` (ScenarioError listing the others)."""
    return registry.backend(name)


def make(name: str, problem: RHCProblem, options: Any = None, **overrides: Any) -> Solver:
    """Build backend ``name`` for ``problem``.

    Parameters
    ----------
    name
        A registered backend (see :func:`available`).
    problem
        The shared :class:`~rhc_toolbox.control.problem.RHCProblem`.
    options
        An instance of the backend's options dataclass (defaults if omitted).
    **overrides
        Individual option fields, validated like a scenario's ``[solver]`` table.

    Raises
    ------
    ScenarioError
        For an unknown name (listing the available ones) or invalid options.
    """
    entry = registry.backend(name)
    cls = entry.options
    base = options if options is not None else cls()
    if not isinstance(base, cls):
        raise TypeError(f"options for {name!r} must be {cls.__name__}, got {type(base).__name__}")
    if overrides:
        base = from_mapping(cls, {**to_plain(base), **overrides}, "solver")
    backend: Solver = entry.load()(problem, base)
    return backend
