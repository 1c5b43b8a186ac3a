"""What the last bits of a run depend on: the machine signature of recorded results.

Two machines that run the same code on the same inputs agree bit for bit only where
every floating-point operation rounds the same way on both. Elementwise ``+ − × ÷`` and
``sqrt`` are IEEE-exact everywhere; what is not (issue 32, measured on an Intel Xeon
with AVX-512 against a 2-core AMD EPYC with AVX2 only):

- **numpy's SIMD dispatch.** numpy picks, at import, one of several compiled loops per
  ufunc and dtype by the CPU's features (``__cpu_targets_info__``). For float64
  ``sin``, ``cos``, ``exp``, ``log``, ``arctan2``, ``power`` and the other
  transcendental functions, the ``X86_V4`` (AVX-512) loops are numpy's own vector
  approximations, which round differently from the C library in some last bits; on a
  CPU without AVX-512 the same call runs the C library's function (measured on the AMD
  machine: ``np.sin``, ``cos``, ``exp``, ``log``, ``arctan2`` equal glibc's ``math``
  functions on 200,000 arguments; ``tanh``'s ``X86_V3`` loop does not).
  ``NPY_DISABLE_CPU_FEATURES`` (set before numpy is imported) makes one machine take
  another's loops.
- **The C library.** glibc selects its ``sin``/``exp``/… variants by FMA support.
- **BLAS.** numpy's OpenBLAS selects its kernels by CPU (``Haswell``, ``SkylakeX``, …);
  CasADi's bundled OpenBLAS (IPOPT's MUMPS) is built for one target (``CORE2``).
- **The compiler.** The generated C is compiled with ``-march=native`` and
  ``-ffp-contract=off`` (no fused multiply-adds, no reassociation); measured here, four
  targets (none, ``x86-64-v2``, ``x86-64-v3``, ``native``) give bit-identical runs, and
  the target is part of the signature all the same.

:func:`float_signature` records each of these; a recording is compared bit for bit only
where the signature it was made on equals this machine's (see ``tests/test_golden.py``
and DESIGN notes in the README), elsewhere by what does not depend on rounding.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib
import json
import os
import platform
import subprocess
from functools import cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from rhc_toolbox.control.codegen import CFLAGS, NATIVE, find_compiler

__all__ = [
    "TRANSCENDENTAL",
    "float_signature",
    "signature_differences",
    "signature_id",
]

TRANSCENDENTAL = (
    "sin",
    "cos",
    "tan",
    "arcsin",
    "arccos",
    "arctan",
    "arctan2",
    "hypot",
    "sinh",
    "cosh",
    "tanh",
    "exp",
    "exp2",
    "expm1",
    "log",
    "log2",
    "log10",
    "log1p",
    "power",
    "cbrt",
)
"""The numpy ufuncs whose float64 result may depend on the loop numpy dispatches to."""

UNKNOWN = "unknown"
"""A signature field whose value on the recording's machine is not known: never equal."""

FEATURES = ("FMA3", "AVX2", "AVX512F", "AVX512_SKX")
"""CPU features that select glibc's and OpenBLAS's variants (reported by numpy)."""


def _umath_attribute(name: str) -> Any:
    """An attribute of numpy's private ``_multiarray_umath`` (None where it has none)."""
    try:
        return getattr(importlib.import_module("numpy._core._multiarray_umath"), name, None)
    except ImportError:  # numpy < 2: the version says it all
        return None


def _numpy_dispatch() -> dict[str, str]:
    """The loop numpy runs here for each float64 function of :data:`TRANSCENDENTAL`."""
    info: dict[str, dict[str, dict[str, str]]] | None = _umath_attribute("__cpu_targets_info__")
    if info is None:
        return {}
    out: dict[str, str] = {}
    for name in TRANSCENDENTAL:
        loops = info.get(name, {})
        for signature in ("dd", "ddd"):
            if signature in loops:
                out[name] = loops[signature]["current"]
    return out


def _cpu_features() -> dict[str, bool]:
    features: dict[str, bool] | None = _umath_attribute("__cpu_features__")
    if features is None:
        return {}
    return {name: bool(features.get(name, False)) for name in FEATURES}


