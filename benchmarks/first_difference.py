"""Where the bits come from: the first quantity of a golden run that differs, and why.

``python benchmarks/first_difference.py [ENTRY ...] [--golden FILE] [--perturb]``

For each golden entry (default: all; keys as in ``tests/test_golden.py``, e.g.
``rhpso_truth``) the run is made again here and compared with a recording (default:
every file in ``tests/data/golden``). It prints

- the float-signature fields in which the recording's machine differs from this one
  (:func:`rhc_toolbox.control.machine.signature_differences`);
- the first differing quantity in time order: the step, the vehicle, which input (u, ω)
  or state (x, y, ψ) and by how many ulps; an input that differs before any state
  means the solver decided differently on equal states;
- the numpy transcendental functions the run calls (counted while it runs) with the
  loop numpy dispatches each to on this machine.

``--perturb`` is the intervention: it re-runs each entry once per called function with
that function's float64 results moved by one ulp (every third element, toward +∞) —
what another CPU's SIMD loop does — and prints which perturbations change the run and
from which step. A function the run is not sensitive to cannot explain a difference.
Measured on issue 32's AMD EPYC against the Intel Xeon (AVX-512) recording
(``python benchmarks/first_difference.py rhpso_truth ipopt_truth --perturb``): both runs
first differ in an input on equal states (ipopt: ω of vehicle 2 at step 2 by 3 ulp;
rhpso: ω of vehicle 2 at step 5); the runs call ``arctan2``, ``sin`` and ``cos`` about
once a step each; moving ``arctan2`` by one ulp moves ipopt's ω of vehicle 2 at step 2
by 3 ulp — the recordings' difference — and rhpso's from step 1, while moving ``sin`` or
``cos`` changes only the true current's last bit. numpy runs its own vector
``arctan2`` on AVX-512 and the C library's on AVX2.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import sys
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.control.machine import TRANSCENDENTAL, float_signature, signature_differences
from rhc_toolbox.sim.result import SimulationResult

GOLDEN_DIR = Path(__file__).resolve().parents[1] / "tests" / "data" / "golden"
MAKE_GOLDEN = GOLDEN_DIR.parent / "make_golden.py"
QUANTITIES = {"inputs": ("u", "ω"), "states": ("x", "y", "ψ"), "current": ("V_x", "V_y")}
FIELDS = {"states": "states", "inputs": "inputs", "current": "current_true"}


def recorded_runs() -> dict[str, tuple[str, str, float]]:
    """Every golden entry's key → (solver, estimator, duration), from the recording
    script's own run lists (``tests/data/make_golden.py``), not restated here."""
    spec = importlib.util.spec_from_file_location("make_golden", MAKE_GOLDEN)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = {}
    for solver, duration in module.RUNS:
        for estimator in ("truth", "kalman") if solver == "smc-pso" else ("truth",):
            out[f"{solver}_{estimator}"] = (solver, estimator, duration)
    for solver, duration in module.CORNER_RUNS:
        out[f"{solver}_truth_corner"] = (solver, "truth", duration)
    return out


def entry_run(key: str) -> Callable[[], SimulationResult]:
    """The run of golden entry ``key`` (``<solver>_<estimator>[_corner]``, seed 3)."""
    solver, estimator, duration = recorded_runs()[key]

    def run() -> SimulationResult:
        scenario = load_scenario("paper-square", duration=duration)
        return simulate(scenario, solver=solver, estimator=estimator, seed=3)

    return run


def ulps(a: float, b: float) -> float:
    """|a − b| in units of the last place of b."""
    return float(abs(a - b) / np.spacing(abs(b) + np.finfo(float).tiny))


