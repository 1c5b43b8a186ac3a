"""Generate C from CasADi Functions, compile it with the system compiler, cache it.

:func:`compile_library` writes the C code CasADi generates for a set of Functions
(optionally followed by hand-written C that calls them, such as the swarm driver),
compiles it into a shared library and returns a :class:`CompiledLibrary` whose
Functions load back through :func:`casadi.external`.

The cache key is the SHA-256 of the complete C source together with the compiler
command and the CasADi version. Every constant of a problem (weights, M, dt, vehicle
count, bounds) is part of the generated source, so a changed problem never reuses a
stale binary. Binaries live under ``$RHC_TOOLBOX_CACHE`` (default
``~/.cache/rhc_toolbox``); each is written to a temporary name and renamed into place,
so concurrent processes can share the cache.

When no compiler is found (``$CC``, default ``cc``/``gcc``) or compiling fails, the
function returns ``None`` after one :class:`CompilerMissingWarning`, and callers fall
back to the CasADi virtual machine.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

CFLAGS = ("-O3", "-fno-math-errno", "-ffp-contract=off", "-fPIC", "-shared")


class CompilerMissingWarning(RuntimeWarning):
    """No working C compiler: the CasADi virtual machine is used instead."""


def cache_dir() -> Path:
    """Folder of compiled binaries: ``$RHC_TOOLBOX_CACHE`` or ``~/.cache/rhc_toolbox``."""
    env = os.environ.get("RHC_TOOLBOX_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "rhc_toolbox"


def find_compiler() -> str | None:
    """Path of the C compiler: ``$CC`` if set (even when missing), else cc or gcc."""
    env = os.environ.get("CC")
    if env is not None:
        return shutil.which(env)
    return shutil.which("cc") or shutil.which("gcc")


class CompiledLibrary:
    """A compiled shared library of CasADi Functions (and optional extra C)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._cdll: ctypes.CDLL | None = None

    def function(self, name: str) -> ca.Function:
        """The compiled Function ``name`` as a CasADi Function."""
        return ca.external(name, str(self.path))

    @property
    def cdll(self) -> ctypes.CDLL:
        """The library loaded through ctypes, for hand-written entry points."""
        if self._cdll is None:
            self._cdll = ctypes.CDLL(str(self.path))
        return self._cdll


def generate_source(functions: Sequence[ca.Function], name: str, extra_source: str = "") -> str:
    """C source of ``functions`` (CasADi code generation) followed by ``extra_source``."""
    with tempfile.TemporaryDirectory() as tmp:
        generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for function in functions:
            generator.add(function)
        generator.generate(tmp + os.sep)
        source = (Path(tmp) / f"{name}.c").read_text(encoding="utf-8")
    return source + ("\n" + extra_source if extra_source else "")


def compile_library(
    functions: Sequence[ca.Function], name: str, extra_source: str = ""
) -> CompiledLibrary | None:
    """Compile ``functions`` (plus ``extra_source``) to a cached shared library.

    Returns
    -------
    CompiledLibrary or None
        ``None`` (with one :class:`CompilerMissingWarning`) when no compiler works.
    """
    compiler = find_compiler()
    if compiler is None:
        warnings.warn(
            "no C compiler found ($CC, cc, gcc): using the CasADi virtual machine, "
            "which is several times slower",
            CompilerMissingWarning,
            stacklevel=2,
        )
        return None
    source = generate_source(functions, name, extra_source)
    command = (compiler, *CFLAGS)
    digest = hashlib.sha256(
        "\0".join([source, " ".join(command), ca.CasadiMeta.version()]).encode()
    ).hexdigest()[:24]
    folder = cache_dir() / digest
    target = folder / f"lib{name}.so"
    if not target.exists():
        folder.mkdir(parents=True, exist_ok=True)
        c_file = folder / f"{name}.c"
        c_file.write_text(source, encoding="utf-8")
        fd, tmp = tempfile.mkstemp(prefix=f".lib{name}.", suffix=".so", dir=folder)
        os.close(fd)
        proc = subprocess.run(
            [*command, str(c_file), "-o", tmp, "-lm"], capture_output=True, text=True, check=False
        )
        if proc.returncode != 0:
            Path(tmp).unlink(missing_ok=True)
            warnings.warn(
                f"compiling {c_file} failed ({proc.stderr.strip()[:200]}): using the CasADi "
                "virtual machine",
                CompilerMissingWarning,
                stacklevel=2,
            )
            return None
        os.replace(tmp, target)
    return CompiledLibrary(target)
