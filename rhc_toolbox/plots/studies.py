"""Figures over many runs, from plain inputs: Fig. 8 (mean e(t) with its spread over
runs) and Fig. 9 (solve time against the horizon M, with components).

Both take plain mappings, so the same function draws a list of
:class:`~rhc_toolbox.sim.result.SimulationResult` (through :func:`error_series` and
:func:`solve_time_series`) and a study (:mod:`rhc_toolbox.experiments.study_report` builds the same
mappings from its stored runs and tables).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from rhc_toolbox.plots.style import CORNERS, distinct_colors, mark_times, new_figure

if TYPE_CHECKING:
    from rhc_toolbox.sim.result import SimulationResult

FloatArray = npt.NDArray[np.float64]
ErrorSeries = Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]]
"""label → (time (K+1,), e(t) of every run (runs × K+1), or one run's (K+1,))."""
TimingSeries = Mapping[str, Mapping[int, Mapping[str, float]]]
"""label → horizon M → {"total": median solve time (ms), component name: ms, ...}."""

COMPONENT_STYLES = ("--", "-.", ":", (0, (1, 3)), (0, (5, 1, 1, 1)))


def _solver_label(result: SimulationResult) -> str:
    return result.solver


def error_series(
    results: Iterable[SimulationResult],
    label: Callable[[SimulationResult], str] = _solver_label,
) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Group runs by ``label`` (the backend's name by default) for :func:`plot_error_bands`.

    Parameters
    ----------
    results
        Closed-loop runs; runs with one label must share their time grid.
    label
        The series a run belongs to.

    Returns
    -------
    dict
        label → (time (K+1,), e(t) of Eq. 29 stacked as (runs × K+1)), in first-seen order.

    Raises
    ------
    ValueError
        When two runs of one label have different time grids.
    """
    grouped: dict[str, tuple[FloatArray, list[FloatArray]]] = {}
    for result in results:
        key = label(result)
        time, runs = grouped.setdefault(key, (result.time, []))
        if time.shape != result.time.shape or not np.allclose(time, result.time):
            raise ValueError(f"runs of {key!r} have different time grids")
        runs.append(np.asarray(result.errors, dtype=float))
    return {key: (time, np.stack(runs)) for key, (time, runs) in grouped.items()}


def plot_error_bands(
    series: ErrorSeries,
    band: tuple[float, float] = (10.0, 90.0),
    *,
    log: bool = True,
    title: str = "Mean formation error over runs",
    corners: Iterable[float] = CORNERS,
) -> Figure:
    """Fig. 8: mean e(t) (Eq. 29) over runs per series, with a percentile band.

    Parameters
    ----------
    series
        label → (time (K+1,), errors (runs × K+1) or (K+1,)); see :func:`error_series`.
    band
        Lower and upper percentiles of the shaded spread over runs (10–90 %); a series
        of one run has no band.
    log
        Logarithmic e(t) axis (the paper's Fig. 8 spans two decades).
    title
        Axes title.
    corners
        Times marked with dotted lines (the square's corners).

    Returns
    -------
    Figure
        One line per series in a distinct colour, its band in the same colour; the
        legend names each series and its number of runs; corners inside the time range
        dotted.
    """
    fig = new_figure(8.0, 4.2)
    ax = fig.add_subplot()
    colors = distinct_colors(len(series))
    end = -np.inf
    for color, (name, (time, errors)) in zip(colors, series.items(), strict=True):
        t = np.asarray(time, dtype=float)
        e = np.atleast_2d(np.asarray(errors, dtype=float))
        if e.shape[1] != t.shape[0]:
            raise ValueError(f"{name!r}: errors have {e.shape[1]} samples, time has {t.shape[0]}")
        runs = e.shape[0]
        end = max(end, float(t[-1]))
        label = f"{name} ({runs} run{'s' if runs != 1 else ''})"
        ax.plot(t, e.mean(axis=0), lw=1.3, color=color, label=label)
        if runs > 1:
            low, high = np.percentile(e, band, axis=0)
            ax.fill_between(t, low, high, color=color, alpha=0.15, lw=0)
    mark_times(ax, [c for c in corners if c <= end])
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"e(t), Eq. 29 (mean, {band[0]:g}–{band[1]:g} % band)")
    if log:
        ax.set_yscale("log")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def solve_time_series(
    results: Iterable[SimulationResult],
) -> dict[str, dict[int, dict[str, float]]]:
    """Median per-vehicle solve time (ms) and components per backend and horizon M, for
    :func:`plot_solve_times`.

    Runs of one backend and horizon are pooled (the median over all their solves).
    """
    pooled: dict[str, dict[int, list[SimulationResult]]] = {}
    for result in results:
        pooled.setdefault(result.solver, {}).setdefault(
            result.scenario.controller.horizon, []
        ).append(result)
    out: dict[str, dict[int, dict[str, float]]] = {}
    for solver, by_m in pooled.items():
        for m, runs in sorted(by_m.items()):
            solves = np.concatenate([r.solve_times.ravel() for r in runs])
            point = {"total": 1e3 * float(np.median(solves))}
            names = sorted({name for r in runs for name in r.components})
            for name in names:
                values = [r.components[name].ravel() for r in runs if name in r.components]
                point[name] = float(np.median(np.concatenate(values)))
            out.setdefault(solver, {})[m] = point
    return out


def plot_solve_times(series: TimingSeries, *, title: str | None = None) -> Figure:
    """Fig. 9: per-vehicle solve time against the horizon M, components dashed.

    Parameters
    ----------
    series
        label (a backend) → M → {"total": median ms, component: median ms, ...}; see
        :func:`solve_time_series`.
    title
        Axes title (default: "Solve time per optimisation of one USV").

    Returns
    -------
    Figure
        Per label a solid line with markers (the total), and each component in the same
        colour with its own dash style.
    """
    fig = new_figure(7.0, 4.2)
    ax = fig.add_subplot()
    colors = distinct_colors(len(series))
    for color, (name, by_m) in zip(colors, series.items(), strict=True):
        m = sorted(by_m)
        total = [by_m[k]["total"] for k in m]
        ax.plot(m, total, marker="o", color=color, label=name)
        components = sorted({c for k in m for c in by_m[k] if c != "total"})
        for style, component in zip(COMPONENT_STYLES, components, strict=False):
            values = [by_m[k].get(component, np.nan) for k in m]
            ax.plot(m, values, ls=style, color=color, lw=0.9, label=f"{name}: {component}")
    ax.set_xlabel("prediction steps M")
    ax.set_ylabel("per-vehicle solve time, median (ms)")
    ax.set_title(title or "Solve time per optimisation of one USV")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return fig


def plot_scaling(
    vehicles: npt.ArrayLike, step_ms: npt.ArrayLike, *, title: str | None = None
) -> Figure:
    """Per-step wall time of the closed loop against the number of vehicles N.

    Parameters
    ----------
    vehicles
        N of every point.
    step_ms
        Median wall time per control step (ms) at each N: every vehicle's solve and the
        loop's own work.
    title
        Axes title.

    Returns
    -------
    Figure
        The measured points and, dashed, linear growth from the smallest N (time ∝ N):
        points below the dashed line grow slower than linearly.
    """
    n = np.asarray(vehicles, dtype=float)
    t = np.asarray(step_ms, dtype=float)
    order = np.argsort(n)
    n, t = n[order], t[order]
    fig = new_figure(5.5, 3.8)
    ax = fig.add_subplot()
    ax.plot(n, t, marker="o", label="measured (median over runs)")
    ax.plot(n, t[0] * n / n[0], ls="--", color="0.5", label=f"linear from N = {n[0]:g}")
    ax.set_xlabel("vehicles N")
    ax.set_ylabel("wall time per control step (ms)")
    ax.set_xticks(n)
    ax.set_title(title or "Closed-loop cost of a larger swarm")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig
