"""Aggregate ``summary.json`` files of many runs into a Table 1-style comparison.

The summaries are those of single runs (``summary.json``, written by ``rhc-toolbox run``)
and those of study runs (``runs/<cell>/<i>.json`` in a study folder), found below the
folders given, in any mix. A file that is not valid JSON (truncated) or not a run summary
(:data:`REQUIRED_KEYS` missing or of the wrong kind) is skipped with one
:class:`~rhc_toolbox.errors.SummaryWarning` naming it; it never aborts the table.

Runs are grouped by study cell — the ``config_hash`` of their summary (the resolved
scenario without the seed, with the backend and estimator that ran and their options
in force) — so two cells are never merged into one row, even when they share a solver.
Summaries written before cells were recorded are grouped by solver. Per cell: the
backend, estimator, current speed, position noise σ_pos and horizon, the options that
tell cells of the same backend and estimator apart, the number of runs, N_co
(corner-window collision observations, DESIGN.md §3),
N_total = windows × runs, p_ca = (1 − N_co/N_total)·100 %, mean steady and mean
errors, the mean current-estimation RMSE (``current_rmse.mean`` of each run, averaged
over the runs; empty for summaries without it), the smallest pairwise distance seen and
the median per-vehicle solve time.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.errors import SummaryWarning
from rhc_toolbox.experiments.runs import RunStore
from rhc_toolbox.experiments.stats import Rate, mean_interval
from rhc_toolbox.experiments.tables import interval
from rhc_toolbox.sim.metrics import success_rate

FloatArray = npt.NDArray[np.float64]

REQUIRED_KEYS = (
    "solver",
    "seed",
    "collisions_per_window",
    "collision_events",
    "steady_error",
    "mean_error",
    "min_distance",
    "solve_time_ms",
)
"""The entries of a run summary the table reads; a JSON file without them is skipped."""

_STUDY_RUN = re.compile(r"[0-9]+\.json")
_CELL = re.compile(r"[0-9a-f]{16}")


@dataclass(frozen=True)
class SolverRow:
    """One solver's aggregate over its runs."""

    solver: str
    estimator: str
    current_speed: float | None
    position_std: float | None
    horizon: int | None
    cell: str
    differs: str
    runs: int
    seeds: tuple[int, ...]
    n_co: int
    n_total: int
    p_ca: float
    steady_error: float
    colliding: Rate
    """Runs with a collision event, of the runs (exact interval: :meth:`Rate.interval`)."""
    steady_interval: tuple[float, float]
    """Bootstrap 95 % interval of the mean steady error (NaNs for one run)."""
    current_rmse: float | None
    mean_error: float
    min_distance: float
    collision_events: int
    median_solve_ms: float


def is_study_run(path: Path) -> bool:
    """Whether ``path`` is the summary of a study run: ``runs/<cell>/<i>.json``."""
    return (
        _STUDY_RUN.fullmatch(path.name) is not None
        and _CELL.fullmatch(path.parent.name) is not None
        and path.parent.parent.name == "runs"
    )


def find_summaries(paths: Iterable[str | Path]) -> list[Path]:
    """Run summaries given directly or found below the given folders: ``summary.json``
    files and study runs (``runs/<cell>/<i>.json``), each once. Below a folder, in path
    order, a study's runs in the order of its table (the cells as its ``study.json``
    lists them, then the run index)."""
    found: dict[Path, None] = {}
    ranks: dict[Path, dict[str, int]] = {}

    def order(p: Path) -> tuple[str, int, int, str, int]:
        if not is_study_run(p):
            return (str(p.parent), 0, 0, p.name, 0)
        root = p.parents[2]
        if root not in ranks:
            cells = (RunStore(root).marker() or {}).get("cells")
            ranks[root] = {c: i for i, c in enumerate(cells)} if isinstance(cells, list) else {}
        rank = ranks[root].get(p.parent.name, len(ranks[root]))
        return (str(root), 1, rank, p.parent.name, int(p.stem))

    for path in map(Path, paths):
        if path.is_file():
            found.setdefault(path)
            continue
        below = [
            p
            for p in path.rglob("*.json")
            if not p.name.startswith(".") and (p.name == "summary.json" or is_study_run(p))
        ]
        for p in sorted(below, key=order):
            found.setdefault(p)
    return list(found)


