"""Typed options of every backend and estimator.

Options are plain frozen dataclasses on the lowest floor, so the scenario loader can
validate a ``[solver]`` or ``[estimator]`` table at load time, before any solver is
built, and the backends (a floor above) consume the same objects. Adding a backend
means adding its options class here and registering it in :data:`SOLVER_OPTIONS`.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rhc_toolbox.config import check, from_mapping
from rhc_toolbox.errors import ScenarioError


@dataclass(frozen=True)
class PSOOptions:
    """Options of the global-best PSO of Eq. 13 (Kennedy & Eberhart 1995).

    Attributes
    ----------
    particles
        Swarm size (paper: 50).
    generations
        Number of generations L_max (paper: 50 and 100).
    c1, c2
        Cognitive and social acceleration coefficients (paper: 2.0, 2.0).
    w_start, w_end
        Linear inertia schedule w_l = w_start − (w_start − w_end)·l/L_max
        (paper: 0.9 − 0.5·l/L_max).
    velocity_clamp
        Per-coordinate velocity limit as a fraction of the input range (0, 1].
    warm_start
        Put the shifted previous plan into the initial swarm as one particle.
    """

    particles: int = 50
    generations: int = 50
    c1: float = 2.0
    c2: float = 2.0
    w_start: float = 0.9
    w_end: float = 0.4
    velocity_clamp: float = 0.5
    warm_start: bool = True

    def __post_init__(self) -> None:
        check(self.particles >= 2, "particles", f"must be ≥ 2 (got {self.particles})")
        check(self.generations >= 0, "generations", f"must be ≥ 0 (got {self.generations})")
        check(self.c1 >= 0, "c1", f"must be ≥ 0 (got {self.c1})")
        check(self.c2 >= 0, "c2", f"must be ≥ 0 (got {self.c2})")
        for name in ("w_start", "w_end"):
            value = getattr(self, name)
            check(0 <= value <= 2, name, f"must be in [0, 2] (got {value})")
        check(
            0 < self.velocity_clamp <= 1,
            "velocity_clamp",
            f"must be in (0, 1] (got {self.velocity_clamp})",
        )


@dataclass(frozen=True)
class TruthOptions:
    """The ``truth`` estimator has no options: it returns the true current."""


SOLVER_OPTIONS: Mapping[str, type[Any]] = types.MappingProxyType({"pso": PSOOptions})
"""Backend name → options dataclass (read-only)."""

ESTIMATOR_OPTIONS: Mapping[str, type[Any]] = types.MappingProxyType({"truth": TruthOptions})
"""Estimator name → options dataclass (read-only)."""


def parse_named_options(
    table: Mapping[str, Any], registry: Mapping[str, type[Any]], path: str
) -> tuple[str, Any]:
    """Validate a ``{name = ..., <options>}`` table against a registry of option types.

    Every key must belong to at least one registered options class (so a typo is an
    error, while keys meant for another backend may stay in the file); every key is
    type- and range-checked by each class that declares it; the options of the named
    entry are returned.

    Returns
    -------
    tuple
        ``(name, options)`` where ``options`` is an instance of ``registry[name]``.
    """
    if "name" not in table:
        raise ScenarioError(f"{path}.name", f"missing; one of: {', '.join(registry)}")
    name = table["name"]
    if not isinstance(name, str) or name not in registry:
        raise ScenarioError(
            f"{path}.name",
            f"unknown {_describe_kind(path)} {name!r}; one of: {', '.join(registry)}",
        )
    rest = {k: v for k, v in table.items() if k != "name"}
    known = {f.name for cls in registry.values() for f in dataclasses.fields(cls)}
    unknown = sorted(set(rest) - known)
    if unknown:
        raise ScenarioError(
            f"{path}.{unknown[0]}",
            f"unknown key; allowed keys here: name, {', '.join(sorted(known))}",
        )
    chosen = None
    for entry, cls in registry.items():
        own = {f.name for f in dataclasses.fields(cls)}
        options = from_mapping(cls, {k: v for k, v in rest.items() if k in own}, path)
        if entry == name:
            chosen = options
    return name, chosen


def _describe_kind(path: str) -> str:
    return "solver" if path.endswith("solver") else "estimator"
