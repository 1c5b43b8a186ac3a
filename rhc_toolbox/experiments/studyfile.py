"""Study files: a base scenario, axes of ``--set`` paths, a run count (TOML).

A study is the grid of cells spanned by its axes — each cell one resolved scenario —
times ``runs`` seeds per cell::

    name = "table1"
    base = "paper-square"          # a bundled scenario or a TOML path
    runs = 30
    seed = 2020                    # root of every run's seed (SeedSequence)
    report = "table"               # table | cells | timeseries | timing | scaling | backends
                                   #   | paper | mechanism (cells: the table and a figure
                                   #   of every cell's steady error and collisions)
    paired = false                 # true: run i of every cell has the same seed
    diagnostics = false            # true: record the solvers' diagnostics in every run
    [set]                          # fixed overrides of every cell
    "solver.warm_start" = false
    [[axis]]                       # one path and its values ...
    path = "solver.name"
    values = ["pso", "rhpso", "smc-pso"]
    [[axis]]                       # ... or several paths zipped together
    paths = ["solver.name", "solver.generations"]
    values = [["pso", 50], ["pso", 100]]
    [quick]                        # --quick: fewer runs, a shorter scenario
    runs = 2
    set = { duration = 8.0 }

A ``paper`` study instead ``include``s other studies by name and writes one report.

``paired = true`` gives run i of every cell the same seed (common random numbers: a
difference between two cells' run i is the cells' difference, not another draw; the
default keys each run's seed by its cell as well). ``diagnostics = true`` runs every
cell with the solvers' diagnostics (``simulate(..., diagnostics=True)``) and stores them
with the traces (:data:`DIAGNOSTIC_TRACES`); it never changes a run.
Everything is validated at load time: an unknown key, an empty axis, a path that does
not exist in the scenario (every cell is resolved and validated like a scenario file),
each a one-line :class:`~rhc_toolbox.errors.ScenarioError` naming the field.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import types
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.scenarios import load_scenario, read_named_toml

REPORTS = (
    "table",
    "cells",
    "timeseries",
    "timing",
    "scaling",
    "backends",
    "paper",
    "mechanism",
    "passes",
    "fairness",
    "readings",
    "heading-repair",
    "hull-speed",
)
_KEYS = (
    "name", "base", "runs", "seed", "report", "set", "axis", "quick", "include", "workers",
    "paired", "diagnostics",
)  # fmt: skip


@dataclass(frozen=True)
class Axis:
    """One axis of a study: ``paths`` set together to each row of ``values``."""

    paths: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]


@dataclass(frozen=True)
class Cell:
    """One cell of a study: its overrides (axis values), label and resolved scenario.

    ``key`` identifies the cell by its resolved scenario (without the seed), so the same
    cell named by two studies is the same cell, with the same runs.
    """

    label: Mapping[str, Any]
    scenario: Scenario

    @property
    def key(self) -> str:
        """A hash of the resolved scenario without the seed."""
        return scenario_key(self.scenario)

    @property
    def title(self) -> str:
        """``path=value`` pairs of the axes, or the scenario name for a single cell."""
        return ", ".join(f"{k}={v}" for k, v in self.label.items()) or self.scenario.name


@dataclass(frozen=True)
class StudySpec:
    """A validated study file (see the module docstring)."""

    name: str
    base: str
    runs: int
    seed: int
    report: str
    fixed: Mapping[str, Any]
    axes: tuple[Axis, ...]
    quick_runs: int
    quick_set: Mapping[str, Any]
    include: tuple[str, ...]
    workers: int | None
    paired: bool = False
    diagnostics: bool = False

    def cells(self, quick: bool = False) -> tuple[Cell, ...]:
        """Every cell of the grid, resolved and validated (the product of the axes)."""
        rows = [[dict(zip(a.paths, v, strict=True)) for v in a.values] for a in self.axes]
        cells = []
        for combination in itertools.product(*rows):
            label: dict[str, Any] = {}
            for part in combination:
                label.update(part)
            overrides = {**self.fixed, **label, **(self.quick_set if quick else {})}
            cells.append(Cell(types.MappingProxyType(label), load_scenario(self.base, **overrides)))
        return tuple(cells)

    def run_count(self, quick: bool = False) -> int:
        """Runs per cell (``[quick] runs`` with ``quick``)."""
        return self.quick_runs if quick else self.runs


KEY_NEUTRAL_SOLVER_OPTIONS: Mapping[str, Any] = types.MappingProxyType(
    {"objective": "shared", "repair_first_input": False, "rank_repaired": True}
)
"""Solver options added after studies had been stored, with the value every earlier run
had: at that value an option is left out of a cell's key, so a cell stored before the
option existed keeps its key, and so its runs' seeds and stored runs."""


def scenario_key(scenario: Scenario) -> str:
    """A hash of a resolved scenario without its seed (16 hex digits); solver options at
    their :data:`KEY_NEUTRAL_SOLVER_OPTIONS` value are left out."""
    data = scenario.to_dict()
    data.pop("seed")
    solver = data["solver"]
    for name, neutral in KEY_NEUTRAL_SOLVER_OPTIONS.items():
        if solver.get(name) == neutral:
            del solver[name]
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def bundled_studies() -> tuple[str, ...]:
    """Names of the studies shipped with the toolbox."""
    root = resources.files("rhc_toolbox.scenarios.studies")
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml")))


