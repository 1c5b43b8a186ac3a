"""Record short paper-scenario runs (seed 3) as they were at d315119.

These are the reference for the bit-for-bit checks of the current-field seam. Run from
the project root: ``python tests/data/make_golden.py``. Re-record only when a change is
meant to move results, and say so in the commit.
"""

import numpy as np

from rhc_toolbox import load_scenario
from rhc_toolbox.simulate import simulate

RUNS = [("pso", 20.0), ("rhpso", 20.0), ("smc-pso", 20.0), ("ipopt", 8.0)]

out = {}
for name, duration in RUNS:
    for estimator in ("truth", "kalman") if name == "smc-pso" else ("truth",):
        scenario = load_scenario("paper-square", duration=duration)
        r = simulate(scenario, solver=name, estimator=estimator, seed=3)
        key = f"{name}_{estimator}"
        out[key + "_states"] = r.states
        out[key + "_inputs"] = r.inputs
        out[key + "_current"] = r.current_true
np.savez_compressed("tests/data/golden_paper_runs.npz", **out)
print(sorted(out))
