"""Equal budgets across the solver families (``compare-solvers --budget``; issue 23).

A budget is a number of cost evaluations or a solve time, converted into each backend's
own options (the protocol, also in the guide):

- ``evaluations=N``: a swarm (pso, rhpso, smc-pso, safe-pso) runs L = N // particles − 1
  generations ((L + 1)·particles evaluations: the initial swarm and every generation); a
  sampler (mppi, cem) L = (N − 2) // particles iterations (particles·L + 2: the nominal
  before and after); a gradient backend max_iter = N // (n_z + 1) iterations — an
  iteration evaluates the cost and its gradient, which costs n_z + 1 cost evaluations by
  finite differences (the usual exchange rate between derivative-free and gradient
  methods). Fewer than one iteration is refused.
- ``time=MS``: a backend with a time limit of its own (ipopt, ipopt-ms and uno by
  their solvers, sqp by the toolbox's iteration callback) gets MS as that limit; every
  other (the swarms, the samplers, fatrop) gets as many iterations as fit into MS at its
  median time per iteration, measured on the first snapshots at its defaults
  (:func:`per_iteration_ms`). A time budget is thus met on the median, not guaranteed:
  the comparison reports the measured solve time beside it.

The options are otherwise the scenario's (``[solver]`` table) for every backend.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rhc_toolbox import solvers
from rhc_toolbox.config.options import MAX_GENERATIONS, MAX_IPOPT_ITERATIONS
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.sim.loop import Snapshot
from rhc_toolbox.solvers.nlp import NLPBackend
from rhc_toolbox.solvers.sampling import SamplingBackend

KINDS = ("evaluations", "time")
FAMILIES = ("swarm", "sampling", "gradient")
CALIBRATION_SNAPSHOTS = 5
"""Snapshots solved at the defaults to measure a backend's time per iteration."""


@dataclass(frozen=True)
class Budget:
    """``evaluations`` (cost evaluations per solve) or ``time`` (ms per solve)."""

    kind: str
    value: float

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ScenarioError("budget", f"must be evaluations=N or time=MS (got {self.kind!r})")
        if not (math.isfinite(self.value) and self.value > 0):
            raise ScenarioError("budget", f"{self.kind} must be > 0 (got {self.value})")
        if self.kind == "evaluations" and self.value != int(self.value):
            raise ScenarioError("budget", f"evaluations must be an integer (got {self.value})")

    @classmethod
    def parse(cls, text: str) -> Budget:
        """``"evaluations=2500"`` or ``"time=5"`` (ms).

        Raises
        ------
        ScenarioError
            For ``budget`` when the text is not of that form or the number not > 0.
        """
        kind, sep, number = text.partition("=")
        if not sep or kind.strip() not in KINDS:
            raise ScenarioError("budget", f"expected evaluations=N or time=MS (got {text!r})")
        try:
            value = float(number)
        except ValueError:
            raise ScenarioError("budget", f"{kind.strip()}: not a number ({number!r})") from None
        return cls(kind.strip(), value)

    @property
    def label(self) -> str:
        """``evaluations=2500`` or ``time=5ms``."""
        if self.kind == "evaluations":
            return f"evaluations={int(self.value)}"
        return f"time={self.value:g}ms"


def family(name: str) -> str:
    """``swarm``, ``sampling`` or ``gradient``: how a budget is converted for backend
    ``name`` (by the class its factory builds)."""
    factory = solvers.spec(name).load()
    if isinstance(factory, type) and issubclass(factory, SamplingBackend):
        return "sampling"
    if isinstance(factory, type) and issubclass(factory, NLPBackend):
        return "gradient"
    return "swarm"


def _iterations(name: str, count: int, limit: int, budget: Budget) -> int:
    if count < 1:
        raise ScenarioError("budget", f"{budget.label} is less than one iteration of {name}")
    if count > limit:
        raise ScenarioError(
            "budget", f"{budget.label} is {count} iterations of {name}, more than {limit}"
        )
    return count


def budget_options(
    name: str, options: Any, budget: Budget, problem: RHCProblem, per_iteration: float = math.nan
) -> Any:
    """Backend ``name``'s ``options`` with ``budget`` converted into them (module doc);
    ``per_iteration`` (ms) is its measured time per iteration, needed for a time budget
    on a backend without a time limit of its own.

    Raises
    ------
    ScenarioError
        For ``budget`` when it is less than one iteration or more than the options allow.
    """
    kind = family(name)
    if budget.kind == "evaluations":
        N = int(budget.value)
        if kind == "gradient":
            count = _iterations(name, N // (problem.n_z + 1), MAX_IPOPT_ITERATIONS, budget)
            return dataclasses.replace(options, max_iter=count)
        n = options.particles
        count = N // n - 1 if kind == "swarm" else (N - 2) // n
        return dataclasses.replace(
            options, generations=_iterations(name, count, MAX_GENERATIONS, budget)
        )
    if hasattr(options, "max_cpu_time"):
        return dataclasses.replace(options, max_cpu_time=budget.value / 1e3)
    if not math.isfinite(per_iteration) or per_iteration <= 0:
        raise ValueError(f"{name}: a time budget needs its time per iteration")
    count = int(budget.value // per_iteration)
    if kind == "gradient":
        return dataclasses.replace(
            options, max_iter=_iterations(name, count, MAX_IPOPT_ITERATIONS, budget)
        )
    return dataclasses.replace(
        options, generations=_iterations(name, count, MAX_GENERATIONS, budget)
    )


def needs_calibration(name: str, options: Any, budget: Budget) -> bool:
    """Whether converting ``budget`` for ``name`` needs its time per iteration."""
    return budget.kind == "time" and not hasattr(options, "max_cpu_time")


def per_iteration_ms(
    name: str, problem: RHCProblem, options: Any, snapshots: Sequence[Snapshot], seed: int
) -> float:
    """Backend ``name``'s median solve time per iteration (ms) at ``options`` on the
    first :data:`CALIBRATION_SNAPSHOTS` snapshots (a swarm's initial evaluation counted
    as one more generation)."""
    backend = solvers.make(name, problem, options)
    backend.solve(snapshots[0].params, snapshots[0].warm_start, np.random.default_rng(seed))
    per: list[float] = []
    for i, snap in enumerate(snapshots[:CALIBRATION_SNAPSHOTS]):
        result = backend.solve(snap.params, snap.warm_start, np.random.default_rng([seed, i]))
        rounds = result.iterations + (1 if family(name) != "gradient" else 0)
        per.append(1e3 * result.wall_time_s / max(rounds, 1))
    return statistics.median(per)
