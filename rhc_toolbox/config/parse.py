"""Plain data (parsed TOML) into a validated :class:`~rhc_toolbox.config.scenario.Scenario`.

Each table's dataclass checks its own fields; this module adds what spans tables: one
size per vehicle everywhere, a neighbor graph that ties every vehicle to the reference
(Eq. 2), a duration of at least one step. Checks that need the world's maths live in
:mod:`rhc_toolbox.world.checks`; the loader (:mod:`rhc_toolbox.scenarios`) runs both.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from rhc_toolbox.config import layout
from rhc_toolbox.config.convert import check, from_mapping, plain_data, seed_value
from rhc_toolbox.config.scenario import (
    CORE_TABLES,
    TOP_LEVEL,
    EstimatorConfig,
    Scenario,
    SolverConfig,
)
from rhc_toolbox.errors import ScenarioError


def parse_scenario(data: Mapping[str, Any]) -> Scenario:
    """Validate plain nested data (parsed TOML) into a :class:`Scenario`: every table's
    fields and the checks across tables (sizes, the neighbor graph, duration).

    The world's checks (:func:`rhc_toolbox.world.checks.check_world`) are not run here;
    :func:`rhc_toolbox.scenarios.scenario_from_dict` runs both.

    Raises
    ------
    ScenarioError
        Naming the first offending field and what is allowed.

    Generated formations, graphs and initial poses (:mod:`rhc_toolbox.config.layout`) are
    expanded into explicit lists first. numpy scalars and arrays count as the Python values
    they hold (:func:`~rhc_toolbox.config.convert.plain_data`).
    """
    data = layout.expand(plain_data(data))
    unknown = sorted(set(data) - set(TOP_LEVEL))
    if unknown:
        raise ScenarioError(unknown[0], f"unknown key; allowed: {', '.join(TOP_LEVEL)}")
    for key in TOP_LEVEL:
        if key not in data:
            raise ScenarioError(key, "missing required field")
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise ScenarioError("name", "must be a non-empty string")
    duration = data["duration"]
    if isinstance(duration, bool) or not isinstance(duration, int | float):
        raise ScenarioError("duration", f"must be a number of seconds (got {duration!r})")
    if not math.isfinite(duration) or duration <= 0:
        raise ScenarioError("duration", f"must be a finite number > 0 s (got {duration})")
    seed = seed_value(data["seed"])
    tables: dict[str, Any] = {
        key: from_mapping(cls, data[key], key) for key, cls in CORE_TABLES.items()
    }
    for key in ("solver", "estimator"):
        if not isinstance(data[key], Mapping):
            raise ScenarioError(key, "must be a table")
    scenario = Scenario(
        name=name,
        duration=float(duration),
        seed=seed,
        solver=SolverConfig.parse(data["solver"]),
        estimator=EstimatorConfig.parse(data["estimator"]),
        **tables,
    )
    _check_consistency(scenario)
    return scenario


def _without_reference_path(
    mu: tuple[int, ...], neighbors: tuple[tuple[int, ...], ...]
) -> list[int]:
    """0-based vehicles from which no chain of neighbor links (1-based ids) reaches a
    vehicle with μ = 1."""
    tied = {j for j, m in enumerate(mu) if m == 1}
    grown = True
    while grown:
        new = {
            j for j, nbrs in enumerate(neighbors) if j not in tied and tied & {i - 1 for i in nbrs}
        }
        grown = bool(new)
        tied |= new
    return sorted(set(range(len(mu))) - tied)


def _check_consistency(s: Scenario) -> None:
    """Cross-table checks: shapes that depend on the vehicle count, graph sanity."""
    graph = s.formation.graph
    sized = {
        "vehicles.initial": (len(s.vehicles.initial), "poses"),
        "formation.graph.mu": (len(graph.mu), "entries"),
        "formation.graph.neighbors": (len(graph.neighbors), "lists"),
        **{
            f"formation.patterns.{name}": (len(offsets), "offsets")
            for name, offsets in s.formation.patterns.items()
        },
    }
    counts = [size for size, _ in sized.values()]
    n = max(set(counts), key=lambda c: (counts.count(c), c == s.vehicles.count))
    for field, (size, what) in sized.items():
        check(
            size == n,
            field,
            f"must have {n} {what}, one per vehicle ({n} vehicles elsewhere in the scenario) "
            f"(got {size})",
        )
    for j, mu in enumerate(graph.mu):
        check(mu in (0, 1), f"formation.graph.mu[{j}]", f"must be 0 or 1 (got {mu})")
    for j, nbrs in enumerate(graph.neighbors):
        for i in nbrs:
            check(
                1 <= i <= n and i != j + 1,
                f"formation.graph.neighbors[{j}]",
                f"ids must be in 1..{n} and not the vehicle itself ({j + 1}) (got {i})",
            )
        check(
            len(nbrs) + graph.mu[j] > 0,
            f"formation.graph.neighbors[{j}]",
            "vehicle has neither the reference (mu = 0) nor a neighbor; Eq. 2 is undefined",
        )
    cut_off = _without_reference_path(graph.mu, graph.neighbors)
    check(
        not cut_off,
        "formation.graph.neighbors",
        f"vehicles {', '.join(str(j + 1) for j in cut_off)} have no neighbor path to a "
        "vehicle with mu = 1, so their desired positions (Eq. 2) are not tied to the reference",
    )
    dt = s.controller.dt
    check(
        s.duration >= dt,
        "duration",
        f"must be at least one step, controller.dt = {dt} s (got {s.duration})",
    )
