"""Tables, figures and the report of a study (``table.csv``, ``table.md``, PNGs,
``report.md``).

Per cell: the runs done out of those expected (a cell with missing or failed runs is
marked incomplete), N_co and N_total = windows × runs, p_ca = (1 − N_co/N_total)·100 %
with a bootstrap 95 % interval over runs (BCa, :mod:`rhc_toolbox.experiments.stats`),
the mean steady error with its interval, the mean error, the smallest distance, the
collision events and, with an estimator other than truth, the current RMSE. Timings
(which differ between executions) go to ``timing.csv`` only, so ``table.csv`` is
identical whichever way the runs were executed. Every table has a ``mode`` column
(``quick`` or ``full``); in ``--quick`` mode the Markdown tables' titles, a line under
them (:func:`quick_note`) and the figures' titles say so too.

Reports by kind: ``table`` (Table 1, ablations, estimators), ``timeseries`` (Fig. 8:
mean e(t) with a 10–90 % band over runs), ``timing`` (Fig. 9: per-vehicle solve time
and components vs M), ``scaling`` (wall time per control step vs N with linear growth
for comparison, ``scaling.md``), ``backends`` (per backend: collisions, steady error,
solve times, fallbacks and the wobble of the applied inputs, ``backends.md``),
``paper`` (the included studies, Figs. 6, 7 and 10 from the best runs, and
``report.md`` beside the paper's published numbers).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from rhc_toolbox.experiments.report import corner_collisions
from rhc_toolbox.experiments.runs import CellRuns, StudyResult
from rhc_toolbox.experiments.stats import mean_interval
from rhc_toolbox.experiments.studyfile import StudySpec
from rhc_toolbox.experiments.tables import format_value, interval
from rhc_toolbox.files import atomic_write, atomic_write_csv
from rhc_toolbox.plots.studies import plot_error_bands, plot_scaling, plot_solve_times
from rhc_toolbox.plots.style import mark_titles, save_png
from rhc_toolbox.sim.metrics import success_rate

FloatArray = npt.NDArray[np.float64]

QUICK = " (quick)"
"""What the titles of a ``--quick`` study's tables and figures end with."""


def quick_note(study: StudySpec) -> str:
    """The line under the title of a ``--quick`` study's tables: what quick mode ran."""
    runs = study.run_count(True)
    settings = ", ".join(f"{k} = {v}" for k, v in study.quick_set.items())
    return (
        f"**Quick mode** (`--quick`): {runs} run{'' if runs == 1 else 's'} per cell"
        + (f", {settings}" if settings else "")
        + ". A smoke test of the study, not its results."
    )


def _heading(study: StudySpec, quick: bool) -> str:
    """A Markdown table's title (and, in quick mode, the note under it)."""
    return f"# {study.name}{QUICK}\n\n{quick_note(study)}" if quick else f"# {study.name}"


NO_INTERVAL = (math.nan, math.nan)


def run_interval(values: Sequence[float] | FloatArray) -> tuple[float, float]:
    """The bootstrap 95 % interval of the mean over runs
    (:func:`~rhc_toolbox.experiments.stats.mean_interval`); NaNs for fewer than two."""
    return mean_interval(values) if len(values) >= 2 else NO_INTERVAL


