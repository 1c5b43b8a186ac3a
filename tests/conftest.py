"""Shared fixtures: the paper scenario, short variants and the per-vehicle problem."""

from __future__ import annotations

import os

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")

from rhc_toolbox import load_scenario
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import RHCProblem


@pytest.fixture(scope="session")
def paper() -> Scenario:
    return load_scenario("paper-square")


@pytest.fixture(scope="session")
def short() -> Scenario:
    """The paper scenario cut to 2 s with a small swarm: fast closed-loop runs."""
    return load_scenario(
        "paper-square", duration=2.0, **{"solver.particles": 12, "solver.generations": 8}
    )


@pytest.fixture(scope="session")
def problem(paper: Scenario) -> RHCProblem:
    return RHCProblem.from_scenario(paper)
