"""What each vehicle knows: its measured pose, the pose its controller uses, and its
current estimator (DESIGN.md §5: estimators see only what a vehicle could measure).

One estimator per vehicle supplies V̂_c to its controller: ``predict`` with the step's
known input, then ``update`` with the new measured pose. Only the ``truth`` oracle is
handed the true current, through its own channel
(:meth:`~rhc_toolbox.estimation.estimators.TruthEstimator.reveal`). A missing
(non-finite) measurement makes that estimator's step predict-only, and the controller
uses the pose dead-reckoned from its last one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.estimation.estimators import (
    Estimator,
    EstimatorSetup,
    StepInput,
    TruthEstimator,
    make_estimator,
)
from rhc_toolbox.sim.quantities import QuantityValues

FloatArray = npt.NDArray[np.float64]
EstimatorFactory = Callable[[EstimatorSetup], Estimator]


def covariance_trace(estimator: Estimator) -> float:
    """Trace of the current block of ``estimator.P`` (its last 2 × 2), NaN without one."""
    P = getattr(estimator, "P", None)
    if P is None:
        return float("nan")
    block = np.asarray(P, dtype=float)[-2:, -2:]
    return float(np.trace(block))


class Sensing:
    """The fleet's on-board sensing and estimation, built once per scenario.

    Parameters
    ----------
    scenario
        Its ``[estimator]`` table (name and options), ``[current]`` and
        ``[measurement]`` tables are what an estimator is set up with.
    factory
        A callable ``setup -> Estimator`` building one vehicle's custom estimator, or
        ``None`` for the scenario's registered one.

    Attributes
    ----------
    estimators
        One per vehicle, built fresh at every :meth:`reset` (empty before the first).
    pose
        The poses the controllers use, (N, 3): the measurements, dead-reckoned where
        one is missing.
    measured
        The last measurements, (N, 3) (non-finite rows where one was missing).
    """

    def __init__(self, scenario: Scenario, factory: EstimatorFactory | None = None) -> None:
        self.scenario = scenario
        self.factory = factory
        self.dt = scenario.controller.dt
        # with a forecast the estimators estimate its error, whose prior mean is zero
        band = scenario.current.band
        if scenario.forecast.enabled:
            band = dataclasses.replace(band, speed=0.0)
        self.setups = [
            EstimatorSetup(j, self.dt, band, scenario.measurement)
            for j in range(scenario.vehicles.count)
        ]
        self.estimators: list[Estimator] = []
        self.pose = np.zeros((len(self.setups), 3))
        self.measured = self.pose.copy()

    @property
    def name(self) -> str:
        """The estimators' name: the registered one, or a custom estimator's own (known
        once it is built)."""
        if self.factory is None:
            return self.scenario.estimator.name
        if not self.estimators:
            raise RuntimeError("a custom estimator's name is known after reset()")
        return self.estimators[0].name

    def _build(self) -> list[Estimator]:
        if self.factory is not None:
            return [self.factory(setup) for setup in self.setups]
        s = self.scenario.estimator
        return [make_estimator(s.name, setup, s.options) for setup in self.setups]

    def reset(
        self,
        measured: FloatArray,
        current_true: FloatArray,
        forecast_now: FloatArray | None = None,
    ) -> None:
        """Fresh estimators; the first measurement (it must be complete) and the
        oracle's true current (less ``forecast_now``, the forecast at the measured
        positions, with a forecast: the oracle then reveals the forecast's error)."""
        self.estimators = self._build()
        self.measured = measured
        self.pose = self.control_pose(measured, None, None, None)
        for j, est in enumerate(self.estimators):
            est.update(measured[j])
        self._reveal(current_true, forecast_now)

    def estimates(self) -> FloatArray:
        """The estimates V̂_c the controllers use now, (N, 2)."""
        return np.array([est.current for est in self.estimators], dtype=float).reshape(-1, 2)

    def belief(self) -> QuantityValues:
        """What the controllers are about to use, by the declared quantity names:
        ``current_estimate`` (the estimates V̂_c, (N, 2)) and
        ``current_covariance_trace`` (each estimator's :func:`covariance_trace`, (N,))."""
        return {
            "current_estimate": self.estimates(),
            "current_covariance_trace": np.array([covariance_trace(e) for e in self.estimators]),
        }

    def observe(
        self,
        measured: FloatArray,
        inputs: FloatArray,
        estimate: FloatArray,
        current_true: FloatArray,
        drift: FloatArray | None = None,
        forecast_now: FloatArray | None = None,
    ) -> QuantityValues:
        """After a step with ``inputs`` (N, 2) and ``estimate`` (N, 2): the new
        measurement ``measured`` (N, 3) updates the controllers' poses and every
        estimator (predict with the known input and the previous heading, then
        update); the oracle gets ``current_true``. With a forecast, ``drift`` (N, 2) is
        the forecast over the step (a known velocity: the estimators then estimate the
        forecast's error) and ``forecast_now`` the forecast at the new measurement
        (the oracle reveals the error there). Returns ``measurement_missing``: where
        the measurement was missing, (N,)."""
        previous, self.measured = self.pose, measured
        steps = [
            StepInput(
                float(inputs[j, 0]),
                float(inputs[j, 1]),
                previous[j, 2],
                self.dt,
                (0.0, 0.0) if drift is None else (float(drift[j, 0]), float(drift[j, 1])),
            )
            for j in range(len(self.estimators))
        ]
        self.pose = self.control_pose(measured, previous, estimate, steps)
        missing = np.asarray(~np.isfinite(measured[:, :2]).all(axis=1), dtype=bool)
        for j, est in enumerate(self.estimators):
            est.predict(steps[j])
            est.update(measured[j])
        self._reveal(current_true, forecast_now)
        return {"measurement_missing": missing}

    def _reveal(self, current_true: FloatArray, forecast_now: FloatArray | None) -> None:
        """The oracle channel: only :class:`TruthEstimator` instances get the true current
        (less the forecast there, with one)."""
        for j, est in enumerate(self.estimators):
            if type(est) is TruthEstimator:
                est.reveal(
                    current_true[j] if forecast_now is None else current_true[j] - forecast_now[j]
                )

    def control_pose(
        self,
        measured: FloatArray,
        previous: FloatArray | None,
        estimate: FloatArray | None,
        steps: list[StepInput] | None,
    ) -> FloatArray:
        """The pose each controller uses: its measurement, or, where that is missing,
        the previous pose dead-reckoned over δt with V̂_c and each vehicle's known step
        (``steps``: the applied inputs, and the forecast's drift with one)."""
        pose = np.array(measured, dtype=float)
        if np.isfinite(pose).all():
            return pose
        for j in np.flatnonzero(~np.isfinite(pose).all(axis=1)):  # missing (is_missing) or ψ
            if previous is None or estimate is None or steps is None:
                raise ValueError(f"vehicle {j + 1}: the first measurement is missing")
            step = steps[j]
            xy = previous[j, :2] + self.dt * (step.known_velocity() + estimate[j])
            pose[j] = [xy[0], xy[1], previous[j, 2] + self.dt * step.omega]
        return pose
