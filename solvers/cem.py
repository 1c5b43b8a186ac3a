"""The cross-entropy method (CEM; Rubinstein 1999) and, with coloured noise and kept
elites, iCEM (Pinneri et al. 2020), on the one problem (beyond the paper; issue 23).

In the frame of :mod:`rhc_toolbox.solvers.sampling`, the search distribution is a
Gaussian per input and step, N(μ, σ²), μ the nominal plan and σ = ``noise`` × each
input's range at the start. One iteration samples ``particles`` sequences (their noise
white, or with ``colored_noise`` = β coloured over the horizon with power spectrum
1/f^β, normalised to unit variance), clips them to Eq. 12b–c, puts the ``keep_elites``
share of the previous elites in place of as many samples, scores them, takes the best
``elite_fraction`` as elites and refits μ and σ to them with ``smoothing`` α:
μ ← α μ + (1 − α) mean(elites), σ likewise with their standard deviation.
Compiled, the loop runs in C (``sampling_driver.c``); coloured noise is then drawn here
(it needs an FFT) and handed to it, white noise is drawn in C.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rhc_toolbox.config.options import CEMOptions
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.base import FloatArray
from rhc_toolbox.solvers.sampling import SamplingBackend


def colored_noise(beta: float, shape: tuple[int, int], rng: np.random.Generator) -> FloatArray:
    """Gaussian noise along the last axis (length T) with power spectrum ∝ 1/f^β, each
    row scaled to unit standard deviation (β = 0: white noise)."""
    n, T = shape
    if beta == 0:
        return rng.standard_normal(shape)
    f = np.fft.rfftfreq(T)
    scale = np.ones_like(f)
    scale[1:] = f[1:] ** (-beta / 2)
    scale[0] = scale[1] if T > 1 else 1.0
    spectrum = scale * (rng.standard_normal((n, f.size)) + 1j * rng.standard_normal((n, f.size)))
    noise = np.fft.irfft(spectrum, n=T, axis=-1)
    std = noise.std(axis=-1, keepdims=True)
    return noise / np.where(std > 0, std, 1.0)


class CEMSolver(SamplingBackend):
    """CEM / iCEM on the swarms' compiled objective (see the module doc)."""

    name = "cem"
    METHOD = 1

    def __init__(self, problem: RHCProblem, options: CEMOptions | None = None) -> None:
        opts = options or CEMOptions()
        super().__init__(problem, opts)
        self.cem_options = opts
        self._elites = max(1, round(opts.elite_fraction * opts.particles))

    def sigma0(self) -> FloatArray:
        sigma: FloatArray = self.cem_options.noise * (self.problem.upper - self.problem.lower)
        return sigma

    def c_parameters(self) -> tuple[float, int, float, int]:
        o = self.cem_options
        return 0.0, self._elites, o.smoothing, round(o.keep_elites * self._elites)

    def drawn_in_c(self) -> bool:
        return self.cem_options.colored_noise == 0  # coloured noise is drawn in numpy (FFT)

    def unit_noise(self, rng: np.random.Generator) -> FloatArray:
        o, M = self.cem_options, self.problem.horizon
        return np.concatenate(
            [colored_noise(o.colored_noise, (o.particles, M), rng) for _ in range(2)], axis=1
        )  # [u_0..u_{M−1}, ω_0..ω_{M−1}]: each input coloured over its own steps

    def start(self, nominal: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return nominal, self.sigma0(), np.zeros((0, self.problem.n_z))

    def mean(self, state: Any) -> FloatArray:
        return np.asarray(state[0])

    def iterate(
        self, state: Any, p: FloatArray, noise: FloatArray
    ) -> tuple[Any, FloatArray, FloatArray]:
        problem, o = self.problem, self.cem_options
        mu, sigma, kept = state
        samples = np.clip(mu + sigma * noise, problem.lower, problem.upper)
        n_keep = min(kept.shape[0], round(o.keep_elites * self._elites))
        if n_keep:
            samples[:n_keep] = kept[:n_keep]
        costs = self.costs(samples, p)
        order = np.argsort(costs, kind="stable")[: self._elites]
        elites = samples[order]
        a = o.smoothing
        mu = np.clip(a * mu + (1 - a) * elites.mean(axis=0), problem.lower, problem.upper)
        sigma = a * sigma + (1 - a) * elites.std(axis=0)
        return (mu, sigma, elites), samples, costs
