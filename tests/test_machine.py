"""The float signature (rhc_toolbox.control.machine) and one machine standing in for
another through ``NPY_DISABLE_CPU_FEATURES`` (issue 32): the golden tests hold with the
CPU's widest SIMD group of numpy disabled as they do with it enabled."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy._core import _multiarray_umath as umath

from rhc_toolbox.control.machine import (
    TRANSCENDENTAL,
    UNKNOWN,
    float_signature,
    signature_differences,
    signature_id,
)
from tests.helpers import HANG_GUARD_S

ROOT = Path(__file__).parents[1]
GOLDEN_DIR = ROOT / "tests" / "data" / "golden"


def widest_group() -> str:
    """What to disable so that this machine takes another's loops: every AVX-512 group
    numpy dispatches to here (an AVX-512 machine then runs an AVX2 machine's loops), else
    X86_V3 (an AVX2 machine then runs the baseline's)."""
    found = [name for name in umath.__cpu_dispatch__ if umath.__cpu_features__.get(name)]
    wide = [name for name in found if name.startswith(("X86_V4", "AVX512"))]
    return " ".join(wide) if wide else "X86_V3"


def signature_in_subprocess(env: dict[str, str]) -> dict[str, object]:
    code = (
        "import json; from rhc_toolbox.control.machine import float_signature; "
        "print(json.dumps(float_signature()))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True,
        timeout=HANG_GUARD_S,
    )  # fmt: skip
    return dict(json.loads(proc.stdout))


def test_the_signature_reads_numpys_dispatch_and_the_libraries() -> None:
    signature = float_signature()
    info = umath.__cpu_targets_info__
    assert set(signature["numpy_dispatch"]) <= set(TRANSCENDENTAL)
    assert {"sin", "cos", "arctan2", "exp", "log"} <= set(signature["numpy_dispatch"])
    for name, loop in signature["numpy_dispatch"].items():
        loops = info[name].get("dd") or info[name]["ddd"]
        assert loop == loops["current"]
        assert loop.removeprefix("baseline(").removesuffix(")") in loops["available"]
    assert signature["numpy"] == np.__version__
    assert signature["libc"].startswith("glibc")  # this project's machines run Debian
    assert signature["blas"]["casadi"] == "CORE2"  # casadi's OpenBLAS: one target
    assert signature["compiler"]["flags"][-1 if not os.environ.get("RHC_TOOLBOX_CFLAGS") else 0]
    json.dumps(signature)  # written into files as it is


def test_differences_name_each_leaf_and_unknown_never_matches() -> None:
    here = float_signature()
    assert signature_differences(here, here) == []
    other = json.loads(json.dumps(here))
    other["blas"]["numpy"] = UNKNOWN
    other["cpu"]["AVX512F"] = not here["cpu"]["AVX512F"]
    del other["libc"]
    lines = signature_differences(other, here)
    assert lines == [
        f"blas.numpy: unknown recorded, {here['blas']['numpy']} here",
        f"cpu.AVX512F: {other['cpu']['AVX512F']} recorded, {here['cpu']['AVX512F']} here",
        f"libc: None recorded, {here['libc']} here",
    ]
    # an unknown field differs even from a machine that reports "unknown" itself
    assert signature_differences({"blas": UNKNOWN}, {"blas": UNKNOWN}) == [
        "blas: unknown recorded, unknown here"
    ]


def test_the_id_names_the_machine_and_the_widest_loop_and_hashes_the_rest() -> None:
    here = float_signature()
    name = signature_id(here)
    assert name.startswith(f"{here['machine']}-")
    wider = {**here, "numpy_dispatch": {"sin": "X86_V4", "cos": "X86_V3"}}
    assert signature_id(wider).split("-")[1] == "X86_V4"
    assert signature_id({**here, "numpy_dispatch": {"sin": "baseline(X86_V2)"}}).split("-")[1] == (
        "baseline"
    )
    assert signature_id({**here, "libc": "glibc 9.99"}) != name  # every field is hashed
    assert len(name.rsplit("-", 1)[1]) == 8


def test_disabling_the_widest_simd_group_makes_another_machines_signature() -> None:
    env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": widest_group()}
    stand_in = signature_in_subprocess(env)
    here = float_signature()
    changed = signature_differences(here, stand_in)
    assert any(line.startswith("numpy_dispatch.sin:") for line in changed), changed
    assert stand_in["numpy_dispatch"]["arctan2"] != "X86_V4"  # numpy's AVX-512 loop is off


@pytest.mark.slow
@pytest.mark.parametrize("disabled", ["", "widest"])
def test_the_golden_tests_pass_with_the_widest_simd_group_enabled_and_disabled(
    disabled: str,
) -> None:
    """The golden tests in a fresh process, with numpy's widest SIMD group disabled (one
    machine standing in for another: bit for bit applies only where a recording of the
    stand-in's signature exists) and enabled."""
    env = dict(os.environ)
    env.pop("NPY_DISABLE_CPU_FEATURES", None)
    if disabled:
        env["NPY_DISABLE_CPU_FEATURES"] = widest_group()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:randomly",
         "tests/test_golden.py"],
        capture_output=True, text=True, env=env, cwd=ROOT, check=False, timeout=HANG_GUARD_S,
    )  # fmt: skip
    tail = proc.stdout[-3000:]
    assert proc.returncode == 0, tail
    assert " passed" in tail and "failed" not in tail and "error" not in tail
