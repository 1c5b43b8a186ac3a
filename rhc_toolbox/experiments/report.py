"""Aggregate ``summary.json`` files of many runs into a Table 1-style comparison.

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
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.sim.metrics import success_rate

FloatArray = npt.NDArray[np.float64]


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
    current_rmse: float | None
    mean_error: float
    min_distance: float
    collision_events: int
    median_solve_ms: float


def find_summaries(paths: Iterable[str | Path]) -> list[Path]:
    """``summary.json`` files given directly or found below the given folders."""
    found: list[Path] = []
    for path in map(Path, paths):
        if path.is_file():
            found.append(path)
        else:
            found.extend(sorted(path.rglob("summary.json")))
    return found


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
                current_rmse=_mean_current_rmse(runs),
                mean_error=float(np.mean([run["mean_error"] for run in runs])),
                min_distance=float(min(run["min_distance"] for run in runs)),
                collision_events=sum(len(run["collision_events"]) for run in runs),
                median_solve_ms=float(np.median([run["solve_time_ms"]["median"] for run in runs])),
            )
        )
    return rows


def corner_collisions(summaries: Sequence[dict[str, Any]]) -> tuple[FloatArray, int]:
    """Per run, its collision observations in the corner windows, and N_total, the
    number of observations (windows × runs) of these runs (DESIGN.md §3)."""
    windows = [run["collisions_per_window"] for run in summaries]
    per_run = np.array([sum(w) for w in windows], dtype=float)
    return per_run, sum(len(w) for w in windows)


def _mean_current_rmse(runs: Sequence[dict[str, Any]]) -> float | None:
    """Mean over runs of each run's mean current RMSE; ``None`` when a run lacks it."""
    values = [run.get("current_rmse", {}).get("mean") for run in runs]
    if any(v is None for v in values):
        return None
    return float(np.mean(values))


def load_summaries(paths: Iterable[str | Path]) -> list[dict[str, Any]]:
    """Read every ``summary.json`` below ``paths``."""
    return [json.loads(p.read_text(encoding="utf-8")) for p in find_summaries(paths)]


def markdown_table(rows: Sequence[SolverRow]) -> str:
    """The aggregate as a Markdown table."""
    head = (
        "| solver | estimator | V_c (m/s) | σ_pos (m) | M | cell | differs in | runs "
        "| N_co / N_total | p_ca (%) | steady_error (mean) | current RMSE (m/s) | mean_error "
        "| min distance (m) | collision events | median solve (ms) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [
        f"| {r.solver} | {r.estimator} | {_number(r.current_speed)} | {_number(r.position_std)} "
        f"| {_number(r.horizon)} | {r.cell[:8]} | {r.differs} | {r.runs} | {r.n_co} / {r.n_total} "
        f"| {r.p_ca:.1f} | {r.steady_error:.3f} | "
        f"{'' if r.current_rmse is None else f'{r.current_rmse:.4f}'} | {r.mean_error:.3f} | "
        f"{r.min_distance:.2f} | "
        f"{r.collision_events} | {r.median_solve_ms:.1f} |"
        for r in rows
    ]
    return "\n".join([head, *lines])


def _number(value: float | None) -> str:
    return "" if value is None else f"{value:g}"
