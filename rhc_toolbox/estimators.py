"""Ocean-current estimators behind one protocol (filterpy style: ``update``/``x``).

This module holds the protocol, the observation record and the ``truth`` estimator;
the paper's observer (Eq. 16) and a filterpy Kalman filter plug in here too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from rhc_toolbox import registry
from rhc_toolbox.options import TruthOptions

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Observation:
    """What an estimator may see after one plant step.

    Attributes
    ----------
    t
        Time at the end of the step (s).
    dt
        Step length δt (s).
    eta_prev, eta
        Measured poses before and after the step, shape (N, 3).
    inputs
        Applied inputs [u, ω] during the step, shape (N, 2).
    current_true
        The true current velocities after the step, shape (N, 2) (only ``truth``
        reads it).
    """

    t: float
    dt: float
    eta_prev: FloatArray
    eta: FloatArray
    inputs: FloatArray
    current_true: FloatArray


class Estimator(Protocol):
    """Per-vehicle current estimator; ``x`` is the estimate V̂_c, shape (N, 2)."""

    name: str
    x: FloatArray

    def update(self, observation: Observation) -> None:
        """Incorporate one observation."""
        ...


class TruthEstimator:
    """Returns the true current: the ideal-estimation baseline."""

    name = "truth"

    def __init__(self, current0: FloatArray, options: TruthOptions | None = None) -> None:
        self.options = options or TruthOptions()
        self.x = np.array(current0, dtype=float)

    def update(self, observation: Observation) -> None:
        """Copy the true current."""
        self.x = np.array(observation.current_true, dtype=float)


def make_estimator(name: str, current0: FloatArray, options: Any = None) -> Estimator:
    """Build registered estimator ``name`` with initial estimate ``current0`` (N × 2).

    ``truth`` starts from the true current; estimators that do not know it start from
    zero by their own design.
    """
    spec = registry.estimator(name)
    estimator: Estimator = spec.load()(current0, options if options is not None else spec.options())
    return estimator


def available_estimators() -> tuple[str, ...]:
    """Names of the registered estimators."""
    return registry.names(registry.ESTIMATORS)
