"""Generate C from CasADi Functions, compile it with the system compiler, cache it.

:func:`compile_library` writes the C code CasADi generates for a set of Functions
(optionally followed by hand-written C that calls them, such as the swarm driver),
compiles it into a shared library and returns a :class:`CompiledLibrary` whose
Functions load back through :func:`casadi.external`.

The cache key is the SHA-256 of the complete C source together with the compiler
command, the CasADi version and the CPU model (binaries use ``-march=native``, dropped
when the compiler rejects it). Every constant of a problem (weights, M, dt, vehicle
count, bounds) is part of the generated source, so a changed problem never reuses a
stale binary. Binaries live under ``$RHC_TOOLBOX_CACHE`` (default
``~/.cache/rhc_toolbox``); each is written to a temporary name and renamed into place,
so concurrent processes can share the cache.

Extra compiler flags may be given in ``$RHC_TOOLBOX_CFLAGS`` (part of the cache key).
When no compiler is found (``$CC``, default ``cc``/``gcc``) or compiling fails, the
function returns ``None`` after one :class:`CompilerMissingWarning`, and callers fall
back to the CasADi virtual machine.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

CFLAGS = ("-O3", "-fno-math-errno", "-ffp-contract=off", "-fPIC", "-shared")
NATIVE = ("-march=native",)  # tried first; dropped if the compiler rejects it


class CompilerMissingWarning(RuntimeWarning):
    """No working C compiler: the CasADi virtual machine is used instead."""


def cpu_signature() -> str:
    """Machine and CPU model: part of the cache key, since binaries use -march=native."""
    model = platform.processor()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            if line.startswith(("model name", "flags", "Features")):
                model += line
    return f"{platform.machine()} {model}"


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
    extra = tuple(os.environ.get("RHC_TOOLBOX_CFLAGS", "").split())
    errors: list[str] = []
    for flags in ((*CFLAGS, *NATIVE, *extra), (*CFLAGS, *extra)):
        library = _compile(source, name, (compiler, *flags), errors)
        if library is not None:
            return library
    warnings.warn(
        f"compiling {name} failed ({errors[-1][:200]}): using the CasADi virtual machine",
        CompilerMissingWarning,
        stacklevel=2,
    )
    return None


def _compile(
    source: str, name: str, command: tuple[str, ...], errors: list[str]
) -> CompiledLibrary | None:
    """Compile (or find in the cache) one library with one command line."""
    key = "\0".join([source, " ".join(command), ca.CasadiMeta.version(), cpu_signature()])
    digest = hashlib.sha256(key.encode()).hexdigest()[:24]
    folder = cache_dir() / digest
    target = folder / f"lib{name}.so"
    if target.exists():
        return CompiledLibrary(target)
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
        errors.append(proc.stderr.strip())
        return None
    os.replace(tmp, target)
    return CompiledLibrary(target)
