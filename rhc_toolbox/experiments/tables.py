"""Numbers for tables: the paper's Table 1 and cell formatting (the intervals are
:mod:`rhc_toolbox.experiments.stats`').

Shared by the study tables (:mod:`rhc_toolbox.experiments.study_report`) and the
paper report (:mod:`rhc_toolbox.experiments.paper_report`).
"""

from __future__ import annotations

import math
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
