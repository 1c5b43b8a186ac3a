"""Record short paper-scenario runs (seed 3) as reference for bit-for-bit checks.

One file per machine signature (issue 32): ``tests/data/golden/<signature id>.npz``,
where the signature (:func:`rhc_toolbox.control.machine.float_signature`) is what the
last bits depend on besides the code: numpy's SIMD loops for the transcendental
functions, the CPU features, the C library, the BLAS kernels, the compiler and its
flags, the versions. Without ``--out`` a recording goes to this machine's file; the
tests compare bit for bit with the file whose signature is this machine's, and every
run that does not amplify rounding (ipopt) with every file within a stated tolerance.
``x86_64-X86_V4-*.npz`` is the Intel Xeon (AVX-512) recording below, its signature
written after the fact (issue 32: that machine was not at hand; its BLAS kernel is
``unknown``, so it is never taken for this machine's); ``x86_64-X86_V3-*.npz`` was
recorded on the 2-core AMD EPYC (AVX2, no AVX-512) with the code of issue 32.

The history of the Intel recording:

pso and ipopt entries are as they were at d315119; the smc-pso entries were
re-recorded when the SMC initialisation moved into the compiled driver (issue 14: new
random streams), and the rhpso entries when the compiled swarms began to rank
particles with the lane code of rhc_toolbox.control.simd (its sin/cos differ from the C
library's in the last bit now and then; pso and smc-pso stayed bit for bit). These are
the reference for the bit-for-bit checks of tests/test_golden.py. Run from the project
root: ``python tests/data/make_golden.py [SOLVER ...]``; with solver names, only their
entries are re-recorded and the others are kept from the existing file (refused when
the file's provenance differs from this environment's: then re-record every entry).
Re-record only when a change is meant to move results, and say so in the commit.

Provenance: the entry ``meta`` is a JSON object with the ``casadi`` and ``numpy``
versions, ``compiled`` (whether the swarm backends ran generated C: a C compiler was
found, see rhc_toolbox.control.codegen.find_compiler, and their library built) and
``compiled_solvers`` (the recorded solvers whose solves ran compiled C; ipopt runs on
the CasADi virtual machine either way). The CasADi virtual machine differs from the
compiled C in the last bits, and a PSO run diverges from there.

The meta was added after the fact (issue 19), with ``--meta-only``, to entries recorded
with casadi 3.8.2 and numpy 2.4.6 and compiled swarms (gcc): that step rewrote the file
with every recorded array unchanged (checked with ``np.array_equal``; this environment
reproduces every entry bit for bit).

The ``_corner`` entries (50 s, past the first corner at 40 s, every backend with the
truth estimator) were added in issue 19 from runs of the code *before* the move into
subpackages (commit 78b779d, same versions, compiled swarms); the moved code reproduces
them bit for bit.

Re-recording says what changed and why (issue 26): every write (a re-recording or
``--meta-only``) needs ``--why "<reason>"`` and is refused without one (exit code 2,
nothing run, nothing written). Before overwriting, it prints per entry whether its
arrays are new, removed, unchanged, or changed and by how much (the largest absolute
difference and how many elements differ) against the old file, and it appends the reason,
the date and the changed entries to the ``history`` list of the file's meta. ``--out
PATH`` writes (and compares against) another file than this machine's.
Example: ``python tests/data/make_golden.py smc-pso --why "issue 14: Alg. 2 in C, new
random stream"``.
"""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path
from typing import Any

import casadi
import numpy as np
import numpy.typing as npt

from rhc_toolbox import load_scenario
from rhc_toolbox import solvers as backends
from rhc_toolbox.control.machine import float_signature, signature_id
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.sim.loop import simulate

RUNS = [("pso", 20.0), ("rhpso", 20.0), ("smc-pso", 20.0), ("ipopt", 8.0)]
CORNER_RUNS = [("pso", 50.0), ("rhpso", 50.0), ("smc-pso", 50.0), ("ipopt", 50.0)]
"""Runs past the first corner (40 s), truth estimator, keys ``<solver>_truth_corner``."""
GOLDEN_DIR = Path("tests/data/golden")
"""The recordings, one ``<signature id>.npz`` per machine signature."""
META = "meta"
PROVENANCE = ("casadi", "numpy", "compiled", "compiled_solvers", "signature")
"""The meta keys that describe the environment (the rest is the file's history)."""


def machine_path() -> Path:
    """This machine's recording: ``tests/data/golden/<signature id>.npz``."""
    return GOLDEN_DIR / f"{signature_id(float_signature())}.npz"


def provenance() -> dict[str, object]:
    """casadi and numpy versions, which of the recorded solvers run compiled C here, and
    this machine's float signature."""
    problem = RHCProblem.from_scenario(load_scenario("paper-square"))
    compiled = [
        name for name, _ in RUNS if getattr(backends.make(name, problem), "compiled", False)
    ]
    return {
        "casadi": str(casadi.CasadiMeta.version()),
        "numpy": np.__version__,
        "compiled": bool(compiled),
        "compiled_solvers": compiled,
        "signature": float_signature(),
    }


def load(path: Path) -> dict[str, npt.NDArray[np.float64]]:
    """The recorded arrays of ``path`` (without the meta)."""
    with np.load(path) as kept:
        return {key: kept[key] for key in kept.files if key != META}