def quick_studies(paths: Iterable[Path]) -> list[tuple[Path, str]]:
    """The study folders (and study names) of the study runs among ``paths`` whose
    ``study.json`` says they were run ``--quick``."""
    out: dict[Path, str] = {}
    for root in {p.parent.parent.parent for p in paths if is_study_run(p)}:
        marker = RunStore(root).marker()
        if marker and marker.get("quick"):
            out[root] = str(marker.get("name", "?"))
    return sorted(out.items())


def summary_problem(data: object) -> str | None:
    """What keeps parsed JSON from being a run summary the table can read, or None."""
    if not isinstance(data, dict):
        return f"a JSON {type(data).__name__}, not an object"
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        return f"missing {', '.join(missing)}"

    def number(value: object) -> bool:
        return isinstance(value, int | float) and not isinstance(value, bool)

    checks = {
        "solver": isinstance(data["solver"], str),
        "seed": isinstance(data["seed"], int) and not isinstance(data["seed"], bool),
        "collisions_per_window": isinstance(data["collisions_per_window"], list)
        and all(isinstance(w, int | float) for w in data["collisions_per_window"]),
        "collision_events": isinstance(data["collision_events"], list),
        "steady_error": number(data["steady_error"]),
        "mean_error": number(data["mean_error"]),
        "min_distance": data["min_distance"] is None or number(data["min_distance"]),
        "solve_time_ms": isinstance(data["solve_time_ms"], dict)
        and number(data["solve_time_ms"].get("median")),
    }
    wrong = [k for k, ok in checks.items() if not ok]
    return f"wrong kind of {', '.join(wrong)}" if wrong else None


def _cell_settings(summary: dict[str, Any]) -> dict[str, Any]:
    """The settings of a run that can tell two cells apart, flat."""
    flat = {f"solver.{k}": v for k, v in summary.get("solver_options", {}).items()}
    flat.update({f"estimator.{k}": v for k, v in summary.get("estimator_options", {}).items()})
    flat.update(
        {k: summary.get(k) for k in ("duration", "horizon", "current_speed", "position_std")}
    )
    return flat


def _differences(groups: dict[str, list[dict[str, Any]]]) -> dict[str, str]:
    """Per cell, the settings whose values differ among cells of the same backend and
    estimator."""
    by_solver: dict[tuple[str, str], list[str]] = defaultdict(list)
    for cell, runs in groups.items():
        by_solver[runs[0]["solver"], runs[0].get("estimator", "")].append(cell)
    out = {cell: "" for cell in groups}
    for cells in by_solver.values():
        if len(cells) < 2:
            continue
        settings = {cell: _cell_settings(groups[cell][0]) for cell in cells}
        keys = sorted({k for s in settings.values() for k in s})
        varying = [k for k in keys if len({json.dumps(s.get(k)) for s in settings.values()}) > 1]
        for cell in cells:
            shown = [k for k in varying if k not in ("current_speed", "horizon", "position_std")]
            out[cell] = ", ".join(f"{k}={settings[cell].get(k)}" for k in shown)
    return out


def aggregate(summaries: Sequence[dict[str, Any]]) -> list[SolverRow]:
    """Group run summaries by study cell and aggregate them (cells in first-seen order)."""
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for summary in summaries:
        groups[summary.get("config_hash") or f"solver:{summary['solver']}"].append(summary)
    differs = _differences(groups)
    rows = []
    for cell, runs in groups.items():
        first = runs[0]
        per_run, n_total = corner_collisions(runs)
        n_co = int(per_run.sum())
        rows.append(
            SolverRow(
                solver=first["solver"],
                estimator=first.get("estimator", ""),
                current_speed=first.get("current_speed"),
                position_std=first.get("position_std"),
                horizon=first.get("horizon"),
                cell=cell if first.get("config_hash") else "",
                differs=differs[cell],
                runs=len(runs),
                seeds=tuple(sorted(run["seed"] for run in runs)),
                n_co=n_co,
                n_total=n_total,
                p_ca=success_rate(n_co, n_total) if n_total else float("nan"),
                steady_error=float(np.mean([run["steady_error"] for run in runs])),
                colliding=Rate(sum(bool(run["collision_events"]) for run in runs), len(runs)),
                steady_interval=_steady_interval([run["steady_error"] for run in runs]),
                current_rmse=_mean_current_rmse(runs),
                mean_error=float(np.mean([run["mean_error"] for run in runs])),
                min_distance=_min_distance(runs),
                collision_events=sum(len(run["collision_events"]) for run in runs),
                median_solve_ms=float(np.median([run["solve_time_ms"]["median"] for run in runs])),
            )
        )
    return rows


