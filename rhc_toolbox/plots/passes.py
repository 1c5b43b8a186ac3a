"""The figure of the ``passes`` study (:mod:`rhc_toolbox.experiments.passes`): each
exposure's share among colliding and other passes, and each intervention's share of
collisions avoided in the replays, all with their 95 % intervals. It takes the numbers
the report's tables print, so the figure shows exactly what they say."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from rhc_toolbox.plots.style import distinct_colors, new_figure

Share = tuple[int, int, float, float]
"""(k, n, low, high): a count of n with its interval's bounds (shares in [0, 1])."""


def _bars(ax: object, x: np.ndarray, shares: list[Share], width: float, **style: object) -> None:
    values = np.array([k / n if n else np.nan for k, n, _, _ in shares])
    low = np.array([s[2] for s in shares])
    high = np.array([s[3] for s in shares])
    errors = 100 * np.vstack([values - low, high - values])
    ax.bar(x, 100 * values, width, yerr=errors, capsize=3, **style)  # type: ignore[attr-defined]


def plot_passes(
    exposures: Mapping[str, tuple[Share, Share]], interventions: Mapping[str, Share]
) -> Figure:
    """Left: per exposure, the share of cases (colliding passes) and of controls that had
    it. Right: per intervention, the share of the replayed collisions it avoided, with
    the placebo's share as a band. ``exposures`` maps a label to (cases, controls);
    ``interventions`` maps a label to its share (the placebo's label contains
    "re-drawn")."""
    fig = new_figure(12.0, 4.8)
    left, right = fig.subplots(1, 2, gridspec_kw={"width_ratios": [3, 2]})
    names = list(exposures)
    x = np.arange(len(names))
    case_color, control_color = distinct_colors(2)
    _bars(
        left,
        x - 0.2,
        [exposures[n][0] for n in names],
        0.4,
        color=case_color,
        label="cases (collided)",
    )
    _bars(left, x + 0.2, [exposures[n][1] for n in names], 0.4, color=control_color,
          label="controls (passed)")  # fmt: skip
    left.set_xticks(x, [n.replace(" (", "\n(") for n in names], rotation=0, fontsize=7)
    left.set_ylabel("passes exposed, % (95 % CI)")
    left.set_ylim(0, 105)
    left.set_title("The pair's own exposures before the reference time")
    left.legend(loc="upper right", fontsize=8)
    labels = list(interventions)
    xi = np.arange(len(labels))
    placebo = next((interventions[name] for name in labels if "re-drawn" in name), None)
    if placebo is not None:
        right.axhspan(100 * placebo[2], 100 * placebo[3], color="0.9", label="placebo's 95 % CI")
    _bars(right, xi, [interventions[n] for n in labels], 0.6, color=distinct_colors(len(labels)))
    right.set_xticks(xi, [textwrap.fill(n, 11) for n in labels], fontsize=7)
    right.set_ylabel("replays avoided, % (mean per case, 95 % CI)")
    right.set_ylim(0, 105)
    right.set_title("One change from 10 s before each collision")
    if placebo is not None:
        right.legend(loc="upper left", fontsize=8)
    return fig


__all__ = ["Share", "plot_passes"]
