"""The plant of the closed loop: true poses, true currents, RK4 and the measurement.

The vehicles move by the kinematics of Eq. 1 with the *true* current of their field,
integrated with RK4 over δt with the inputs held (DESIGN.md §3); with ``[plant] model =
"dynamic"`` they move as 3-DOF hulls under a low-level controller that follows the
inputs (:mod:`rhc_toolbox.world.hull`, :mod:`rhc_toolbox.world.hull_control`), RK4 in
sub-steps through the same field. The measurement is the
true pose plus the scenario's Gaussian noise. Nothing here knows a controller or an
estimator: the loop (:mod:`rhc_toolbox.sim.loop`) passes inputs in and measurements on.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import BufferedFunction
from rhc_toolbox.sim.quantities import QuantityValues
from rhc_toolbox.world.currents import CurrentField, plant_step
from rhc_toolbox.world.fields import make_field
from rhc_toolbox.world.hull_control import hull_step_function

FloatArray = npt.NDArray[np.float64]


class Plant:
    """The true world of one scenario, built once and reset for every run.

    Parameters
    ----------
    scenario
        A validated scenario: its initial poses, current field, measurement noise and δt.

    Attributes
    ----------
    eta
        True poses [x, y, ψ], shape (N, 3) (after :meth:`reset`).
    nu
        The hulls' body velocities relative to the water [u_r, v_r, r], shape (N, 3),
        with ``plant.model = "dynamic"``: zero at :meth:`reset` (every vehicle starts at
        rest in the water, drifting with the current). The kinematic plant has none:
        zeros, never updated.
    current_true
        True current velocities at the vehicles now, shape (N, 2).
    currents
        The scenario's current field (:func:`rhc_toolbox.world.fields.make_field`).
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.n_vehicles = scenario.vehicles.count
        self.dt = scenario.controller.dt
        self.currents: CurrentField = make_field(scenario.current)
        plant = scenario.plant
        self.dynamic = plant.model == "dynamic"
        if self.dynamic:
            hull_step = hull_step_function(
                self.dt,
                self.n_vehicles,
                self.currents.expression,
                self.currents.n_params,
                plant.surge_bandwidth,
                plant.yaw_bandwidth,
            )
            self._hull_step = BufferedFunction(hull_step)
        else:
            self._step = BufferedFunction(plant_step(self.currents, self.dt, self.n_vehicles))
        meas = scenario.measurement
        self._noise_scale = np.array([meas.position_std, meas.position_std, meas.heading_std])
        self._noise_rng = np.random.default_rng(0)
        self.eta = np.array(scenario.vehicles.initial, dtype=float)
        self.nu = np.zeros((self.n_vehicles, 3))
        self.current_true = np.zeros((self.n_vehicles, 2))

    def reset(self, current_rng: np.random.Generator, noise_rng: np.random.Generator) -> None:
        """Initial poses, a fresh current process from ``current_rng``, and the noise
        stream ``noise_rng`` for :meth:`measure`."""
        self._noise_rng = noise_rng
        self.currents.reset(self.n_vehicles, current_rng)
        self.eta = np.array(self.scenario.vehicles.initial, dtype=float)
        self.nu = np.zeros((self.n_vehicles, 3))
        self.current_true = self.currents.velocity(self.eta[:, :2], 0.0)

    def step(self, inputs: FloatArray, k: int) -> None:
        """Advance every vehicle over control step ``k``, [k·δt, (k + 1)·δt], with
        ``inputs`` (N, 2) held (RK4 through the true field), then the current process."""
        theta, start = self.currents.parameters(), np.full((1, self.n_vehicles), k * self.dt)
        if self.dynamic:
            state = np.concatenate([self.eta, self.nu], axis=1).T
            after = self._hull_step(state, inputs.T, theta.T, start)[0].T
            self.eta, self.nu = after[:, :3].copy(), after[:, 3:].copy()
        else:
            self.eta = self._step(self.eta.T, inputs.T, theta.T, start)[0].T
        self.currents.advance()
        self.current_true = self.currents.velocity(self.eta[:, :2], (k + 1) * self.dt)

    def quantities(self) -> QuantityValues:
        """The plant's per-vehicle quantities now, by their declared names: ``states``
        and ``current_true`` (copies)."""
        return {"states": self.eta.copy(), "current_true": self.current_true.copy()}

    def measure(self, eta: FloatArray) -> FloatArray:
        """The measurement model: ``eta`` plus the scenario's Gaussian noise, (N, 3)."""
        if not self._noise_scale.any():
            return eta.copy()
        noise = self._noise_rng.standard_normal(eta.shape)
        return np.asarray(eta + self._noise_scale * noise, dtype=float)
