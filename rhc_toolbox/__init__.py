"""rhc_toolbox: receding-horizon formation control of USVs in ocean currents.

One symbolic RHC problem (CasADi), interchangeable backends, the paper scenario.

>>> import rhc_toolbox
>>> scenario = rhc_toolbox.load_scenario("paper-square", duration=2.0)
>>> result = rhc_toolbox.simulate(scenario, solver="pso", seed=0)
"""

from __future__ import annotations

from importlib import metadata

from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.errors import ScenarioError, StabilityWarning
from rhc_toolbox.estimation.estimators import Estimator, EstimatorSetup, StepInput
from rhc_toolbox.experiments.compare import Comparison, compare_solvers
from rhc_toolbox.experiments.runs import StudyResult
from rhc_toolbox.experiments.study import run_study
from rhc_toolbox.scenarios import load_scenario
from rhc_toolbox.sim.loop import simulate
from rhc_toolbox.sim.result import SimulationResult
from rhc_toolbox.stability.gains import GainReport, check_gains

try:
    __version__ = metadata.version("rhc-toolbox")
    """The installed distribution's version (pyproject.toml, read through importlib.metadata)."""
except metadata.PackageNotFoundError:  # a source tree on sys.path that was never installed
    __version__ = "0+unknown"

__all__ = [
    "Comparison",
    "Estimator",
    "EstimatorSetup",
    "GainReport",
    "ProblemParameters",
    "RHCProblem",
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "StabilityWarning",
    "StepInput",
    "StudyResult",
    "__version__",
    "check_gains",
    "compare_solvers",
    "load_scenario",
    "run_study",
    "simulate",
]
