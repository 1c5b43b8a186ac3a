"""Record short paper-scenario runs (seed 3) as reference for bit-for-bit checks.

pso and ipopt entries are as they were at d315119; the smc-pso entries were
re-recorded when the SMC initialisation moved into the compiled driver (issue 14: new
random streams), and the rhpso entries when the compiled swarms began to rank
particles with the lane code of rhc_toolbox.control.simd (its sin/cos differ from the C
library's in the last bit now and then; pso and smc-pso stayed bit for bit). These are
the reference for the bit-for-bit checks of the
current-field seam. Run from the project root: ``python tests/data/make_golden.py
[SOLVER ...]``; with solver names, only their entries are re-recorded and the others are
kept from the existing file. Re-record only when a change is meant to move results, and
say so in the commit.
"""

import sys
from pathlib import Path

import numpy as np

from rhc_toolbox import load_scenario
from rhc_toolbox.sim.loop import simulate

RUNS = [("pso", 20.0), ("rhpso", 20.0), ("smc-pso", 20.0), ("ipopt", 8.0)]
PATH = Path("tests/data/golden_paper_runs.npz")

only = set(sys.argv[1:])
unknown = only - {name for name, _ in RUNS}
if unknown:
    sys.exit(f"unknown solvers: {', '.join(sorted(unknown))}")
out = {}
if only:
    with np.load(PATH) as kept:
        out = {key: kept[key] for key in kept.files}
for name, duration in RUNS:
    if only and name not in only:
        continue
    for estimator in ("truth", "kalman") if name == "smc-pso" else ("truth",):
        scenario = load_scenario("paper-square", duration=duration)
        r = simulate(scenario, solver=name, estimator=estimator, seed=3)
        key = f"{name}_{estimator}"
        out[key + "_states"] = r.states
        out[key + "_inputs"] = r.inputs
        out[key + "_current"] = r.current_true
np.savez_compressed(PATH, **out)
print(sorted(out))
