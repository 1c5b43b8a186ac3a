"""Current fields V_c(x, y, t) (``current.kind``): the seam, the analytic fields, grids."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox import load_scenario
from rhc_toolbox.simulate import simulate

GOLDEN = Path(__file__).parent / "data" / "golden_paper_runs.npz"
GOLDEN_RUNS = [
    ("pso", "truth", 20.0),
    ("rhpso", "truth", 20.0),
    ("smc-pso", "truth", 20.0),
    ("smc-pso", "kalman", 20.0),
    ("ipopt", "truth", 8.0),
]


@pytest.mark.parametrize(("solver", "estimator", "duration"), GOLDEN_RUNS)
def test_gauss_markov_is_bit_for_bit_the_recorded_runs(
    solver: str, estimator: str, duration: float
) -> None:
    # Recorded at d315119 (before current fields) by tests/data/make_golden.py.
    scenario = load_scenario("paper-square", duration=duration)
    result = simulate(scenario, solver=solver, estimator=estimator, seed=3)
    key = f"{solver}_{estimator}"
    with np.load(GOLDEN) as golden:
        assert np.array_equal(result.states, golden[f"{key}_states"])
        assert np.array_equal(result.inputs, golden[f"{key}_inputs"])
        assert np.array_equal(result.current_true, golden[f"{key}_current"])