def recorded_meta(path: Path) -> dict[str, object] | None:
    """The meta of ``path``, or None when it has none."""
    with np.load(path) as kept:
        return json.loads(str(kept[META])) if META in kept.files else None


def save(path: Path, arrays: dict[str, npt.NDArray[np.float64]], meta: dict[str, object]) -> None:
    """Write the arrays and the meta (a JSON string) to ``path``."""
    payload: dict[str, Any] = {**arrays, META: np.array(json.dumps(meta, sort_keys=True))}
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **payload)


def record(only: set[str], path: Path) -> dict[str, npt.NDArray[np.float64]]:
    """The arrays of every entry, re-recording the runs of the ``only`` solvers (all if
    empty) and keeping the others from the existing file ``path``."""
    out = load(path) if only else {}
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
    for name, duration in CORNER_RUNS:
        if only and name not in only:
            continue
        scenario = load_scenario("paper-square", duration=duration)
        r = simulate(scenario, solver=name, estimator="truth", seed=3)
        key = f"{name}_truth_corner"
        out[key + "_states"] = r.states
        out[key + "_inputs"] = r.inputs
        out[key + "_current"] = r.current_true
    return out


def describe_changes(
    old: dict[str, npt.NDArray[np.float64]], new: dict[str, npt.NDArray[np.float64]]
) -> tuple[list[str], list[str]]:
    """What re-recording changes, per entry: (printable lines, keys that are new, removed
    or changed). A changed array is reported with its largest absolute difference and
    the number of elements that differ (NaN equal to NaN); a shape change as such."""
    lines: list[str] = []
    changed: list[str] = []
    for key in sorted(set(old) | set(new)):
        if key not in old:
            lines.append(f"{key}: new {new[key].shape}")
        elif key not in new:
            lines.append(f"{key}: removed")
        elif old[key].shape != new[key].shape:
            lines.append(f"{key}: shape {old[key].shape} -> {new[key].shape}")
        else:
            a, b = np.asarray(old[key], dtype=float), np.asarray(new[key], dtype=float)
            differ = ~((a == b) | (np.isnan(a) & np.isnan(b)))
            if not differ.any():
                lines.append(f"{key}: unchanged")
                continue
            diff = np.abs(a - b)[differ]
            top = float(np.nanmax(diff)) if np.isfinite(diff).any() else float("nan")
            lines.append(
                f"{key}: changed, max |diff| = {top:.3g} ({int(differ.sum())} of {a.size} elements)"
            )
        changed.append(key)
    return lines, changed


def history_entry(why: str, changed: list[str]) -> dict[str, object]:
    """The record of one write: today's date (UTC), the reason and the changed keys."""
    date = datetime.datetime.now(datetime.UTC).date().isoformat()
    return {"date": date, "why": why, "changed": changed}


def write(path: Path, out: dict[str, npt.NDArray[np.float64]], meta: dict[str, object],
          why: str) -> None:  # fmt: skip
    """Print what changes against the file at ``path`` (if any), then write ``out`` with
    ``meta`` and the history, the reason of this write appended."""
    old = load(path) if path.exists() else {}
    old_meta = (recorded_meta(path) or {}) if path.exists() else {}
    lines, changed = describe_changes(old, out)
    print("\n".join(lines))
    history = list(old_meta.get("history", []))  # type: ignore[call-overload]
    history.append(history_entry(why, changed))
    save(path, out, {**meta, "history": history})
    print(f"{len(changed)} of {len(out)} arrays changed; why: {why}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solvers", nargs="*", help="re-record only these solvers' entries")
    parser.add_argument(
        "--meta-only",
        action="store_true",
        help="add this environment's provenance to the file; every recorded array is kept",
    )
    parser.add_argument(
        "--why",
        default=None,
        help="the reason for re-recording (required: recorded in the file's meta history)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the file (default: this machine's, in tests/data/golden)",
    )
    args = parser.parse_args()
    if args.why is None or not args.why.strip():
        parser.error('say why the golden runs change: --why "<reason>" (nothing was recorded)')
    why, path = args.why.strip(), args.out or machine_path()
    unknown = set(args.solvers) - {name for name, _ in RUNS}
    if unknown:
        parser.error(f"unknown solvers: {', '.join(sorted(unknown))}")
    meta = provenance()
    if args.meta_only:
        if args.solvers:
            parser.error("--meta-only takes no solver names")
        before = load(path)
        write(path, before, meta, why)
        after = load(path)
        same = sorted(before) == sorted(after) and all(
            before[k].dtype == after[k].dtype and np.array_equal(before[k], after[k])
            for k in before
        )
        if not same:
            raise SystemExit("the rewritten file's arrays differ from the recorded ones")
        print(f"{len(after)} arrays unchanged; meta: {json.dumps(meta, sort_keys=True)}")
        return
    only = set(args.solvers)
    kept = recorded_meta(path) if only else None
    if only and {k: (kept or {}).get(k) for k in PROVENANCE} != meta:
        raise SystemExit(
            f"the kept entries were recorded with {kept}, this environment is "
            f"{meta}: re-record every entry (no solver names)"
        )
    out = record(only, path)
    write(path, out, meta, why)
    print(sorted(out), json.dumps(meta, sort_keys=True))


if __name__ == "__main__":
    main()