def _corename(library: Path, symbol: str) -> str | None:
    """OpenBLAS's kernel family in ``library`` (``None`` when it cannot be asked)."""
    try:
        function = getattr(ctypes.CDLL(str(library)), symbol)
    except (OSError, AttributeError):
        return None
    function.restype = ctypes.c_char_p
    name = function()
    return name.decode("ascii", "replace") if isinstance(name, bytes) else None


def _blas() -> dict[str, str | None]:
    numpy_libs = Path(np.__file__).parent.with_name("numpy.libs")
    numpy_core = None
    for library in sorted(numpy_libs.glob("libscipy_openblas*.so")):
        numpy_core = _corename(library, "scipy_openblas_get_corename64_") or _corename(
            library, "openblas_get_corename"
        )
    casadi_lib = Path(ca.__file__).parent / "libcasadi-tp-openblas.so.0"
    casadi_core = _corename(casadi_lib, "openblas_get_corename") if casadi_lib.exists() else None
    return {"numpy": numpy_core, "casadi": casadi_core}


def _compiler() -> dict[str, Any]:
    compiler = find_compiler()
    version = None
    if compiler is not None:
        try:
            proc = subprocess.run(
                [compiler, "--version"], capture_output=True, text=True, timeout=30, check=False
            )
            version = proc.stdout.splitlines()[0] if proc.stdout else None
        except (OSError, subprocess.TimeoutExpired):
            version = None
    extra = os.environ.get("RHC_TOOLBOX_CFLAGS", "").split()
    return {"version": version, "flags": [*CFLAGS, *NATIVE, *extra]}


@cache
def float_signature() -> dict[str, Any]:
    """Everything the last bits of a run depend on besides the code and its inputs.

    Returns
    -------
    dict
        JSON-ready: ``machine`` (``platform.machine()``), ``numpy`` and ``casadi``
        versions, ``numpy_dispatch`` (function → the loop numpy runs, e.g. ``"X86_V4"``
        or ``"baseline(X86_V2)"``), ``cpu`` (the features of :data:`FEATURES`),
        ``libc`` (name and version), ``blas`` (OpenBLAS kernel family of numpy's and of
        CasADi's library) and ``compiler`` (its ``--version`` line and the flags the
        generated C is compiled with). Computed once per process: numpy's dispatch is
        fixed at import.
    """
    libc, libc_version = platform.libc_ver()
    return {
        "machine": platform.machine(),
        "numpy": np.__version__,
        "casadi": str(ca.CasadiMeta.version()),
        "numpy_dispatch": _numpy_dispatch(),
        "cpu": _cpu_features(),
        "libc": f"{libc} {libc_version}".strip(),
        "blas": _blas(),
        "compiler": _compiler(),
    }


def signature_id(signature: dict[str, Any]) -> str:
    """A short name for ``signature``: the machine, the widest numpy loop in use and 8 hex
    digits of the SHA-256 of its JSON (e.g. ``x86_64-X86_V3-1a2b3c4d``)."""
    digest = hashlib.sha256(json.dumps(signature, sort_keys=True).encode()).hexdigest()[:8]
    loops = set(signature.get("numpy_dispatch", {}).values())
    widest = next((level for level in ("X86_V4", "X86_V3") if level in loops), "baseline")
    return f"{signature.get('machine', 'unknown')}-{widest}-{digest}"


def signature_differences(recorded: dict[str, Any], here: dict[str, Any]) -> list[str]:
    """What differs between a recording's signature and this machine's, one item per
    leaf (``"numpy_dispatch.sin: X86_V4 recorded, X86_V3 here"``); empty when equal. A
    field the recording lacks differs, and so does one it marks ``"unknown"`` (a
    signature written after the fact, where the recording's machine was not asked)."""

    def leaves(value: Any, prefix: str) -> dict[str, Any]:
        if isinstance(value, dict):
            out: dict[str, Any] = {}
            for key, item in value.items():
                out.update(leaves(item, f"{prefix}.{key}" if prefix else str(key)))
            return out
        return {prefix: value}

    a, b = leaves(recorded, ""), leaves(here, "")
    lines = []
    for key in sorted(set(a) | set(b)):
        old, new = a.get(key), b.get(key)
        if key not in a or old == UNKNOWN or old != new:
            lines.append(f"{key}: {old} recorded, {new} here")
    return lines
