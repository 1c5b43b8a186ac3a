"""Figures of a run: trajectories with formation snapshots, e(t), pairwise distances,
true vs estimated currents.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas, so nothing
here needs a display or touches pyplot's global state.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rhc_toolbox.reference import PolylineReference

if TYPE_CHECKING:
    from rhc_toolbox.result import SimulationResult

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _figure(width: float = 7.0, height: float = 5.0) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _color(j: int) -> str:
    return _COLORS[j % len(_COLORS)]


def plot_trajectories(result: SimulationResult, snapshot_every: float = 20.0) -> Figure:
    """Paths of all vehicles, the reference, and formation snapshots every ``snapshot_every`` s."""
    fig = _figure(7.0, 6.5)
    ax = fig.add_subplot()
    ref = PolylineReference.from_config(result.scenario.reference)
    ax.plot(*ref.waypoints.T, color="0.6", lw=1.0, ls="--", label="reference")
    states = result.states
    dt = result.scenario.controller.dt
    stride = max(1, round(snapshot_every / dt))
    for j in range(states.shape[1]):
        ax.plot(states[:, j, 0], states[:, j, 1], color=_color(j), lw=1.2, label=f"USV {j + 1}")
        ax.plot(states[0, j, 0], states[0, j, 1], "o", mfc="none", color=_color(j))
    for k in range(0, len(result.time), stride):
        pts = states[k, :, :2]
        ax.plot(*np.vstack([pts, pts[:1]]).T, color="0.2", lw=0.6, alpha=0.6)
        ax.scatter(pts[:, 0], pts[:, 1], c=[_color(j) for j in range(len(pts))], s=14, zorder=3)
        ref_pos, _ = ref.pose([result.time[k]])
        ax.plot(*ref_pos[0], "s", color="0.5", ms=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{result.scenario.name}: {result.solver}, seed {result.seed}")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _mark_windows(ax: object, result: SimulationResult) -> None:
    for lo, _ in result.scenario.metrics.collision_windows:
        ax.axvline(lo, color="0.7", lw=0.8, ls=":")  # type: ignore[attr-defined]


def plot_errors(result: SimulationResult) -> Figure:
    """e(t) of Eq. 29 over the run, corners marked."""
    fig = _figure(7.0, 3.5)
    ax = fig.add_subplot()
    ax.plot(result.time, result.errors, color="tab:blue", lw=1.2)
    _mark_windows(ax, result)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("e(t) (Eq. 29)")
    steady = result.summary()["steady_error"]
    ax.set_title(f"formation error, steady {steady:.3f}")
    ax.grid(alpha=0.3)
    return fig


def plot_distances(result: SimulationResult) -> Figure:
    """Pairwise distances with the collision line 2ρ and the safety lines."""
    fig = _figure(7.0, 3.8)
    ax = fig.add_subplot()
    for col, (i, j) in enumerate(result.pairs):
        ax.plot(result.time, result.distances[:, col], lw=1.0, label=f"{i + 1}–{j + 1}")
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
    fig = _figure(8.0, 1.9 * n + 0.6)
    axes = fig.subplots(n, 2, sharex=True, squeeze=False)
    t = result.time[:K]
    rmse = result.current_rmse()
    for j in range(n):
        for c, label in enumerate(("V_x", "V_y")):
            ax = axes[j, c]
            ax.plot(t, result.current_true[:K, j, c], color="0.2", lw=1.2, label="true")
            ax.plot(
                t,
                result.current_estimate[:, j, c],
                color=_color(j),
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


def save_figures(result: SimulationResult, directory: str | Path) -> list[Path]:
    """Write ``trajectories.png``, ``errors.png``, ``distances.png`` and ``currents.png``;
    return their paths."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in (
        ("trajectories", plot_trajectories),
        ("errors", plot_errors),
        ("distances", plot_distances),
        ("currents", plot_currents),
    ):
        path = out / f"{name}.png"
        make(result).savefig(path, dpi=120)
        paths.append(path)
    return paths


def animate(result: SimulationResult, path: str | Path, fps: int = 10, every: float = 1.0) -> Path:
    """Write a GIF of the vehicles moving, one frame every ``every`` seconds of the run."""
    fig = _figure(6.0, 6.0)
    ax = fig.add_subplot()
    ref = PolylineReference.from_config(result.scenario.reference)
    ax.plot(*ref.waypoints.T, color="0.6", lw=1.0, ls="--")
    states = result.states
    pad = 3.0
    ax.set_xlim(states[..., 0].min() - pad, states[..., 0].max() + pad)
    ax.set_ylim(states[..., 1].min() - pad, states[..., 1].max() + pad)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    n = states.shape[1]
    trails = [ax.plot([], [], color=_color(j), lw=1.0)[0] for j in range(n)]
    dots = ax.scatter(states[0, :, 0], states[0, :, 1], c=[_color(j) for j in range(n)], s=30)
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
    FuncAnimation(fig, draw, frames=frames, blit=False).save(out, writer=PillowWriter(fps=fps))
    return out
