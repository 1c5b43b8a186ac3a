"""Check that a restructuring changed no result: every bundled scenario × backend.

``python benchmarks/layout_check.py record FILE`` runs every bundled scenario with every
registered backend (seed 0, the scenario's full duration, its own estimator) and, for
the paper scenario, smc-pso with every other registered estimator, and writes each
run's ``summary.json`` content (timings left out) and a SHA-256 of each recorded array
to ``FILE`` (JSON). ``python benchmarks/layout_check.py compare FILE`` makes the same
runs again and exits 1 naming every run and entry that differs.

Record before the change, compare after it, on one machine: the file holds the float
signature of the machine that recorded it
(:func:`rhc_toolbox.control.machine.float_signature`), and ``compare`` refuses (exit
code 2, the differing fields named) a file recorded on a machine of another signature,
or one without a signature, since the swarm runs differ there in their last bits and
then by metres (issue 32). ``benchmarks/data/layout_issue19.json`` was recorded with the
code before the move into subpackages (commit 78b779d, casadi 3.8.2, numpy 2.4.6,
compiled swarms) on the Intel machine, without a signature; a full pass takes about 3.5
minutes on the project's 2-core machine (the 16-vehicle IPOPT run alone about 70 s). It
is a person's tool for restructurings, not a test: the golden tests
(``tests/test_golden.py``) guard the short runs in CI.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from rhc_toolbox import load_scenario, simulate
from rhc_toolbox.config import registry
from rhc_toolbox.control.machine import float_signature, signature_differences
from rhc_toolbox.errors import StabilityWarning
from rhc_toolbox.scenarios import bundled

TIMING = {"wall_time_s", "loop_time_s", "solve_time_ms", "solve_components_ms"}
"""Summary entries that measure time: they differ between runs, nothing else may."""
ARRAYS = ("time", "states", "inputs", "current_true", "current_estimate", "errors", "distances")


def cells() -> list[tuple[str, str, str | None]]:
    """(scenario, backend, estimator or None for the scenario's own) of every run."""
    backends = registry.names(registry.BACKENDS)
    runs: list[tuple[str, str, str | None]] = [(s, b, None) for s in bundled() for b in backends]
    default = load_scenario("paper-square").estimator.name
    runs += [
        ("paper-square", "smc-pso", e)
        for e in registry.names(registry.ESTIMATORS)
        if e != default and e != "none"
    ]
    return runs


def fingerprint(scenario: str, backend: str, estimator: str | None) -> dict[str, Any]:
    """One run's summary without timings and the SHA-256 of each recorded array."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        options = {} if estimator is None else {"estimator": estimator}
        result = simulate(load_scenario(scenario), solver=backend, seed=0, **options)
    summary = {k: v for k, v in result.summary().items() if k not in TIMING}
    arrays = {}
    for name in ARRAYS:
        array = np.ascontiguousarray(getattr(result, name))
        digest = hashlib.sha256(array.tobytes()).hexdigest()
        arrays[name] = f"{digest} {array.shape} {array.dtype}"
    return {"summary": json.loads(json.dumps(summary, default=str)), "arrays": arrays}


def run_all() -> dict[str, Any]:
    """Every cell's fingerprint by ``scenario/backend/estimator``."""
    out: dict[str, Any] = {}
    for scenario, backend, estimator in cells():
        start = time.perf_counter()
        key = f"{scenario}/{backend}/{estimator or 'default'}"
        out[key] = fingerprint(scenario, backend, estimator)
        print(f"{key}: {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
    return out


def differences(before: dict[str, Any], after: dict[str, Any]) -> list[str]:
    """Every run and entry that differs (a run present on one side only included)."""
    lines = [f"{key}: only {side}" for key, side in _one_sided(before, after)]
    for key in sorted(set(before) & set(after)):
        for part in ("summary", "arrays"):
            old, new = before[key][part], after[key][part]
            for name in sorted(set(old) | set(new)):
                if old.get(name) != new.get(name):
                    lines.append(f"{key}: {part}.{name}: {old.get(name)!r} -> {new.get(name)!r}")
    return lines


def _one_sided(before: dict[str, Any], after: dict[str, Any]) -> list[tuple[str, str]]:
    return [(k, "before") for k in sorted(set(before) - set(after))] + [
        (k, "after") for k in sorted(set(after) - set(before))
    ]


def machine_mismatch(record: dict[str, Any], here: dict[str, Any]) -> list[str]:
    """Why ``record`` cannot be compared bit for bit here: the signature fields that
    differ, or that it has none (a record of the format before issue 32); empty when
    it was made on a machine of this signature."""
    if "signature" not in record:
        return ["the record has no float signature (recorded before issue 32)"]
    return signature_differences(record["signature"], here)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("record", "compare"))
    parser.add_argument("file", type=Path)
    args = parser.parse_args(argv)
    if args.action == "record":
        record = {"signature": float_signature(), "runs": run_all()}
        args.file.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
        print(f"wrote {args.file}")
        return 0
    record = json.loads(args.file.read_text())
    mismatch = machine_mismatch(record, float_signature())
    if mismatch:
        print(
            f"layout_check: {args.file} was recorded on a machine of another float signature "
            f"({'; '.join(mismatch[:3])}{'; …' if len(mismatch) > 3 else ''}): bit-for-bit "
            "does not apply here; record it again on this machine before the change",
            file=sys.stderr,
        )
        return 2
    before = record["runs"]
    lines = differences(before, run_all())
    for line in lines:
        print(line)
    print(f"{len(before)} runs compared, {len(lines)} differences")
    return 1 if lines else 0


if __name__ == "__main__":
    sys.exit(main())
