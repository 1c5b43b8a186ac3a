"""Equal budgets across the solver families (``compare-solvers --budget``; issue 23).

A budget is a number of cost evaluations or a solve time, converted into each backend's
own options (the protocol, also in the guide):

- ``evaluations=N``: a swarm (pso, rhpso, smc-pso, safe-pso) runs L = N // particles − 1
  generations ((L + 1)·particles evaluations: the initial swarm and every generation); a
  sampler (mppi, cem) L = (N − 2) // particles iterations (particles·L + 2: the nominal
  before and after); a gradient backend max_iter = N // (n_z + 1) iterations — an
  iteration evaluates the cost and its gradient, which costs n_z + 1 cost evaluations by
  finite differences (the usual exchange rate between derivative-free and gradient
  methods). Fewer than one iteration, or more than the options allow, is refused
  (:func:`evaluation_range`: checked before anything is recorded, :func:`check_budget`).
- ``time=MS``: a backend with a time limit of its own (ipopt, ipopt-ms and uno by
  their solvers, sqp by the toolbox's iteration callback) gets MS as that limit; every
  other (the swarms, the samplers, fatrop) gets as many iterations as fit into MS at its
  median time per iteration, measured on the first snapshots at its defaults
  (:func:`per_iteration_ms`). A time budget is thus met on the median, not guaranteed:
  the comparison reports the measured solve time beside it. Only the range
  :data:`MIN_TIME_MS`..:data:`MAX_TIME_MS` can be checked before the recording run; a
  budget shorter than one measured iteration runs one, one longer than the most
  iterations the options allow runs those (:func:`budget_options` with ``clamp``, a
  warning each).

A budget is at most :data:`MAX_EVALUATIONS` evaluations and in
:data:`MIN_TIME_MS`..:data:`MAX_TIME_MS` ms per solve.

The options are otherwise the scenario's (``[solver]`` table) for every backend.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import warnings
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
MAX_EVALUATIONS = 10**7
"""The largest evaluation budget per solve (4,000 times the paper's 50 × 50)."""
MIN_TIME_MS = 0.01
"""The shortest time budget per solve (ms): below any backend's single iteration."""
MAX_TIME_MS = 60_000.0
"""The longest time budget per solve (ms): a minute, 300 times the paper's δt."""


def _number(value: float) -> str:
    """``value`` for a message: up to 8 significant digits (``:g``), so that every
    bound above prints exactly and a huge input stays short."""
    return f"{value:.8g}"


def _refuse(kind: str, value: float, field: str) -> None:
    """Raise :class:`ScenarioError` for ``field`` unless ``value`` is a valid ``kind``
    budget (finite, in its range, an integer number of evaluations)."""
    if kind == "evaluations":
        if not (math.isfinite(value) and 1 <= value <= MAX_EVALUATIONS and value == int(value)):
            raise ScenarioError(
                field,
                f"evaluations must be an integer in 1..{_number(MAX_EVALUATIONS)} per solve "
                f"(got {_number(value)})",
            )
    elif not (math.isfinite(value) and MIN_TIME_MS <= value <= MAX_TIME_MS):
        raise ScenarioError(
            field,
            f"time must be in {_number(MIN_TIME_MS)}..{_number(MAX_TIME_MS)} ms per solve "
            f"(got {_number(value)})",
        )


@dataclass(frozen=True)
class Budget:
    """``evaluations`` (cost evaluations per solve, an integer in
    1..:data:`MAX_EVALUATIONS`) or ``time`` (ms per solve, in
    :data:`MIN_TIME_MS`..:data:`MAX_TIME_MS`).

    Raises
    ------
    ScenarioError
        For ``budget`` when the kind or the value is not one of those.
    """

    kind: str
    value: float

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ScenarioError("budget", f"must be evaluations=N or time=MS (got {self.kind!r})")
        _refuse(self.kind, self.value, "budget")

    @classmethod
    def parse(cls, text: str, field: str = "--budget") -> Budget:
        """``"evaluations=2500"`` or ``"time=5"`` (ms).

        Parameters
        ----------
        text
            The budget as given on the command line.
        field
            The field an error names (the CLI's flag by default).

        Returns
        -------
        Budget
            The validated budget.

        Raises
        ------
        ScenarioError
            For ``field`` when the text is not of that form, the number not finite or
            outside its range (named in the message).
        """
        kind, sep, number = text.partition("=")
        kind = kind.strip()
        if not sep or kind not in KINDS:
            raise ScenarioError(field, f"expected evaluations=N or time=MS (got {text!r})")
        try:
            value = float(number)
        except ValueError:
            raise ScenarioError(field, f"{kind}: not a number ({number.strip()!r})") from None
        _refuse(kind, value, field)
        return cls(kind, value)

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


def _iterations(name: str, count: int, limit: int, budget: Budget, clamp: bool = False) -> int:
    """``count`` iterations of ``name`` for ``budget``, refused (or with ``clamp``, a
    warning, brought) into 1..``limit``."""
    if 1 <= count <= limit:
        return count
    fewer = count < 1
    what = (
        f"less than one iteration of {name}"
        if fewer
        else f"{_number(count)} iterations of {name}, more than {limit}"
    )
    if not clamp:
        raise ScenarioError("budget", f"{budget.label} is {what}")
    warnings.warn(
        f"budget {budget.label} is {what} at its measured time per iteration; "
        f"it runs {1 if fewer else limit}",
        UserWarning,
        stacklevel=3,
    )
    return 1 if fewer else limit


def evaluation_range(name: str, options: Any, n_z: int) -> tuple[int, int]:
    """The smallest and largest evaluation budgets backend ``name`` can spend at
    ``options`` (module doc): one iteration, and the most iterations its options allow
    (at most :data:`MAX_EVALUATIONS`).

    Parameters
    ----------
    name
        A registered backend.
    options
        Its options (a swarm's or sampler's ``particles`` count).
    n_z
        The number of decision variables, 2M (a gradient iteration costs n_z + 1).

    Returns
    -------
    tuple of int
        ``(lowest, highest)`` evaluations per solve.
    """
    kind = family(name)
    if kind == "gradient":
        low, high = n_z + 1, (MAX_IPOPT_ITERATIONS + 1) * (n_z + 1) - 1
    elif kind == "swarm":  # L = N // n − 1 in 1..MAX_GENERATIONS
        low, high = 2 * options.particles, (MAX_GENERATIONS + 2) * options.particles - 1
    else:  # L = (N − 2) // n in 1..MAX_GENERATIONS
        low, high = options.particles + 2, (MAX_GENERATIONS + 1) * options.particles + 1
    return low, min(high, MAX_EVALUATIONS)


SECONDS_PER_EVALUATION_STEP = 3.9e-8
"""Seconds one cost evaluation takes per horizon step for the swarm and sampling
backends: pso's median solve, 0.98 ms for 2,550 evaluations at M = 10 and 2.99 ms at
M = 30 (``rhc-toolbox study fig9``, AMD EPYC, 2026-12-22); machines differ by up to 2×."""

ESTIMATE_NOTICE_SECONDS = 60.0
"""A run estimated to take longer than this (s) is announced before it starts."""


def evaluations_per_solve(name: str, options: Any) -> int | None:
    """The cost evaluations one solve of backend ``name`` spends at ``options`` (module
    doc: (L + 1)·particles for a swarm, particles·L + 2 for a sampler); None for a
    gradient backend, whose iterations stop on convergence."""
    kind = family(name)
    if kind == "gradient":
        return None
    n, L = int(options.particles), int(options.generations)
    return (L + 1) * n if kind == "swarm" else n * L + 2


def estimated_run_seconds(scenario: Any, vehicles_solving: int | None = None) -> float | None:
    """About how long ``scenario``'s run takes on one core: every step, every vehicle
    solves once, spending :func:`evaluations_per_solve` evaluations of M steps at
    :data:`SECONDS_PER_EVALUATION_STEP`. None for a gradient backend.

    Parameters
    ----------
    scenario
        A validated :class:`~rhc_toolbox.config.scenario.Scenario`.
    vehicles_solving
        Solves per step (default: every vehicle).
    """
    name = scenario.solver.name
    evaluations = evaluations_per_solve(name, scenario.solver.options_for(name))
    if evaluations is None:
        return None
    solves = int(scenario.steps) * int(vehicles_solving or scenario.vehicles.count)
    horizon = int(scenario.controller.horizon)
    return solves * evaluations * horizon * SECONDS_PER_EVALUATION_STEP


def describe_seconds(seconds: float) -> str:
    """``seconds`` as a person reads a duration: 45 s, 12 min, 3.5 h, 2.1 days."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172_800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86_400:.1f} days"


def check_budget(name: str, options: Any, budget: Budget, n_z: int, field: str = "budget") -> None:
    """Refuse ``budget`` for backend ``name`` at ``options`` when it can be told without
    running anything: an evaluation budget outside :func:`evaluation_range`. A time
    budget is in range by construction (:class:`Budget`); whether it fits the measured
    time per iteration is known only after calibration (:func:`budget_options`).

    Parameters
    ----------
    name
        A registered backend.
    options
        Its options.
    budget
        The budget.
    n_z
        The number of decision variables, 2M.
    field
        The field an error names.

    Raises
    ------
    ScenarioError
        For ``field``, naming the backend and the range it can spend.
    """
    if budget.kind != "evaluations":
        return
    low, high = evaluation_range(name, options, n_z)
    if not low <= budget.value <= high:
        unit = "generation" if family(name) == "swarm" else "iteration"
        raise ScenarioError(
            field,
            f"{budget.label} is outside what {name} can spend: {_number(low)}..{_number(high)} "
            f"evaluations per solve (one {unit} to the most its options allow)",
        )


def budget_options(
    name: str,
    options: Any,
    budget: Budget,
    problem: RHCProblem,
    per_iteration: float = math.nan,
    clamp: bool = False,
) -> Any:
    """Backend ``name``'s ``options`` with ``budget`` converted into them (module doc).

    Parameters
    ----------
    name
        A registered backend.
    options
        Its options.
    budget
        The budget.
    problem
        The problem (its n_z, for a gradient backend's evaluation budget).
    per_iteration
        Its measured time per iteration (ms), needed for a time budget on a backend
        without a time limit of its own.
    clamp
        For such a time budget, run one iteration when it is less than one and the most
        the options allow when more, with a warning, instead of refusing it.

    Returns
    -------
    Any
        The converted options.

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
            options, max_iter=_iterations(name, count, MAX_IPOPT_ITERATIONS, budget, clamp)
        )
    return dataclasses.replace(
        options, generations=_iterations(name, count, MAX_GENERATIONS, budget, clamp)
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