def read_study(name_or_path: str | Path) -> StudySpec:
    """Read and validate a bundled study by name or a study file by path."""
    text = str(name_or_path)
    data, _ = read_named_toml(
        text, "rhc_toolbox.scenarios.studies", text, "study", bundled_studies()
    )
    return study_from_dict(data)


MAX_RUNS_PER_CELL = 10_000
"""The most runs one cell may have (``runs``, ``[quick] runs``, ``--runs``): at the
paper scenario's ≈ 5 s of one core per run that is 14 h per cell, and ten thousand runs
resolve a collision rate to ±1 % (95 %); more is a typo, not a study."""


def runs_value(value: object, field: str) -> int:
    """``value`` as runs per cell: an integer in 1..:data:`MAX_RUNS_PER_CELL`.

    Raises
    ------
    ScenarioError
        Under ``field``, with the range and why it ends there.
    """
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_RUNS_PER_CELL:
        shown = f"{value!r}" if not isinstance(value, int) or abs(value) < 10**12 else "more"
        raise ScenarioError(
            field,
            f"must be an integer in 1..{MAX_RUNS_PER_CELL} runs per cell, about 14 h of one "
            f"core per cell with the paper scenario (got {shown})",
        )
    return value


def _int(data: Mapping[str, Any], key: str, default: int | None, low: int) -> int:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ScenarioError(key, f"must be an integer ≥ {low} (got {value!r})")
    return value


def _table(data: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise ScenarioError(key, f"must be a table (got {value!r})")
    return types.MappingProxyType(dict(value))


def _axis(i: int, raw: object) -> Axis:
    where = f"axis[{i}]"
    if not isinstance(raw, Mapping):
        raise ScenarioError(where, "must be a table with path (or paths) and values")
    unknown = sorted(set(raw) - {"path", "paths", "values"})
    if unknown:
        raise ScenarioError(f"{where}.{unknown[0]}", "unknown key; allowed: path, paths, values")
    if ("path" in raw) == ("paths" in raw):
        raise ScenarioError(where, "give exactly one of path (one key) or paths (zipped keys)")
    paths = (raw["path"],) if "path" in raw else raw["paths"]
    if (
        not isinstance(paths, list | tuple)
        or not paths
        or not all(isinstance(p, str) and p for p in paths)
    ):
        raise ScenarioError(f"{where}.paths", "must be a non-empty list of dotted key paths")
    values = raw.get("values")
    if not isinstance(values, list) or not values:
        raise ScenarioError(f"{where}.values", "must be a non-empty list")
    if "path" in raw:
        rows = tuple((v,) for v in values)
    else:
        for j, row in enumerate(values):
            if not isinstance(row, list) or len(row) != len(paths):
                raise ScenarioError(
                    f"{where}.values[{j}]", f"must list {len(paths)} values, one per path"
                )
        rows = tuple(tuple(row) for row in values)
    return Axis(tuple(paths), rows)


def study_from_dict(data: Mapping[str, Any]) -> StudySpec:
    """Validate parsed study TOML (every cell resolved and validated as a scenario)."""
    unknown = sorted(set(data) - set(_KEYS))
    if unknown:
        raise ScenarioError(unknown[0], f"unknown key; allowed: {', '.join(_KEYS)}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise ScenarioError("name", "must be a non-empty string")
    report = data.get("report", "table")
    if report not in REPORTS:
        raise ScenarioError("report", f"must be one of {', '.join(REPORTS)} (got {report!r})")
    include = data.get("include", [])
    if not isinstance(include, list) or not all(isinstance(n, str) for n in include):
        raise ScenarioError("include", "must be a list of study names")
    if report == "paper" and not include:
        raise ScenarioError("include", "a paper report names the studies it includes")
    quick = _table(data, "quick")
    unknown_quick = sorted(set(quick) - {"runs", "set"})
    if unknown_quick:
        raise ScenarioError(f"quick.{unknown_quick[0]}", "unknown key; allowed: runs, set")
    raw_axes = data.get("axis", [])
    if not isinstance(raw_axes, list):
        raise ScenarioError("axis", "must be an array of tables ([[axis]])")
    workers = data.get("workers")
    if workers is not None:
        workers = _int(data, "workers", None, 1)
    runs = runs_value(data.get("runs", 1), "runs")
    flags = {}
    for key in ("paired", "diagnostics"):
        flags[key] = data.get(key, False)
        if not isinstance(flags[key], bool):
            raise ScenarioError(key, f"must be true or false (got {flags[key]!r})")
    spec = StudySpec(
        name=name,
        base=str(data.get("base", "paper-square")),
        runs=runs,
        seed=_int(data, "seed", 0, 0),
        report=report,
        fixed=_table(data, "set"),
        axes=tuple(_axis(i, a) for i, a in enumerate(raw_axes)),
        quick_runs=runs_value(quick.get("runs", min(2, runs)), "quick.runs"),
        quick_set=_table(quick, "set"),
        include=tuple(include),
        workers=workers,
        paired=flags["paired"],
        diagnostics=flags["diagnostics"],
    )
    if not include:
        for quick_mode in (False, True):
            try:
                spec.cells(quick_mode)
            except ScenarioError as error:  # name the study's own path to the field
                where = "quick.set" if quick_mode and error.field in spec.quick_set else "axis"
                where = "set" if error.field in spec.fixed else where
                raise ScenarioError(f"{where}: {error.field}", error.message) from None
    return spec
