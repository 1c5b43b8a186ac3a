"""The one registry of backends and estimators: a frozen spec per entry.

Every place that needs to know which backends or estimators exist reads these tuples:
the scenario loader's validation of ``[solver]``/``[estimator]``, ``solvers.make``,
the closed loop, ``compare-solvers``, ``bench``, ``list`` and the contract suites.
Adding a backend is one options class in :mod:`rhc_toolbox.config.options`, one factory and
one :class:`Spec` line here; the contract suite then tests it without edits.

The registry sits on the lowest floor (beside the options), so the loader can validate
at load time without importing a solver; a spec names its factory as
``"module:attribute"`` and imports it on first use.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from rhc_toolbox.config.convert import from_mapping
from rhc_toolbox.config.options import (
    CEMOptions,
    FatropOptions,
    IpoptOptions,
    KalmanOptions,
    MPPIOptions,
    NoCurrentOptions,
    ObserverOptions,
    PSOOptions,
    RHPSOOptions,
    SafePSOOptions,
    SMCPSOOptions,
    SQPOptions,
    TruthOptions,
    UnoOptions,
)
from rhc_toolbox.errors import ScenarioError


@dataclass(frozen=True)
class Spec:
    """One registered backend or estimator.

    Attributes
    ----------
    name
        The name used in scenario files, on the command line and in results.
    options
        Its frozen options dataclass (every field has a default).
    factory
        ``"module:attribute"`` of the callable that builds it: ``factory(problem,
        options)`` for a backend, ``factory(setup, options)`` for an estimator (one
        per vehicle; ``setup`` is an :class:`~rhc_toolbox.estimation.estimators.EstimatorSetup`,
        which holds no true current).
    stochastic
        True when results depend on the random generator passed to it.
    description
        One line for ``rhc-toolbox list``.
    """

    name: str
    options: type[Any]
    factory: str
    stochastic: bool
    description: str

    @property
    def option_names(self) -> tuple[str, ...]:
        """The option keys this entry reads."""
        return tuple(f.name for f in dataclasses.fields(self.options))

    def load(self) -> Callable[..., Any]:
        """Import and return the factory."""
        module, attribute = self.factory.split(":")
        factory: Callable[..., Any] = getattr(importlib.import_module(module), attribute)
        return factory

    def options_from(self, table: Mapping[str, Any], path: str) -> Any:
        """This entry's options from a table that may hold other entries' keys too."""
        own = set(self.option_names)
        return from_mapping(self.options, {k: v for k, v in table.items() if k in own}, path)


BACKENDS: tuple[Spec, ...] = (
    Spec(
        "pso",
        PSOOptions,
        "rhc_toolbox.solvers.pso:PSOSolver",
        True,
        "global-best PSO (Eq. 13), uniform initial particles, no repair "
        "(objective = tracking: the paper's conventional PSO)",
    ),
    Spec(
        "rhpso",
        RHPSOOptions,
        "rhc_toolbox.solvers.rhpso:RHPSOSolver",
        True,
        "RHPSO (Lee & Myung 2015 as the paper describes it): yaw-rate repair",
    ),
    Spec(
        "smc-pso",
        SMCPSOOptions,
        "rhc_toolbox.solvers.smc_pso:SMCPSOSolver",
        True,
        "the paper's method: SMC initialisation (Alg. 2) and collision repair (Alg. 3)",
    ),
    Spec(
        "safe-pso",
        SafePSOOptions,
        "rhc_toolbox.solvers.safe_pso:SafePSOSolver",
        True,
        "beyond the paper: graded clearance with a one-step margin, warm start",
    ),
    Spec(
        "mppi",
        MPPIOptions,
        "rhc_toolbox.solvers.mppi:MPPISolver",
        True,
        "beyond the paper: MPPI (Williams et al. 2017) on the swarms' compiled cost",
    ),
    Spec(
        "cem",
        CEMOptions,
        "rhc_toolbox.solvers.cem:CEMSolver",
        True,
        "beyond the paper: cross-entropy method (iCEM with colored_noise, keep_elites)",
    ),
    Spec(
        "ipopt",
        IpoptOptions,
        "rhc_toolbox.solvers.ipopt:IpoptSolver",
        False,
        "gradient reference: casadi.nlpsol('ipopt'), collisions as smooth constraints",
    ),
    Spec(
        "ipopt-ms",
        IpoptOptions,
        "rhc_toolbox.solvers.ipopt:MultipleShootingIpoptSolver",
        False,
        "beyond the paper: ipopt on the multiple-shooting transcription (poses as variables)",
    ),
    Spec(
        "sqp",
        SQPOptions,
        "rhc_toolbox.solvers.sqp:SQPSolver",
        False,
        "beyond the paper: casadi.nlpsol('sqpmethod'), qpOASES (or qrqp) QPs",
    ),
    Spec(
        "fatrop",
        FatropOptions,
        "rhc_toolbox.solvers.fatrop:FatropSolver",
        False,
        "beyond the paper: fatrop (structure-exploiting interior point), multiple shooting",
    ),
    Spec(
        "uno",
        UnoOptions,
        "rhc_toolbox.solvers.uno:UnoSolver",
        False,
        "beyond the paper: casadi.nlpsol('uno'), Uno's default preset",
    ),
)
"""The registered RHC backends, in the order they are listed and compared."""

ESTIMATORS: tuple[Spec, ...] = (
    Spec(
        "truth",
        TruthOptions,
        "rhc_toolbox.estimation.estimators:TruthEstimator",
        False,
        "the oracle: the true current, through its own channel",
    ),
    Spec(
        "none",
        NoCurrentOptions,
        "rhc_toolbox.estimation.estimators:NoCurrentEstimator",
        False,
        "assumes no current (V̂_c = 0): the uncompensated baseline",
    ),
    Spec(
        "observer",
        ObserverOptions,
        "rhc_toolbox.estimation.observer:PaperObserver",
        False,
        "the paper's observer (Eq. 16) on finite-difference velocities; λ, K_c",
    ),
    Spec(
        "kalman",
        KalmanOptions,
        "rhc_toolbox.estimation.kalman:KalmanCurrentEstimator",
        False,
        "filterpy KalmanFilter on [x, y, V_x, V_y], Gauss–Markov current in F and Q",
    ),
)
"""The registered ocean-current estimators."""


def names(registry: tuple[Spec, ...]) -> tuple[str, ...]:
    """The names in ``registry``, in order."""
    return tuple(spec.name for spec in registry)


def lookup(registry: tuple[Spec, ...], name: object, field: str) -> Spec:
    """The spec called ``name``.

    Raises
    ------
    ScenarioError
        For ``field`` when no entry has that name, listing the available ones.
    """
    for spec in registry:
        if spec.name == name:
            return spec
    kind = "estimator" if registry is ESTIMATORS else "solver"
    raise ScenarioError(field, f"unknown {kind} {name!r}; available: {', '.join(names(registry))}")


def backend(name: object, field: str = "solver.name") -> Spec:
    """The backend spec called ``name`` (see :func:`lookup`)."""
    return lookup(BACKENDS, name, field)


def estimator(name: object, field: str = "estimator.name") -> Spec:
    """The estimator spec called ``name`` (see :func:`lookup`)."""
    return lookup(ESTIMATORS, name, field)
