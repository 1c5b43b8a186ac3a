"""Plain data (parsed TOML) into a validated :class:`~rhc_toolbox.config.scenario.Scenario`.

Each table's dataclass checks its own fields; this module adds what spans tables: one
size per vehicle everywhere, a neighbor graph that ties every vehicle to the reference
(Eq. 2), a duration of at least one step, and the size limits that span tables (the
generated problem's size, the run's record). Checks that need the world's maths live in
:mod:`rhc_toolbox.world.checks`; the loader (:mod:`rhc_toolbox.scenarios`) runs both.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rhc_toolbox.config import layout
from rhc_toolbox.config.convert import (
    check,
    finite_number,
    from_mapping,
    plain_data,
    seed_value,
)
from rhc_toolbox.config.scenario import (
    CORE_TABLES,
    OPTIONAL_TABLES,
    TOP_LEVEL,
    EstimatorConfig,
    Scenario,
    SolverConfig,
)
from rhc_toolbox.errors import ScenarioError

MAX_DURATION = 86_400.0
"""s: the longest ``duration`` (24 h of simulated time).

A day is far beyond any mission this toolbox models (the paper's run is 160 s), and a
run's cost grows with it: the paper scenario takes ≈ 4 ms of wall time per control step
(3.4 s for 800 steps), so 24 h at δt = 0.2 s (432,000 steps) is ≈ 30 min of work.
Measured at the limit (``/usr/bin/time rhc-toolbox run paper-square --solver pso --set
duration=86400 --set solver.particles=4 --set solver.generations=1``): 169 s, a peak of
0.89 GB, 349 MB of result arrays, a 176 MB ``result.npz``. ``duration = 1e7`` (116 days)
would be 5·10⁷ steps. The record's size is limited too, across tables
(:data:`MAX_RECORD_BYTES`), since it grows with the steps (duration / δt) and the vehicles.
"""

PROBLEM_SIZE_LIMIT = 650
"""The largest ``controller.horizon × (vehicles + 1)``: the size of the generated problem.

The generated C of a backend grows in proportion to M·(N + 1) (the rollout, M steps,
and its collision terms, M steps for each of the N − 1 others): smc-pso's, the largest,
is 3.3–3.8 kB per unit (measured: 0.19 MB at M = 10, N = 4; 1.62 MB at M = 100, N = 4;
2.18 MB at M = 10, N = 64), and gcc's time and memory grow faster than the size
(:func:`rhc_toolbox.control.codegen.estimated_compile_seconds`): 3.2 s at 50, 49 s and
1.5 GB at 500, 133 s and 3.1 GB at 650 on a 2-core machine. 650 admits the paper's
horizon (10) with the most vehicles (64, :data:`~rhc_toolbox.config.scenario.MAX_VEHICLES`)
and the longest horizon (100, :data:`~rhc_toolbox.config.scenario.MAX_HORIZON`) with up
to 5 vehicles; the two together (M = 100, N = 64: 6500, ≈ 22 MB of C) would compile for
≈ 40 min by that fit and need tens of GB.
"""

RECORD_BYTES_PER_VEHICLE_STEP = 226
"""Bytes a run records per vehicle and control step: the quantities declared in
:mod:`rhc_toolbox.sim.quantities` (194 B) and up to four per-component solve times
(32 B); a test holds it to the declaration and to a result's arrays. A run with
diagnostics (``simulate(..., diagnostics=True)``) records 16 B more (``close_steps``,
``plan_slack``) and the convergence histories of one step in ten, not counted here."""

MAX_RECORD_BYTES = 1 << 30
"""The largest record of one run (1 GiB): steps × (226·N + 8·N(N − 1)/2 + 16) bytes
(:func:`record_bytes`).

The record lives in memory for the whole run and is copied when the result is built and
saved: measured at :data:`MAX_DURATION` with 4 vehicles (a 0.38 GiB record), the peak
was 0.89 GB, ≈ 2.3 times the record, so a 1 GiB record peaks near 2.5 GB. At δt = 0.2 s
the limit admits 24 h with up to 9 vehicles, 12.9 h with 16 and 1.9 h with 64.
"""


MAX_NAME_BYTES = 100
"""The longest scenario ``name`` in UTF-8 bytes: it becomes part of a folder name
(``runs/<name>-<solver>-seed<N>``), and file systems allow 255 bytes."""

NAME_PUNCTUATION = "._+-"
"""What a scenario ``name`` may hold beside letters and digits."""


def scenario_name(value: object) -> str:
    """``value`` as a scenario name that is safe in a file name.

    Letters and digits (any script), and ``._+-`` after the first character; at most
    :data:`MAX_NAME_BYTES` bytes. So a name cannot leave an output folder (no ``/`` and
    no leading ``.``), forge a line on a terminal (no control character) or fail as a
    file name after the work (no NUL, not too long).

    Raises
    ------
    ScenarioError
        Under ``name``, saying which character or what length is not allowed.
    """
    if not isinstance(value, str) or not value:
        raise ScenarioError("name", "must be a non-empty string")
    bad = [c for c in value if not (c.isalnum() or c in NAME_PUNCTUATION)]
    if bad:
        raise ScenarioError(
            "name",
            f"must hold only letters, digits and {' '.join(NAME_PUNCTUATION)}, as it becomes "
            f"a folder name (got the character {bad[0]!r})",
        )
    if not value[0].isalnum():
        raise ScenarioError(
            "name",
            f"must start with a letter or digit, as it becomes a folder name (got {value[0]!r})",
        )
    size = len(value.encode("utf-8"))
    if size > MAX_NAME_BYTES:
        raise ScenarioError(
            "name",
            f"must be at most {MAX_NAME_BYTES} bytes, as it becomes part of a folder name "
            f"(got {size})",
        )
    return value


def record_bytes(steps: int, n_vehicles: int) -> int:
    """Bytes of a run's record: its per-vehicle quantities, the pairwise distances and
    the time and error series, for ``steps`` control steps of ``n_vehicles`` vehicles."""
    pairs = n_vehicles * (n_vehicles - 1) // 2
    return steps * (RECORD_BYTES_PER_VEHICLE_STEP * n_vehicles + 8 * pairs + 16)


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
    allowed = (*TOP_LEVEL, *OPTIONAL_TABLES)
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ScenarioError(unknown[0], f"unknown key; allowed: {', '.join(allowed)}")
    for key in TOP_LEVEL:
        if key not in data:
            raise ScenarioError(key, "missing required field")
    name = scenario_name(data["name"])
    duration = finite_number(data["duration"], "duration")
    if not 0 < duration <= MAX_DURATION:
        raise ScenarioError(
            "duration",
            f"must be a number in (0, {MAX_DURATION:g}] s, at most 24 h of simulated time "
            f"(got {duration:g})",
        )
    seed = seed_value(data["seed"])
    tables: dict[str, Any] = {
        key: from_mapping(cls, data[key], key) for key, cls in CORE_TABLES.items()
    }
    tables.update(
        (key, from_mapping(cls, data[key], key))
        for key, cls in OPTIONAL_TABLES.items()
        if key in data
    )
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
    refresh = s.forecast.refresh
    check(
        refresh == 0 or refresh >= dt,
        "forecast.refresh",
        f"must be 0 (one forecast per run) or at least controller.dt = {dt} s: a forecast "
        f"is read once per control step, so a shorter refresh only draws forecasts that no "
        f"step reads, {s.duration / refresh:.3g} of them (got {refresh:g})"
        if refresh
        else "",
    )
    _check_sizes(s)


def _check_sizes(s: Scenario) -> None:
    """The limits across tables: the generated problem's size and the run's record."""
    M, N = s.controller.horizon, s.vehicles.count
    size = M * (N + 1)
    check(
        size <= PROBLEM_SIZE_LIMIT,
        "controller.horizon",
        f"horizon × (vehicles + 1) must be ≤ {PROBLEM_SIZE_LIMIT}, the generated C grows with "
        f"it and compiles for minutes beyond: with {N} vehicles, horizon must be in "
        f"1..{PROBLEM_SIZE_LIMIT // (N + 1)} (got {M}, size {size})",
    )
    record = record_bytes(s.steps, N)
    longest = (MAX_RECORD_BYTES // record_bytes(1, N)) * s.controller.dt
    check(
        record <= MAX_RECORD_BYTES,
        "duration",
        f"with controller.dt = {s.controller.dt:g} s and {N} vehicles the run would record "
        f"{record / 2**30:.1f} GiB (limit {MAX_RECORD_BYTES / 2**30:g} GiB): duration must be "
        f"in (0, {longest:.10g}] s (got {s.duration:g})",
    )
