"""Figures of the paper, one function each, every one returning a
:class:`~matplotlib.figure.Figure` (built on the Agg canvas: no display, no pyplot
state, never ``show()``).

Of one run (this module): trajectories with formation polygons and the reference
(Fig. 6), a time-window zoom of them (Fig. 7), e(t) of Eq. 29, pairwise distances with
the 2ρ and d_safe lines (Fig. 10), true vs estimated currents, and the animation. The
figures of many runs are in :mod:`rhc_toolbox.plots.studies`, the gain regions in
:mod:`rhc_toolbox.plots.gains`; :mod:`rhc_toolbox.plots` re-exports them all.

Colours come from :func:`rhc_toolbox.plots.style.vehicle_colors`: distinct for up to 20
vehicles (tab10, then tab20) and beyond; legends stay short for many vehicles.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.artist import Artist
from matplotlib.figure import Figure

from rhc_toolbox.plots.style import new_figure, vehicle_colors
from rhc_toolbox.world.reference import PolylineReference

if TYPE_CHECKING:
    from rhc_toolbox.sim.result import SimulationResult


INLINE_LEGEND = 8
"""Up to this many vehicles the trajectory legend sits inside the axes; beyond, outside."""

CLOSEST_PAIRS = 3
"""Pairs named in the distance figure when there are too many to name them all."""

_HIGHLIGHT = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:cyan")
"""Colours of the named closest pairs: none is red or orange, the colours of the lines."""


def plot_trajectories(
    result: SimulationResult,
    snapshot_every: float = 20.0,
    window: tuple[float, float] | None = None,
) -> Figure:
    """Paths of all vehicles, the reference, and formation snapshots every
    ``snapshot_every`` s (Fig. 6); with ``window = (t0, t1)`` only that part of the run
    (Fig. 7 shows 60–110 s).

    Parameters
    ----------
    result
        One closed-loop run.
    snapshot_every
        Seconds between formation polygons (vehicles joined in index order, the
        reference's position at that time as a grey square).
    window
        Optional time window ``(t0, t1)`` in s (Fig. 7).

    Returns
    -------
    Figure
        One axes; one colour per vehicle (distinct for any N), the legend inside for up
        to 8 vehicles and beside the axes, in two columns, beyond.
    """
    n = result.states.shape[1]
    colors = vehicle_colors(n)
    wide = n > INLINE_LEGEND
    fig = new_figure(9.0 if wide else 7.0, 6.5)
    ax = fig.add_subplot()
    ref = PolylineReference.from_config(result.scenario.reference)
    ax.plot(*ref.waypoints.T, color="0.6", lw=1.0, ls="--", label="reference")
    t0, t1 = window if window is not None else (result.time[0], result.time[-1])
    keep = np.flatnonzero((result.time >= t0 - 1e-9) & (result.time <= t1 + 1e-9))
    states = result.states[keep]
    times = result.time[keep]
    dt = result.scenario.controller.dt
    stride = max(1, round(snapshot_every / dt))
    for j in range(states.shape[1]):
        ax.plot(states[:, j, 0], states[:, j, 1], color=colors[j], lw=1.2, label=f"USV {j + 1}")
        ax.plot(states[0, j, 0], states[0, j, 1], "o", mfc="none", color=colors[j])
    for k in range(0, len(times), stride):
        pts = states[k, :, :2]
        ax.plot(*np.vstack([pts, pts[:1]]).T, color="0.2", lw=0.6, alpha=0.6)
        ax.scatter(pts[:, 0], pts[:, 1], c=colors, s=14, zorder=3)
        ref_pos, _ = ref.pose([times[k]])
        ax.plot(*ref_pos[0], "s", color="0.5", ms=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    span = "" if window is None else f", {t0:g}–{t1:g} s"
    ax.set_title(f"{result.scenario.name}: {result.solver}, seed {result.seed}{span}")
    if window is not None:
        pad = 2.0
        ax.set_xlim(states[..., 0].min() - pad, states[..., 0].max() + pad)
        ax.set_ylim(states[..., 1].min() - pad, states[..., 1].max() + pad)
    if wide:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, ncol=2)
    else:
        ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _mark_windows(ax: object, result: SimulationResult) -> None:
    for lo, _ in result.scenario.metrics.collision_windows:
        if lo > result.time[-1]:
            continue
        ax.axvline(lo, color="0.7", lw=0.8, ls=":")  # type: ignore[attr-defined]


def plot_errors(result: SimulationResult) -> Figure:
    """e(t) of Eq. 29 over the run, corners marked."""
    fig = new_figure(7.0, 3.5)
    ax = fig.add_subplot()
    ax.plot(result.time, result.errors, color="tab:blue", lw=1.2)
    _mark_windows(ax, result)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("e(t) (Eq. 29)")
    steady = result.summary()["steady_error"]
    ax.set_title(f"formation error, steady {steady:.3f}")
    ax.grid(alpha=0.3)
    return fig


def plot_distances(result: SimulationResult, closest: int = CLOSEST_PAIRS) -> Figure:
    """Pairwise distances with the collision line 2ρ and the safety lines (Fig. 10).

    Parameters
    ----------
    result
        One closed-loop run.
    closest
        With more than 6 pairs (more than 4 vehicles), every pair is drawn as a thin grey
        bundle under one legend entry, the minimum over pairs in black, and only the
        ``closest`` pairs (smallest minimum distance) in colour with their names.

    Returns
    -------
    Figure
        One axes; 2ρ (collision), d_safe (the scenario's) and 2(ρ + δt·u_max) (the
        paper's formula) as horizontal lines, corner windows dotted. The legend has at
        most 9 entries (6 pairs + 3 lines, or bundle, minimum, ``closest`` pairs and 3
        lines), whatever the number of vehicles.
    """
    fig = new_figure(7.0, 3.8)
    ax = fig.add_subplot()
    pairs = result.pairs
    d = result.distances
    if len(pairs) <= 6:
        colors = vehicle_colors(len(pairs))
        for col, (i, j) in enumerate(pairs):
            ax.plot(result.time, d[:, col], lw=1.0, color=colors[col], label=f"{i + 1}–{j + 1}")
    elif d.size:
        ax.plot(result.time, d, color="0.75", lw=0.5)
        ax.plot([], [], color="0.75", lw=0.5, label=f"all {len(pairs)} pairs")
        ax.plot(result.time, d.min(axis=1), color="k", lw=1.4, label="min over pairs")
        order = np.argsort(d.min(axis=0), kind="stable")[:closest]
        for c, col in enumerate(order):
            i, j = pairs[col]
            ax.plot(
                result.time,
                d[:, col],
                lw=1.0,
                color=_HIGHLIGHT[c % len(_HIGHLIGHT)],
                label=f"{i + 1}–{j + 1} (min {d[:, col].min():.2f} m)",
            )
    s = result.scenario
    ax.axhline(result.collision_threshold, color="red", lw=1.0, label="collision 2ρ")
    ax.axhline(s.controller.d_safe, color="orange", lw=1.0, ls="--", label="d_safe")
    ax.axhline(s.d_safe_formula, color="orange", lw=0.8, ls=":", label="2(ρ+δt·u_max)")
    _mark_windows(ax, result)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance (m)")
    ax.set_ylim(bottom=0)
    ax.legend(ncol=3, fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)
    return fig


def plot_currents(result: SimulationResult) -> Figure:
    """True vs estimated current per vehicle: V_x and V_y over time, RMSE in the titles.

    The estimate at step k is the one the controller used during [t_k, t_k+1); the true
    current is drawn at the same steps.
    """
    n = result.current_true.shape[1]
    K = result.current_estimate.shape[0]
    fig = new_figure(8.0, 1.9 * n + 0.6)
    axes = fig.subplots(n, 2, sharex=True, squeeze=False)
    colors = vehicle_colors(n)
    t = result.time[:K]
    rmse = result.current_rmse()
    for j in range(n):
        for c, label in enumerate(("V_x", "V_y")):
            ax = axes[j, c]
            ax.plot(t, result.current_true[:K, j, c], color="0.2", lw=1.2, label="true")
            ax.plot(
                t,
                result.current_estimate[:, j, c],
                color=colors[j],
                lw=1.0,
                label=result.estimator,
            )
            ax.set_ylabel(f"{label} (m/s)")
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_title(f"USV {j + 1}: current RMSE {rmse[j]:.3f} m/s", fontsize=9)
            if j == 0:
                ax.legend(fontsize=7, loc="lower right")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    return fig


FIGURE_FILES = ("trajectories.png", "errors.png", "distances.png", "currents.png")
"""The files :func:`save_figures` writes, in order."""


def save_figures(result: SimulationResult, directory: str | Path) -> list[Path]:
    """Write ``trajectories.png``, ``errors.png``, ``distances.png`` and ``currents.png``
    (:data:`FIGURE_FILES`); return their paths."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    makers: tuple[Callable[[SimulationResult], Figure], ...] = (
        plot_trajectories,
        plot_errors,
        plot_distances,
        plot_currents,
    )
    for name, make in zip(FIGURE_FILES, makers, strict=True):
        path = out / name
        make(result).savefig(path, dpi=120)
        paths.append(path)
    return paths


def animate(
    result: SimulationResult, path: str | Path, fps: int = 10, every: float = 1.0, dpi: int = 80
) -> Path:
    """Write a GIF of the vehicles moving, one frame every ``every`` seconds of the run
    (480 × 480 pixels at the default ``dpi``: about 1.5 MB for the paper's 160 s)."""
    fig = new_figure(6.0, 6.0)
    ax = fig.add_subplot()
    ref = PolylineReference.from_config(result.scenario.reference)
    ax.plot(*ref.waypoints.T, color="0.6", lw=1.0, ls="--")
    states = result.states
    pad = 3.0
    ax.set_xlim(states[..., 0].min() - pad, states[..., 0].max() + pad)
    ax.set_ylim(states[..., 1].min() - pad, states[..., 1].max() + pad)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    colors = vehicle_colors(states.shape[1])
    trails = [ax.plot([], [], color=c, lw=1.0)[0] for c in colors]
    dots = ax.scatter(states[0, :, 0], states[0, :, 1], c=colors, s=30)
    title = ax.set_title("")
    stride = max(1, round(every / result.scenario.controller.dt))
    frames = list(range(0, len(result.time), stride))

    def draw(k: int) -> list[Artist]:
        for j, line in enumerate(trails):
            line.set_data(states[: k + 1, j, 0], states[: k + 1, j, 1])
        dots.set_offsets(states[k, :, :2])
        title.set_text(f"t = {result.time[k]:.0f} s")
        return [*trails, dots, title]

    out = Path(path)
    FuncAnimation(fig, draw, frames=frames, blit=False).save(
        out, writer=PillowWriter(fps=fps), dpi=dpi
    )
    return out
