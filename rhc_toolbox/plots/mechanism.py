"""Figures of the ``mechanism`` study (:mod:`rhc_toolbox.experiments.mechanism`): repair
reach, the switch-window audit, the SMC diversity sweep and the penalty sweep. Each
takes the numbers already measured, so a figure shows exactly what the report's tables
say."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from rhc_toolbox.plots.style import distinct_colors, new_figure

Counts = tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]


def plot_repair_reach(by_series: Mapping[str, Counts], bins: Sequence[str]) -> Figure:
    """Share of Alg. 3's repairs that left no close step, against the particle's
    intrusion depth before the repair, one line per series (e.g. ``repair_margin``), and
    the attempted repairs per depth bin of the first series (bars, right axis).

    ``by_series`` maps a label to (attempted, applied) counts per depth bin; ``bins``
    labels the bins."""
    fig = new_figure(7.5, 4.5)
    ax = fig.add_subplot()
    x = np.arange(len(bins))
    twin = ax.twinx()
    first = next(iter(by_series.values()), None)
    if first is not None:
        twin.bar(x, first[0], color="0.85", width=0.6, label="attempted (first series)")
        twin.set_ylabel("repairs attempted (first series)")
    for (label, (attempted, applied)), color in zip(
        by_series.items(), distinct_colors(len(by_series)), strict=True
    ):
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = np.where(attempted > 0, 100.0 * applied / np.maximum(attempted, 1), np.nan)
        ax.plot(x, rate, "o-", color=color, label=label)
    ax.set_zorder(twin.get_zorder() + 1)
    ax.patch.set_visible(False)
    ax.set_xticks(x, bins, rotation=30, ha="right")
    ax.set_xlabel("intrusion depth before the repair, d_safe − distance (m)")
    ax.set_ylabel("repairs applied (no close step left), %")
    ax.set_ylim(-3, 103)
    ax.set_title("Repair reach: Alg. 3 succeeds for shallow intrusions only")
    ax.legend(loc="upper right")
    return fig


def plot_audit(by_method: Mapping[str, tuple[float, float, int]]) -> Figure:
    """The switch-window audit: per method the share of applied plans on d_safe and with
    a close step (bars) and N_co (annotated). ``by_method`` maps a method to (share on
    d_safe, share with a close step, N_co)."""
    fig = new_figure(8.0, 4.5)
    ax = fig.add_subplot()
    names = list(by_method)
    x = np.arange(len(names))
    on = [100 * by_method[n][0] for n in names]
    close = [100 * by_method[n][1] for n in names]
    colors = distinct_colors(2)
    ax.bar(x - 0.2, on, width=0.4, color=colors[0], label="plans on d_safe")
    ax.bar(x + 0.2, close, width=0.4, color=colors[1], label="plans with a close step")
    top = max([*on, *close, 1.0])
    ax.set_ylim(0, top * 1.1)
    ax.set_xticks(x, [f"{n}\nN_co {by_method[n][2]}" for n in names])
    ax.set_ylabel("share of the switch window's applied plans (%)")
    ax.set_title("Switch-window audit of the applied plans")
    ax.legend(loc="upper center")
    return fig


def plot_smc_diversity(by_setting: Mapping[str, tuple[Sequence[float], int]]) -> Figure:
    """The initial swarm at the switch against Alg. 2's setting: share of particles with
    a close step, spread of the terminal positions and of the first inputs, and N_co.
    ``by_setting`` maps a setting to ([close share, terminal spread, std u⁰, std ω⁰],
    N_co)."""
    fig = new_figure(9.0, 4.0)
    left, right = fig.subplots(1, 2)
    names = list(by_setting)
    x = np.arange(len(names))
    stats = np.array([by_setting[n][0] for n in names], dtype=float).reshape(len(names), 4)
    labels = ("particles with a close step (share)", "terminal spread (m)", "std u⁰", "std ω⁰")
    for j, (label, color) in enumerate(zip(labels, distinct_colors(4), strict=True)):
        left.plot(x, stats[:, j], "o-", color=color, label=label)
    left.set_xticks(x, names, rotation=20)
    left.set_title("Initial swarm at the switch (median)")
    left.legend(fontsize=8)
    right.bar(x, [by_setting[n][1] for n in names], color=distinct_colors(1)[0])
    right.set_xticks(x, names, rotation=20)
    right.set_ylabel("N_co")
    right.set_title("Collisions")
    return fig


def plot_penalty_sweep(by_method: Mapping[str, Mapping[float, int]]) -> Figure:
    """N_co against the collision penalty δt·P, one line per method. ``by_method`` maps
    a method to {δt·P: N_co}."""
    fig = new_figure(6.5, 4.0)
    ax = fig.add_subplot()
    for (name, points), color in zip(
        by_method.items(), distinct_colors(len(by_method)), strict=True
    ):
        keys = sorted(points)
        ax.plot(keys, [points[k] for k in keys], "o-", color=color, label=name)
    ax.set_xscale("log")
    ax.set_xlabel("collision penalty per close step, δt·P")
    ax.set_ylabel("N_co")
    ax.set_title("Collisions against the penalty's scale")
    ax.legend()
    return fig
