"""Aggregate ``summary.json`` files of many runs into a Table 1-style comparison.

Per solver: number of runs, N_co (corner-window collision observations, DESIGN.md §3),
N_total = windows × runs, p_ca = (1 − N_co/N_total)·100 %, mean steady and mean
errors, the smallest pairwise distance seen and the median per-vehicle solve time.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rhc_toolbox.metrics import success_rate


@dataclass(frozen=True)
class SolverRow:
    """One solver's aggregate over its runs."""

    solver: str
    runs: int
    seeds: tuple[int, ...]
    n_co: int
    n_total: int
    p_ca: float
    steady_error: float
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


def aggregate(summaries: Sequence[dict[str, Any]]) -> list[SolverRow]:
    """Group run summaries by solver and aggregate them (solvers in first-seen order)."""
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for summary in summaries:
        groups[summary["solver"]].append(summary)
    rows = []
    for solver, runs in groups.items():
        windows = [w for run in runs for w in run["collisions_per_window"]]
        n_co, n_total = int(sum(windows)), len(windows)
        rows.append(
            SolverRow(
                solver=solver,
                runs=len(runs),
                seeds=tuple(sorted(run["seed"] for run in runs)),
                n_co=n_co,
                n_total=n_total,
                p_ca=success_rate(n_co, n_total) if n_total else float("nan"),
                steady_error=float(np.mean([run["steady_error"] for run in runs])),
                mean_error=float(np.mean([run["mean_error"] for run in runs])),
                min_distance=float(min(run["min_distance"] for run in runs)),
                collision_events=sum(len(run["collision_events"]) for run in runs),
                median_solve_ms=float(np.median([run["solve_time_ms"]["median"] for run in runs])),
            )
        )
    return rows


def load_summaries(paths: Iterable[str | Path]) -> list[dict[str, Any]]:
    """Read every ``summary.json`` below ``paths``."""
    return [json.loads(p.read_text(encoding="utf-8")) for p in find_summaries(paths)]


def markdown_table(rows: Sequence[SolverRow]) -> str:
    """The aggregate as a Markdown table."""
    head = (
        "| solver | runs | N_co / N_total | p_ca (%) | steady_error (mean) | mean_error | "
        "min distance (m) | collision events | median solve (ms) |\n"
        "|---|---|---|---|---|---|---|---|---|"
    )
    lines = [
        f"| {r.solver} | {r.runs} | {r.n_co} / {r.n_total} | {r.p_ca:.1f} | "
        f"{r.steady_error:.3f} | {r.mean_error:.3f} | {r.min_distance:.2f} | "
        f"{r.collision_events} | {r.median_solve_ms:.1f} |"
        for r in rows
    ]
    return "\n".join([head, *lines])