def cell_row(cell_runs: CellRuns) -> dict[str, Any]:
    """One table row: the cell's axes, completeness and statistics (no timings)."""
    summaries = cell_runs.summaries
    row: dict[str, Any] = dict(cell_runs.cell.label)
    row["cell"] = cell_runs.cell.key
    row["runs"] = len(summaries)
    row["expected"] = cell_runs.expected
    row["status"] = (
        "complete"
        if cell_runs.complete
        else f"incomplete ({len(summaries)}/{cell_runs.expected}"
        + (f", {len(cell_runs.failures)} failed)" if cell_runs.failures else ")")
    )
    per_run, n_total = corner_collisions(summaries)
    n_windows = n_total // len(summaries) if summaries else 0
    n_co = int(per_run.sum())
    row["N_co"], row["N_total"] = n_co, n_total
    row["p_ca"] = success_rate(n_co, n_total) if n_total else math.nan
    low, high = run_interval(per_run)  # p_ca = 100 (1 − mean per run / windows)
    row["p_ca_low"], row["p_ca_high"] = (
        (100 * (1 - high / n_windows), 100 * (1 - low / n_windows)) if n_windows else NO_INTERVAL
    )
    steady = [s["steady_error"] for s in summaries]
    row["steady_error"] = float(np.mean(steady)) if steady else math.nan
    row["steady_low"], row["steady_high"] = run_interval(steady)
    row["mean_error"] = float(np.mean([s["mean_error"] for s in summaries])) if steady else math.nan
    distances = [s["min_distance"] for s in summaries if s["min_distance"] is not None]
    row["min_distance"] = min(distances) if distances else math.nan
    row["collision_events"] = sum(len(s["collision_events"]) for s in summaries)
    rmse = [s["current_rmse"]["mean"] for s in summaries if isinstance(s.get("current_rmse"), dict)]
    row["current_rmse"] = float(np.mean(rmse)) if rmse else math.nan
    row["fallbacks"] = sum(int(s.get("fallbacks", 0)) for s in summaries)
    held = [s["held_current_error"]["displacement"] for s in summaries if "held_current_error" in s]
    row["held_displacement"] = float(np.mean(held)) if held else math.nan
    ages = [s["plan_age"]["mean"] for s in summaries if "plan_age" in s]
    row["plan_age_mean"] = float(np.mean(ages)) if ages else math.nan
    for key in ("u", "omega"):  # runs stored before input_variation existed have none
        values = [s["input_variation"][key] for s in summaries if "input_variation" in s]
        row[f"input_variation_{key}"] = float(np.mean(values)) if values else math.nan
    return row


def timing_row(cell_runs: CellRuns) -> dict[str, Any]:
    """Median per-vehicle solve time and components of a cell (ms, median over runs)."""
    row: dict[str, Any] = dict(cell_runs.cell.label)
    row["cell"] = cell_runs.cell.key
    row["horizon"] = cell_runs.cell.scenario.controller.horizon
    row["solver"] = cell_runs.cell.scenario.solver.name
    row["vehicles"] = cell_runs.cell.scenario.vehicles.count
    s = cell_runs.summaries
    steps = cell_runs.cell.scenario.steps
    row["step_wall_ms"] = (
        float(np.median([1e3 * r.get("loop_time_s", r["wall_time_s"]) / steps for r in s]))
        if s
        else math.nan
    )
    for key in ("median", "p95"):
        row[f"solve_{key}_ms"] = (
            float(np.median([r["solve_time_ms"][key] for r in s])) if s else math.nan
        )
    names = sorted({k for r in s for k in r.get("solve_components_ms", {})})
    for name in names:
        row[f"component_{name}_ms"] = float(
            np.median([r["solve_components_ms"].get(name, 0.0) for r in s])
        )
    return row


def _csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    atomic_write_csv(path, rows, list(dict.fromkeys(k for r in rows for k in r)))


