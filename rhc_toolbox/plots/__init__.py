"""One function per figure, each returning a :class:`~matplotlib.figure.Figure` built on
the Agg canvas; nothing here calls ``show()``. Imports :mod:`rhc_toolbox.sim` (results)
and below.

Of one run (:mod:`.runs`): trajectories (Fig. 6, 7), e(t), distances (Fig. 10),
currents, the animation. Of many runs (:mod:`.studies`): mean e(t) with its spread
(Fig. 8), solve times against M (Fig. 9), scaling. Of the mechanism study
(:mod:`.mechanism`): repair reach, the switch-window audit, SMC diversity, penalty.
Of a scenario's gains
(:mod:`.gains`): the admissible region of Eq. 21 and 25. Shared style in :mod:`.style`.
All are re-exported here: ``from rhc_toolbox.plots import plot_trajectories``.
"""

from __future__ import annotations

from rhc_toolbox.plots.gains import admissible_gains, plot_gain_regions
from rhc_toolbox.plots.mechanism import (
    plot_audit,
    plot_penalty_sweep,
    plot_repair_reach,
    plot_smc_diversity,
)
from rhc_toolbox.plots.runs import (
    animate,
    plot_currents,
    plot_distances,
    plot_errors,
    plot_trajectories,
    save_figures,
)
from rhc_toolbox.plots.studies import (
    error_series,
    plot_error_bands,
    plot_scaling,
    plot_solve_times,
    solve_time_series,
)
from rhc_toolbox.plots.style import png_bytes

__all__ = [
    "admissible_gains",
    "animate",
    "error_series",
    "plot_audit",
    "plot_currents",
    "plot_distances",
    "plot_error_bands",
    "plot_errors",
    "plot_gain_regions",
    "plot_penalty_sweep",
    "plot_repair_reach",
    "plot_scaling",
    "plot_smc_diversity",
    "plot_solve_times",
    "plot_trajectories",
    "png_bytes",
    "save_figures",
    "solve_time_series",
]
