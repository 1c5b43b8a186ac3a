"""Generated formations, neighbour graphs and initial poses for larger swarms.

The paper's scenario lists every offset, neighbour and pose by hand, which does not
scale to 16 vehicles. A scenario file may instead ask for them; :func:`expand` turns
the requests into the explicit lists before validation, so everything downstream (the
validator, :class:`~rhc_toolbox.world.formation.Formation`, the saved ``scenario.toml``)
sees ordinary lists.

Keys (N from ``vehicles.count``, or from the length of an explicit ``vehicles.initial``):

- ``[formation.patterns] NAME = { shape = "line" | "column" | "wedge" | "grid",
  spacing = s, ... }``: path-frame offsets (x forward, y left), centred on the
  reference point:

  - ``line``: line abreast, vehicle 1 leftmost, neighbours ``s`` apart;
  - ``column``: single file, vehicle 1 in front;
  - ``wedge``: vehicle 1 at the apex, then alternately right and left arms at
    ``angle_deg`` (30–90°, default 45°) behind it, ``s`` apart along each arm;
  - ``grid``: ``columns`` across (default ⌈√N⌉), rows behind each other, filled row by
    row from the front-left, ``s`` apart both ways.

  Every pair is at least ``s`` apart (tested).
- ``[formation.graph] kind = "chain" | "tree" | "k-nearest"`` (instead of ``mu`` and
  ``neighbors``): vehicle 1 follows the reference (μ_1 = 1) and every other vehicle a
  neighbour path to it, so Eq. 2 is defined.

  - ``chain``: N_j = {j − 1};
  - ``tree``: N_j = {parent}, parent = ⌊(j − 2)/b⌋ + 1 with ``branching`` b (default 2);
  - ``k-nearest``: vehicles ordered by their distance to vehicle 1 in ``pattern``
    (default: the first scheduled one), each takes the ``k`` (default 2) nearest of
    those before it.

  ``reference = "root"`` (default; only vehicle 1 has μ = 1) or ``"all"`` (μ_j = 1
  for every vehicle, as in the paper).
- ``vehicles.initial = { pattern = NAME, behind = b }``: vehicle j starts at
  p_r(0) + R(ψ_r(0))(p_j − [b, 0]) with heading ψ_r(0), where p_j is its offset in
  pattern NAME.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.convert import finite_number
from rhc_toolbox.config.scenario import MAX_VEHICLES
from rhc_toolbox.errors import ScenarioError

FloatArray = npt.NDArray[np.float64]

SHAPES = ("line", "column", "wedge", "grid")
GRAPHS = ("chain", "tree", "k-nearest")


def _number(table: Mapping[str, Any], key: str, path: str, default: float | None = None) -> float:
    """A finite number from ``table`` (``default`` when absent; required when None)."""
    if key not in table:
        if default is None:
            raise ScenarioError(f"{path}.{key}", "missing required field")
        return default
    return finite_number(table[key], f"{path}.{key}")


def _integer(table: Mapping[str, Any], key: str, path: str, default: int) -> int:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{path}.{key}", f"must be an integer (got {value!r})")
    return value


def _only(table: Mapping[str, Any], allowed: tuple[str, ...], path: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ScenarioError(
            f"{path}.{unknown[0]}", f"unknown key; allowed keys here: {', '.join(allowed)}"
        )


def pattern_offsets(
    shape: str, n: int, spacing: float, *, columns: int | None = None, angle_deg: float = 45.0
) -> FloatArray:
    """Path-frame offsets (n × 2) of a generated pattern, centred on the reference point.

    Parameters
    ----------
    shape
        ``line``, ``column``, ``wedge`` or ``grid`` (see the module docstring).
    n
        Number of vehicles N ≥ 1.
    spacing
        Distance between neighbouring vehicles (m), > 0.
    columns
        ``grid`` only: vehicles across (default ⌈√N⌉).
    angle_deg
        ``wedge`` only: angle of each arm from straight behind (30–90°).
    """
    index = np.arange(n, dtype=float)
    if shape == "line":
        xy = np.column_stack([np.zeros(n), spacing * ((n - 1) / 2 - index)])
    elif shape == "column":
        xy = np.column_stack([spacing * ((n - 1) / 2 - index), np.zeros(n)])
    elif shape == "wedge":
        rank = np.ceil(index / 2)
        side = np.where(index % 2 == 1, -1.0, 1.0)  # odd: right arm, even: left arm
        angle = math.radians(angle_deg)
        xy = np.column_stack(
            [-rank * spacing * math.cos(angle), side * rank * spacing * math.sin(angle)]
        )
    elif shape == "grid":
        cols = columns if columns is not None else math.ceil(math.sqrt(n))
        row, col = np.divmod(np.arange(n), cols)
        xy = np.column_stack([-spacing * row, spacing * ((cols - 1) / 2 - col)]).astype(float)
    else:
        raise ValueError(f"unknown shape {shape!r}; one of {', '.join(SHAPES)}")
    return np.asarray(xy - xy.mean(axis=0), dtype=float)


def _generated_pattern(table: Mapping[str, Any], n: int, path: str) -> list[list[float]]:
    shape = table.get("shape")
    if shape not in SHAPES:
        raise ScenarioError(f"{path}.shape", f"must be one of {', '.join(SHAPES)} (got {shape!r})")
    allowed = {"wedge": ("angle_deg",), "grid": ("columns",)}.get(shape, ())
    _only(table, ("shape", "spacing", *allowed), path)
    spacing = _number(table, "spacing", path)
    if spacing <= 0:
        raise ScenarioError(f"{path}.spacing", f"must be > 0 m (got {spacing})")
    angle = _number(table, "angle_deg", path, 45.0)
    if not 30.0 <= angle <= 90.0:
        raise ScenarioError(f"{path}.angle_deg", f"must be in [30, 90] degrees (got {angle})")
    columns = _integer(table, "columns", path, math.ceil(math.sqrt(n)))
    if not 1 <= columns <= n:
        raise ScenarioError(f"{path}.columns", f"must be in [1, {n}] (got {columns})")
    offsets = pattern_offsets(shape, n, spacing, columns=columns, angle_deg=angle)
    return [[float(x), float(y)] for x, y in offsets]


def graph_edges(
    kind: str, n: int, *, branching: int = 2, k: int = 2, offsets: FloatArray | None = None
) -> tuple[tuple[int, ...], ...]:
    """Generated neighbour sets N_j (1-based ids), vehicle 1 the root.

    Parameters
    ----------
    kind
        ``chain``, ``tree`` or ``k-nearest`` (see the module docstring).
    n
        Number of vehicles.
    branching
        ``tree``: children per vehicle.
    k
        ``k-nearest``: neighbours per vehicle (fewer near the root).
    offsets
        ``k-nearest``: the pattern's offsets (n × 2) in which distances are measured.
    """
    if kind == "chain":
        return tuple(() if j == 0 else (j,) for j in range(n))
    if kind == "tree":
        return tuple(() if j == 0 else ((j - 1) // branching + 1,) for j in range(n))
    if kind == "k-nearest":
        if offsets is None:
            raise ValueError("k-nearest needs the pattern's offsets")
        xy = np.asarray(offsets, dtype=float)
        from_root = np.linalg.norm(xy - xy[0], axis=1)
        order = sorted(range(n), key=lambda j: (j != 0, from_root[j], j))
        edges: list[tuple[int, ...]] = [()] * n
        for rank, j in enumerate(order[1:], start=1):
            earlier = order[:rank]
            distance = np.linalg.norm(xy[earlier] - xy[j], axis=1)
            nearest = [earlier[i] for i in np.lexsort((earlier, distance))[:k]]
            edges[j] = tuple(sorted(i + 1 for i in nearest))
        return tuple(edges)
    raise ValueError(f"unknown graph kind {kind!r}; one of {', '.join(GRAPHS)}")


def _generated_graph(
    table: Mapping[str, Any], n: int, patterns: Mapping[str, Any], first: str | None, path: str
) -> dict[str, Any]:
    kind = table["kind"]
    if kind not in GRAPHS:
        raise ScenarioError(f"{path}.kind", f"must be one of {', '.join(GRAPHS)} (got {kind!r})")
    allowed = {"tree": ("branching",), "k-nearest": ("k", "pattern")}.get(kind, ())
    _only(table, ("kind", "reference", *allowed), path)
    reference = table.get("reference", "root")
    if reference not in ("root", "all"):
        raise ScenarioError(f"{path}.reference", f"must be 'root' or 'all' (got {reference!r})")
    branching = _integer(table, "branching", path, 2)
    if branching < 1:
        raise ScenarioError(f"{path}.branching", f"must be an integer ≥ 1 (got {branching})")
    k = _integer(table, "k", path, 2)
    if k < 1:
        raise ScenarioError(f"{path}.k", f"must be an integer ≥ 1 (got {k})")
    offsets = None
    if kind == "k-nearest":
        name = table.get("pattern", first)
        if not isinstance(name, str) or name not in patterns:
            raise ScenarioError(
                f"{path}.pattern", f"unknown pattern {name!r}; defined: {', '.join(patterns)}"
            )
        offsets = _offsets_of(patterns[name], n, f"formation.patterns.{name}")
    edges = graph_edges(kind, n, branching=branching, k=k, offsets=offsets)
    mu = [1] * n if reference == "all" else [1] + [0] * (n - 1)
    return {"mu": mu, "neighbors": [list(e) for e in edges]}


def _offsets_of(pattern: Any, n: int, path: str) -> FloatArray:
    """A pattern's offsets as an array (n × 2), failing like the validator would."""
    try:
        xy = np.asarray(pattern, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(path, "must be an array of [x, y] offsets") from None
    if xy.shape != (n, 2):
        raise ScenarioError(path, f"must have {n} offsets [x, y], one per vehicle")
    return xy


def _initial_poses(
    table: Mapping[str, Any], patterns: Mapping[str, Any], waypoints: Any, n: int, path: str
) -> list[list[float]]:
    _only(table, ("pattern", "behind"), path)
    name = table.get("pattern")
    if not isinstance(name, str) or name not in patterns:
        raise ScenarioError(
            f"{path}.pattern", f"unknown pattern {name!r}; defined: {', '.join(patterns)}"
        )
    behind = _number(table, "behind", path, 0.0)
    offsets = _offsets_of(patterns[name], n, f"formation.patterns.{name}")
    try:
        (x0, y0), (x1, y1) = (tuple(map(float, w)) for w in waypoints[:2])
    except (TypeError, ValueError, IndexError):
        raise ScenarioError(
            "reference.waypoints", "must hold at least 2 points [x, y] (needed by vehicles.initial)"
        ) from None
    psi = math.atan2(y1 - y0, x1 - x0)
    c, s = math.cos(psi), math.sin(psi)
    dx, dy = offsets[:, 0] - behind, offsets[:, 1]
    return [[x0 + c * a - s * b, y0 + s * a + c * b, psi] for a, b in zip(dx, dy, strict=True)]


def expand(data: Mapping[str, Any]) -> dict[str, Any]:
    """Replace generation requests in plain scenario data by explicit lists.

    Data without requests comes back unchanged (as a copy). ``vehicles.count`` is
    consumed here; with an explicit ``vehicles.initial`` list it must match its length.

    Raises
    ------
    ScenarioError
        Naming the offending key and what is allowed.
    """
    out = copy.deepcopy(dict(data))
    vehicles = out.get("vehicles")
    formation = out.get("formation")
    if not isinstance(vehicles, dict) or not isinstance(formation, dict):
        return out  # the validator reports the missing tables
    initial = vehicles.get("initial")
    count = vehicles.pop("count", None)
    if count is not None and (
        isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_VEHICLES
    ):
        raise ScenarioError(
            "vehicles.count", f"must be an integer in 1..{MAX_VEHICLES} (got {count!r})"
        )
    if isinstance(initial, list):
        if count is not None and count != len(initial):
            raise ScenarioError(
                "vehicles.count",
                f"must equal the {len(initial)} poses of vehicles.initial (got {count})",
            )
        n = len(initial)
    elif count is not None:
        n = count
    else:
        if isinstance(initial, dict):
            raise ScenarioError("vehicles.count", "required when vehicles.initial is generated")
        return out
    patterns = formation.get("patterns")
    if isinstance(patterns, dict):
        for name, pattern in list(patterns.items()):
            if isinstance(pattern, dict):
                patterns[name] = _generated_pattern(pattern, n, f"formation.patterns.{name}")
    else:
        patterns = {}
    schedule = formation.get("schedule")
    first = None
    if isinstance(schedule, list) and schedule and isinstance(schedule[0], dict):
        first = schedule[0].get("pattern")
    graph = formation.get("graph")
    if isinstance(graph, dict) and "kind" in graph:
        formation["graph"] = _generated_graph(graph, n, patterns, first, "formation.graph")
    if isinstance(initial, dict):
        reference = out.get("reference")
        waypoints = reference.get("waypoints") if isinstance(reference, dict) else None
        vehicles["initial"] = _initial_poses(initial, patterns, waypoints, n, "vehicles.initial")
    return out
