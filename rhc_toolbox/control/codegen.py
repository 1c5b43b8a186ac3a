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
``~/.cache/rhc_toolbox``), one folder per key holding ``lib<name>.so`` and its source
``<name>.c``.

Cache writes are atomic: the source and the library are written under temporary names
(``.tmp-*``) in the key's folder and renamed into place only when the compiler has
succeeded, the source first and the library last, so a library under its final name is
always complete and concurrent processes can share the cache. The temporaries are
removed on any exception, Ctrl-C included; those of a killed process are swept at the
next compile once they are an hour old (:data:`STALE_SECONDS`).

A compile that misses the cache and is estimated to take longer than
:data:`NOTICE_SECONDS` (:func:`estimated_compile_seconds`, from the size of the
generated source) is announced with one line on stderr, ``rhc-toolbox: compiling
<what> (first use of this problem size, about N s)``.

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
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

CFLAGS = ("-O3", "-fno-math-errno", "-ffp-contract=off", "-fPIC", "-shared")
NATIVE = ("-march=native",)  # tried first; dropped if the compiler rejects it

TEMPORARY_PREFIX = ".tmp-"
"""Start of the name of every file written to the cache before it is complete."""

STALE_SECONDS = 3600.0
"""Age (s) after which a temporary left in the cache (by a killed process) is removed at
the next compile; no compile within the size limits takes nearly as long, so a live
compile's temporaries are never touched."""

NOTICE_SECONDS = 3.0
"""A compile estimated to take longer than this (s) is announced on stderr."""

COMPILE_SECONDS_PER_MB = 29.2
COMPILE_EXPONENT = 1.43
"""The fit t ≈ 29.2 s · S^1.43 (S: MB of generated C) of the compiler's wall time (see
:func:`estimated_compile_seconds`)."""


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


def estimated_compile_seconds(source_bytes: int) -> float:
    """Estimated wall time (s) of one compile of ``source_bytes`` of generated C.

    A least-squares fit in log–log of gcc 12.2's wall time with :data:`CFLAGS` and
    ``-march=native`` on eleven of the toolbox's generated sources (pso and smc-pso,
    M = 10–200, N = 4–64; ``/usr/bin/time gcc -O3 ... lib.c -o lib.so``, one at a time,
    on a 2-core machine shared with other jobs, load 1.1–2.1): t = 29.2 s · S^1.43 with S
    in MB. Measured (MB: s) 0.08: 0.9, 0.19: 3.2, 0.29: 4.5, 0.41: 8.4, 0.54: 10.2, 0.60:
    13.7, 0.83: 22.0, 1.11: 27.9, 1.12: 34.3, 1.62: 49.4, 2.18: 133; the fit is within a
    factor 1.5 of each (0.8–1.5×), gcc's redundancy elimination growing faster than the
    size on the 64-vehicle problems (the 2.18 MB one). Time grows faster than size, so
    gcc's memory does too (1.5 GB at 1.62 MB, 3.1 GB at 2.18 MB). Other machines and
    compilers differ: the estimate is only said as "about N s".
    """
    megabytes = source_bytes / 1e6
    return float(COMPILE_SECONDS_PER_MB * megabytes**COMPILE_EXPONENT)


def compile_library(
    functions: Sequence[ca.Function], name: str, extra_source: str = "", what: str = ""
) -> CompiledLibrary | None:
    """Compile ``functions`` (plus ``extra_source``) to a cached shared library.

    Parameters
    ----------
    functions
        The CasADi Functions to generate C for.
    name
        The library's name (``lib<name>.so``) and the prefix of its generated code.
    extra_source
        Hand-written C appended to the generated code.
    what
        What is compiled, for the notice of a long compile (default: ``name``).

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
    announced = False
    for flags in ((*CFLAGS, *NATIVE, *extra), (*CFLAGS, *extra)):
        command = (compiler, *flags)
        folder = cache_dir() / _cache_key(source, command)
        target = folder / f"lib{name}.so"
        if target.exists():
            return CompiledLibrary(target)
        if not announced:
            announced = True
            _announce(what or name, len(source.encode()))
        if _compile(source, name, command, folder, errors):
            return CompiledLibrary(target)
    warnings.warn(
        f"compiling {name} failed ({errors[-1][:200]}): using the CasADi virtual machine",
        CompilerMissingWarning,
        stacklevel=2,
    )
    return None


def _cache_key(source: str, command: tuple[str, ...]) -> str:
    """The cache folder's name of ``source`` compiled with ``command``."""
    key = "\0".join([source, " ".join(command), ca.CasadiMeta.version(), cpu_signature()])
    return hashlib.sha256(key.encode()).hexdigest()[:24]


def _announce(what: str, source_bytes: int) -> None:
    """One line on stderr before a compile estimated to take over :data:`NOTICE_SECONDS`."""
    seconds = estimated_compile_seconds(source_bytes)
    if seconds > NOTICE_SECONDS:
        about = f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"
        print(
            f"rhc-toolbox: compiling {what} (first use of this problem size, about {about})",
            file=sys.stderr,
            flush=True,
        )


def sweep_stale_temporaries(root: Path, older_than: float = STALE_SECONDS) -> list[Path]:
    """Remove the temporaries (``.tmp-*``) in the cache folders below ``root`` that are
    older than ``older_than`` seconds, the leftovers of killed compiles.

    Also removes what interrupted compiles of earlier versions left: ``.lib*.so``
    temporaries and sources without their library, of the same age.

    Returns
    -------
    list of Path
        The files removed.
    """
    if not root.is_dir():
        return []
    now = time.time()
    removed: list[Path] = []
    for path in root.glob("*/*"):
        orphan_source = path.suffix == ".c" and not (path.parent / f"lib{path.stem}.so").exists()
        leftover = path.name.startswith((TEMPORARY_PREFIX, ".lib")) or orphan_source
        try:
            if leftover and path.is_file() and now - path.stat().st_mtime > older_than:
                path.unlink()
                removed.append(path)
        except FileNotFoundError:  # removed meanwhile by another process
            continue
    return removed


def _compile(
    source: str, name: str, command: tuple[str, ...], folder: Path, errors: list[str]
) -> bool:
    """Compile ``source`` with one command line into ``folder`` (atomically): True when
    ``folder/lib<name>.so`` is in place; the compiler's error is appended to ``errors``."""
    folder.mkdir(parents=True, exist_ok=True)
    sweep_stale_temporaries(folder.parent)
    temporaries: list[str] = []
    try:
        fd, c_tmp = tempfile.mkstemp(prefix=f"{TEMPORARY_PREFIX}{name}.", suffix=".c", dir=folder)
        temporaries.append(c_tmp)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(source)
        fd, so_tmp = tempfile.mkstemp(
            prefix=f"{TEMPORARY_PREFIX}lib{name}.", suffix=".so", dir=folder
        )
        temporaries.append(so_tmp)
        os.close(fd)
        proc = subprocess.run(
            [*command, c_tmp, "-o", so_tmp, "-lm"], capture_output=True, text=True, check=False
        )
        if proc.returncode != 0:
            errors.append(proc.stderr.strip() or f"{command[0]} exited with {proc.returncode}")
            return False
        os.replace(c_tmp, folder / f"{name}.c")
        os.replace(so_tmp, folder / f"lib{name}.so")  # last: a library in place is complete
        return True
    finally:
        for path in temporaries:
            Path(path).unlink(missing_ok=True)
