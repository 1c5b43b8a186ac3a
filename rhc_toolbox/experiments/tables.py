"""Numbers for tables: the paper's Table 1, bootstrap intervals, cell formatting.

Shared by the study tables (:mod:`rhc_toolbox.experiments.study_report`) and the
paper report (:mod:`rhc_toolbox.experiments.paper_report`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

PAPER_TABLE1 = {  # V_c: (RHPSO N_co, p_ca %, proposed N_co, p_ca %), N_total = 90
    0.2: (32, 64.0, 2, 97.8),
    0.3: (27, 70.0, 6, 93.3),
    0.4: (30, 67.7, 15, 83.3),
}
"""The paper's Table 1."""

BOOTSTRAP_SAMPLES = 2000


def bootstrap_interval(
    values: Sequence[float] | FloatArray,
    statistic: Callable[[FloatArray], float] = lambda x: float(np.mean(x)),
    level: float = 0.95,
    samples: int = BOOTSTRAP_SAMPLES,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic`` over ``values`` (resampled with
    replacement ``samples`` times; deterministic for a seed). NaNs for no values."""
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    index = rng.integers(0, data.size, size=(samples, data.size))
    stats = np.array([statistic(data[row]) for row in index])
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(stats, [tail, 100 - tail])
    return float(low), float(high)


def format_value(value: Any, digits: int = 3) -> str:
    """A table cell: floats with ``digits`` decimals ("–" for NaN), anything else as is."""
    if isinstance(value, float):
        return "–" if math.isnan(value) else f"{value:.{digits}f}"
    return str(value)


def interval(value: float, low: float, high: float, digits: int = 3) -> str:
    """``value [low, high]`` for a table cell."""
    return (
        f"{format_value(value, digits)} [{format_value(low, digits)}, {format_value(high, digits)}]"
    )