def _steady_interval(values: Sequence[float]) -> tuple[float, float]:
    """:func:`~rhc_toolbox.experiments.stats.mean_interval` of the runs' steady errors;
    NaNs for fewer than two runs or a non-finite value."""
    if len(values) < 2 or not np.isfinite(values).all():
        return math.nan, math.nan
    return mean_interval(values)


def corner_collisions(summaries: Sequence[dict[str, Any]]) -> tuple[FloatArray, int]:
    """Per run, its collision observations in the corner windows, and N_total, the
    number of observations (windows × runs) of these runs (DESIGN.md §3)."""
    windows = [run["collisions_per_window"] for run in summaries]
    per_run = np.array([sum(w) for w in windows], dtype=float)
    return per_run, sum(len(w) for w in windows)


def _min_distance(runs: Sequence[dict[str, Any]]) -> float:
    """The smallest distance of any run (NaN when no run has one, e.g. one vehicle)."""
    values = [run["min_distance"] for run in runs if run["min_distance"] is not None]
    return float(min(values)) if values else math.nan


def _mean_current_rmse(runs: Sequence[dict[str, Any]]) -> float | None:
    """Mean over runs of each run's mean current RMSE; ``None`` when a run lacks it."""
    values = [run.get("current_rmse", {}).get("mean") for run in runs]
    if any(v is None for v in values):
        return None
    return float(np.mean(values))


def read_summaries(
    paths: Iterable[str | Path],
) -> tuple[list[dict[str, Any]], list[tuple[Path, str]]]:
    """Every run summary below ``paths`` (:func:`find_summaries`), and the files skipped
    with the reason: not readable, not valid JSON (e.g. truncated), not a run summary
    (:func:`summary_problem`)."""
    summaries: list[dict[str, Any]] = []
    skipped: list[tuple[Path, str]] = []
    for path in find_summaries(paths):
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as error:
            skipped.append((path, f"not readable ({error.__class__.__name__})"))
            continue
        except json.JSONDecodeError as error:
            skipped.append((path, f"not valid JSON, truncated? ({error})"))
            continue
        problem = summary_problem(data)
        if problem:
            skipped.append((path, f"not a run summary ({problem})"))
        else:
            summaries.append(data)
    return summaries, skipped


def load_summaries(paths: Iterable[str | Path]) -> list[dict[str, Any]]:
    """Every run summary below ``paths``; each file skipped (:func:`read_summaries`) is
    named in a :class:`~rhc_toolbox.errors.SummaryWarning`."""
    summaries, skipped = read_summaries(paths)
    for path, reason in skipped:
        warnings.warn(f"skipped {path}: {reason}", SummaryWarning, stacklevel=2)
    return summaries


def markdown_table(rows: Sequence[SolverRow]) -> str:
    """The aggregate as a Markdown table."""
    head = (
        "| solver | estimator | V_c (m/s) | σ_pos (m) | M | cell | differs in | runs "
        "| N_co / N_total | p_ca (%) | runs colliding [95 % CI] | steady_error [95 % CI] "
        "| current RMSE (m/s) | mean_error | min distance (m) | collision events "
        "| median solve (ms) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [
        f"| {r.solver} | {r.estimator} | {_number(r.current_speed)} | {_number(r.position_std)} "
        f"| {_number(r.horizon)} | {r.cell[:8]} | {r.differs} | {r.runs} | {r.n_co} / {r.n_total} "
        f"| {r.p_ca:.1f} | {_colliding(r.colliding)} "
        f"| {interval(r.steady_error, *r.steady_interval)} | "
        f"{'' if r.current_rmse is None else f'{r.current_rmse:.4f}'} | {r.mean_error:.3f} | "
        f"{r.min_distance:.2f} | "
        f"{r.collision_events} | {r.median_solve_ms:.1f} |"
        for r in rows
    ]
    return "\n".join([head, *lines])


def _colliding(rate: Rate) -> str:
    """``3/10 [7, 65] %``: the runs with a collision event and the exact interval."""
    low, high = rate.interval()
    return f"{rate.k}/{rate.n} [{100 * low:.0f}, {100 * high:.0f}] %"


def _number(value: float | None) -> str:
    return "" if value is None else f"{value:g}"
