"""MPPI: model predictive path integral control (Williams et al. 2017), on the one
problem (beyond the paper; issue 23).

In the frame of :mod:`rhc_toolbox.solvers.sampling`, one iteration perturbs the nominal
U by Gaussian noise ε (standard deviation ``noise`` × each input's range), clips U + ε
to Eq. 12b–c, scores the samples, weighs them by w ∝ exp(−(J − J_min)/λ) with
λ = ``temperature`` × the standard deviation of the iteration's finite costs
(scale-free; 1 when they are all equal) and moves U to the weighted mean of the clipped
samples (clipped again). Compiled, the loop runs in C (``sampling_driver.c``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rhc_toolbox.config.options import MPPIOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.base import FloatArray
from rhc_toolbox.solvers.sampling import SamplingBackend


class MPPISolver(SamplingBackend):
    """MPPI on the swarms' compiled objective (see the module doc)."""

    name = "mppi"
    METHOD = 0

    def __init__(self, problem: RHCProblem, options: MPPIOptions | None = None) -> None:
        opts = options or MPPIOptions()
        super().__init__(problem, opts)
        self.mppi_options = opts
        self._sigma: FloatArray = opts.noise * (problem.upper - problem.lower)

    def sigma0(self) -> FloatArray:
        return self._sigma

    def c_parameters(self) -> tuple[float, int, float, int]:
        return self.mppi_options.temperature, 0, 0.0, 0

    def start(self, nominal: FloatArray) -> FloatArray:
        return nominal

    def mean(self, state: Any) -> FloatArray:
        return np.asarray(state)

    def iterate(
        self, state: Any, p: FloatArray, noise: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        problem, o = self.problem, self.mppi_options
        samples = np.clip(state + self._sigma * noise, problem.lower, problem.upper)
        costs = self.costs(samples, p)
        finite = np.isfinite(costs)
        if not finite.any():
            return state, samples, costs
        best = float(costs[finite].min())
        spread = float(np.std(costs[finite]))
        lam = o.temperature * spread if spread > 0 else 1.0
        weights = np.where(finite, np.exp(-(costs - best) / lam), 0.0)
        nominal = np.clip(weights @ samples / weights.sum(), problem.lower, problem.upper)
        return nominal, samples, costs
