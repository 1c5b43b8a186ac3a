"""The hull's speed–turn-rate envelope (:func:`rhc_toolbox.world.hull_control.turn_rate_envelope`):
the yaw rate the Otter settles at for a held command, against the commanded speed, with
the bounds the controllers plan with."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from rhc_toolbox.plots.style import distinct_colors, new_figure
from rhc_toolbox.world.hull_control import SteadyTurn


def plot_turn_envelope(
    turns: Sequence[SteadyTurn], bounds: Mapping[str, float], speeds: Mapping[str, float]
) -> Figure:
    """The settled yaw rate r (rad/s) against the commanded speed u_c (m/s) of ``turns``
    (one :class:`SteadyTurn` each, the same ω_c), with the planning bounds ``bounds``
    (label → ω_max, horizontal lines) and the speed limits ``speeds`` (legend label →
    u_max, vertical lines)."""
    fig = new_figure(7.0, 4.2)
    ax = fig.subplots()
    u = np.array([t.u_command for t in turns])
    r = np.array([abs(t.r) for t in turns])
    omega = abs(turns[0].omega_command) if turns else float("nan")
    ax.plot(u, r, "o-", color="black", label=f"settled |r| for ω_c = {omega:.3g} rad/s")
    colors = distinct_colors(len(bounds) + len(speeds))
    for (label, value), color in zip(bounds.items(), colors, strict=False):
        ax.axhline(value, color=color, linestyle="--", label=f"{label}: ω_max = {value:.3g}")
    for (label, value), color in zip(speeds.items(), colors[len(bounds) :], strict=False):
        ax.axvline(value, color=color, linestyle=":", label=label)
    ax.set_xlabel("commanded surge speed u_c (m/s)")
    ax.set_ylabel("yaw rate (rad/s)")
    top = max([*r, *(v for v in bounds.values() if v < 1.0), 0.1])
    ax.set_ylim(0, 1.25 * top)
    ax.set_title("What the hull turns at: the surge-first allocation's envelope")
    ax.legend(fontsize=8, loc="upper right")
    return fig


__all__ = ["plot_turn_envelope"]