def first_difference(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> str:
    """The first differing quantity in time order (inputs of step k before states of
    k + 1), or ``"identical"``."""
    candidates = []
    for field, names in QUANTITIES.items():
        d = np.argwhere(got[field] != want[field])
        if len(d):
            k, vehicle, q = (int(i) for i in d[0])
            # the input of step k acts before the state of sample k + 1 exists
            order = k + (0.5 if field != "inputs" else 0.0)
            a, b = float(got[field][k, vehicle, q]), float(want[field][k, vehicle, q])
            text = (
                f"{field} {names[q]} of vehicle {vehicle + 1} at step {k}: {a!r} here, "
                f"{b!r} recorded ({ulps(a, b):.0f} ulp); max |diff| "
                f"{np.abs(got[field] - want[field]).max():.3g}"
            )
            candidates.append((order, text))
    return min(candidates)[1] if candidates else "identical"


@contextlib.contextmanager
def counted(perturbed: str | None = None) -> Iterator[Counter[str]]:
    """Replace numpy's :data:`TRANSCENDENTAL` ufuncs (as ``np.<name>``, the way the
    toolbox calls them) by wrappers that count calls and, for ``perturbed``, move every
    third float64 result by one ulp toward +∞."""
    calls: Counter[str] = Counter()
    originals = {name: getattr(np, name) for name in TRANSCENDENTAL if hasattr(np, name)}

    def wrapper(name: str, ufunc: np.ufunc) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            calls[name] += 1
            out = ufunc(*args, **kwargs)
            if name != perturbed:
                return out
            array = np.asarray(out)
            if array.dtype != np.float64:
                return out
            flat = array.reshape(-1).copy()
            flat[::3] = np.nextafter(flat[::3], np.inf)
            moved = flat.reshape(array.shape)
            return moved if isinstance(out, np.ndarray) else np.float64(moved[()])

        return call

    try:
        for name, ufunc in originals.items():
            setattr(np, name, wrapper(name, ufunc))
        yield calls
    finally:
        for name, ufunc in originals.items():
            setattr(np, name, ufunc)


def arrays_of(run: SimulationResult) -> dict[str, np.ndarray]:
    return {field: getattr(run, attribute) for field, attribute in FIELDS.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("entries", nargs="*", help="golden entries (default: all)")
    parser.add_argument("--golden", type=Path, action="append", help="a recording (repeatable)")
    parser.add_argument("--perturb", action="store_true", help="the one-ulp intervention")
    args = parser.parse_args(argv)
    files = args.golden or sorted(GOLDEN_DIR.glob("*.npz"))
    if not files:
        parser.error(f"no recordings in {GOLDEN_DIR}")
    here = float_signature()
    recordings = {}
    for path in files:
        with np.load(path) as golden:
            recordings[path.name] = (
                {key: golden[key] for key in golden.files if key != "meta"},
                json.loads(str(golden["meta"])),
            )
    keys = sorted({k.rsplit("_", 1)[0] for arrays, _ in recordings.values() for k in arrays})
    unknown = set(args.entries) - set(keys)
    if unknown:
        parser.error(f"unknown entries {sorted(unknown)}; known: {', '.join(keys)}")
    dispatch = here["numpy_dispatch"]
    for name, (_, meta) in recordings.items():
        differences = signature_differences(meta.get("signature", {}), here)
        print(f"{name}: {len(differences)} signature fields differ from this machine")
        for line in differences:
            print(f"  {line}")
    for key in args.entries or keys:
        with counted() as calls:
            run = entry_run(key)()
        got = arrays_of(run)
        print(f"\n{key}")
        for name, (arrays, _) in recordings.items():
            want = {field: arrays[f"{key}_{field}"] for field in FIELDS}
            print(f"  against {name}: {first_difference(got, want)}")
        used = ", ".join(f"{n} ×{c} ({dispatch.get(n, 'no SIMD loop')})" for n, c in calls.items())
        print(f"  numpy transcendentals called: {used or 'none'}")
        if args.perturb:
            for name in sorted(calls):
                with counted(perturbed=name):
                    moved = arrays_of(entry_run(key)())
                print(f"  {name} moved by one ulp: {first_difference(moved, got)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