def markdown(rows: Sequence[dict[str, Any]], axes: Sequence[str]) -> str:
    """The cell table in Markdown, one row per cell, with intervals."""
    head = [*axes, "runs", "N_co / N_total", "p_ca (%) [95 % CI]", "steady_error [95 % CI]"]
    head += ["mean_error", "min distance (m)", "events", "current RMSE", "status"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [format_value(r.get(a, "")) for a in axes]
        cells += [
            f"{r['runs']}",
            f"{r['N_co']} / {r['N_total']}",
            interval(r["p_ca"], r["p_ca_low"], r["p_ca_high"], 1),
            interval(r["steady_error"], r["steady_low"], r["steady_high"]),
            format_value(r["mean_error"]),
            format_value(r["min_distance"], 2),
            str(r["collision_events"]),
            format_value(r["current_rmse"], 4),
            r["status"],
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def error_band_figure(
    result: StudyResult, cells: Sequence[CellRuns], title: str | None = None
) -> Figure:
    """Fig. 8: mean e(t) over each cell's runs with a 10–90 % band
    (:func:`rhc_toolbox.plots.studies.plot_error_bands` on the stored traces)."""
    series: dict[str, tuple[npt.ArrayLike, npt.ArrayLike]] = {}
    for cell_runs in cells:
        if not cell_runs.indices:
            continue
        traces = [result.store.traces(cell_runs.cell.key, i) for i in cell_runs.indices]
        series[cell_runs.cell.title] = (traces[0]["time"], np.stack([t["errors"] for t in traces]))
    name = title or result.spec.name
    quick = QUICK if result.quick else ""
    return plot_error_bands(series, title=f"{name}: mean formation error over runs{quick}")


def timing_series(rows: Sequence[dict[str, Any]]) -> dict[str, dict[int, dict[str, float]]]:
    """The timing rows of a study as :func:`~rhc_toolbox.plots.studies.plot_solve_times`
    takes them: solver → M → {"total": median ms, component: median ms}."""
    out: dict[str, dict[int, dict[str, float]]] = {}
    for r in rows:
        point = {"total": r["solve_median_ms"]}
        point.update(
            {k[len("component_") : -3]: v for k, v in r.items() if k.startswith("component_")}
        )
        out.setdefault(r["solver"], {})[r["horizon"]] = point
    return out


def timing_figure(rows: Sequence[dict[str, Any]], title: str | None = None) -> Figure:
    """Fig. 9: per-vehicle solve time vs horizon per backend, components dashed
    (:func:`rhc_toolbox.plots.studies.plot_solve_times` on the timing rows; ``title``
    as it takes it)."""
    return plot_solve_times(timing_series(rows), title=title)


def axes_of(study: StudySpec) -> list[str]:
    """The axis paths of a study, in order."""
    return [p for axis in study.axes for p in axis.paths]


def write_study_outputs(result: StudyResult, study: StudySpec, folder: Path) -> dict[str, Any]:
    """``table.csv``, ``table.md``, ``timing.csv`` and the study's figure into ``folder``
    (each marked quick for a ``--quick`` study)."""
    folder.mkdir(parents=True, exist_ok=True)
    stored = {c.cell.key: c for c in result.cells}
    # a cell shared with another study keeps this study's own label (its axes)
    cells = [
        dataclasses.replace(stored[own.key], cell=own)
        for own in study.cells(result.quick)
        if own.key in stored
    ]
    mode = {"mode": "quick" if result.quick else "full"}
    rows = [{**cell_row(c), **mode} for c in cells]
    timing = [{**timing_row(c), **mode} for c in cells]
    _csv(rows, folder / "table.csv")
    _csv(timing, folder / "timing.csv")
    heading = _heading(study, result.quick)
    text = f"{heading}\n\n{markdown(rows, axes_of(study))}\n"
    atomic_write(folder / "table.md", lambda f: f.write(text.encode()))
    out: dict[str, Any] = {"rows": rows, "timing": timing, "cells": cells, "figure": None}
    if study.report == "timeseries":
        out["figure"] = folder / f"{study.name}.png"
        save_png(error_band_figure(result, cells, study.name), out["figure"], dpi=120)
    elif study.report == "timing":
        out["figure"] = folder / f"{study.name}.png"
        fig = timing_figure(timing)
        save_png(mark_titles(fig, QUICK) if result.quick else fig, out["figure"], dpi=120)
    elif study.report == "backends":
        out["figure"] = folder / f"{study.name}.png"
        table = backends_markdown(rows, timing)
        atomic_write(folder / "backends.md", lambda f: f.write(f"{heading}\n\n{table}\n".encode()))
        name = f"{study.name}: every backend{QUICK if result.quick else ''}"
        save_png(backends_figure(rows, timing, name), out["figure"], dpi=120)
    elif study.report == "cells":
        out["figure"] = folder / f"{study.name}.png"
        name = f"{study.name}{QUICK if result.quick else ''}"
        save_png(cells_figure(rows, axes_of(study), name), out["figure"], dpi=120)
    elif study.report == "scaling":
        out["figure"] = folder / f"{study.name}.png"
        scaling = scaling_markdown(rows, timing)
        atomic_write(folder / "scaling.md", lambda f: f.write(f"{heading}\n\n{scaling}\n".encode()))
        n = [t["vehicles"] for t in timing]
        name = f"{study.name}: smc-pso{QUICK if result.quick else ''}"
        fig = plot_scaling(n, [t["step_wall_ms"] for t in timing], title=name)
        save_png(fig, out["figure"], dpi=120)
    return out


def backends_markdown(rows: Sequence[dict[str, Any]], timing: Sequence[dict[str, Any]]) -> str:
    """The backends table (issue 23): per backend its collisions, steady error, solve
    times, fallbacks and the wobble of its applied inputs."""
    head = ["solver", "runs", "N_co / N_total", "events", "steady_error [95 % CI]"]
    head += ["solve median (ms)", "solve p95 (ms)", "fallbacks", "Σ|Δu| (m/s)", "Σ|Δω| (rad/s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    times = {t["cell"]: t for t in timing}
    for r in rows:
        t = times[r["cell"]]
        cells = [
            str(t["solver"]),
            f"{r['runs']}",
            f"{r['N_co']} / {r['N_total']}",
            str(r["collision_events"]),
            interval(r["steady_error"], r["steady_low"], r["steady_high"]),
            format_value(t["solve_median_ms"], 2),
            format_value(t["solve_p95_ms"], 2),
            str(r["fallbacks"]),
            format_value(r["input_variation_u"], 1),
            format_value(r["input_variation_omega"], 1),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def backends_figure(
    rows: Sequence[dict[str, Any]], timing: Sequence[dict[str, Any]], title: str
) -> Figure:
    """Per backend: collision events over the runs beside the median solve time (p95 as
    a whisker, log scale)."""
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax_events, ax_time = fig.subplots(1, 2)
    times = {t["cell"]: t for t in timing}
    names = [str(times[r["cell"]]["solver"]) for r in rows]
    x = np.arange(len(rows))
    ax_events.bar(x, [r["collision_events"] for r in rows], color="tab:red")
    ax_events.set_ylabel("collision events (all runs)")
    median = np.array([times[r["cell"]]["solve_median_ms"] for r in rows])
    p95 = np.array([times[r["cell"]]["solve_p95_ms"] for r in rows])
    ax_time.errorbar(x, median, yerr=[np.zeros_like(median), p95 - median], fmt="o", capsize=3)
    ax_time.set_yscale("log")
    ax_time.set_ylabel("per-vehicle solve time (ms): median, p95")
    for ax in (ax_events, ax_time):
        ax.set_xticks(x, names, rotation=45, ha="right")
    fig.suptitle(title)
    return fig


def cells_figure(rows: Sequence[dict[str, Any]], axes: Sequence[str], title: str) -> Figure:
    """Per cell (labelled by its axes' values): the steady error with its bootstrap
    interval, and the corner-window collisions N_co beside the collision events over
    all runs (the ``cells`` report of a table study)."""
    fig = Figure(figsize=(max(6.0, 0.55 * len(rows) + 3.0), 6.5), layout="constrained")
    ax_error, ax_events = fig.subplots(2, 1, sharex=True)
    names = [", ".join(str(r.get(a, "")) for a in axes) for r in rows]
    x = np.arange(len(rows))
    steady = np.array([r["steady_error"] for r in rows], dtype=float)
    low = np.array([r["steady_low"] for r in rows], dtype=float)
    high = np.array([r["steady_high"] for r in rows], dtype=float)
    yerr = np.nan_to_num(np.vstack([steady - low, high - steady]), nan=0.0)
    ax_error.errorbar(x, steady, yerr=yerr, fmt="o", capsize=3)
    ax_error.set_ylabel("steady error (95 % interval)")
    width = 0.4
    ax_events.bar(x - width / 2, [r["N_co"] for r in rows], width, label="N_co (corners)")
    ax_events.bar(
        x + width / 2, [r["collision_events"] for r in rows], width, label="collision events"
    )
    ax_events.set_ylabel("count over all runs")
    ax_events.legend(loc="upper left")
    ax_events.set_xticks(x, names, rotation=45, ha="right")
    fig.suptitle(title)
    return fig


def scaling_markdown(rows: Sequence[dict[str, Any]], timing: Sequence[dict[str, Any]]) -> str:
    """The scaling table: per N the median wall time per control step, its growth
    against linear growth from the smallest N, the median solve time, the collision
    events and the steady error with its interval."""
    head = ["N", "runs", "step wall time (ms)", "× smallest N", "× linear", "solve median (ms)"]
    head += ["collision events", "min distance (m)", "steady_error [95 % CI]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    pairs = sorted(zip(timing, rows, strict=True), key=lambda p: p[0]["vehicles"])
    if not pairs:
        return "\n".join(lines)
    n0, t0 = pairs[0][0]["vehicles"], pairs[0][0]["step_wall_ms"]
    for t, r in pairs:
        growth = t["step_wall_ms"] / t0
        cells = [
            str(t["vehicles"]),
            str(r["runs"]),
            format_value(t["step_wall_ms"], 1),
            format_value(growth, 2),
            format_value(growth / (t["vehicles"] / n0), 2),
            format_value(t["solve_median_ms"], 2),
            str(r["collision_events"]),
            format_value(r["min_distance"], 2),
            interval(r["steady_error"], r["steady_low"], r["steady_high"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
