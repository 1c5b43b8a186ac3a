"""Arrays and sizes checked at the boundary to hand-written C (DESIGN.md §5).

Every array the toolbox hands to compiled C through ctypes (the swarm driver, the SMC
initialisation, the lane code, the bench's limit loop) goes through this module:

- :func:`c_pointer` (or :func:`checked`) *refuses*: the argument must be an
  ``ndarray`` of the expected dtype (float64 unless stated), C-contiguous, aligned,
  writeable where the C writes into it, and of exactly the expected shape. Anything
  else is a :class:`ValueError` naming the call, the argument, what was expected and
  what was given. The ctypes fronts' own methods use it: they write into their
  arguments or run in the hot loop, so a silent copy would lose the result or the time.
- :func:`c_array` *converts* first, for the public convenience entry points (e.g.
  :meth:`~rhc_toolbox.solvers.swarm.SwarmBackend.particle_costs`): an array-like whose
  dtype casts safely to the expected one (``numpy.can_cast(…, "safe")``: booleans,
  integers, float16/32 to float64) becomes a C-contiguous array of that dtype (a copy
  where needed, e.g. for a strided view); other dtypes (complex, object, strings,
  longdouble) and every wrong shape are still a ValueError.

The sizes go to C as well: each entry point of ``swarm_driver.c`` and ``bench_limit.c``
compares the sizes it is given with those compiled into it and, on a mismatch, returns
one of the negative :data:`SIZE_STATUS` codes before touching a buffer. The codes are
defined here once and written into the C source by :func:`status_defines`;
:func:`check_status` turns a negative code into a ValueError and a positive one (a
failure inside C: allocation, a generated function) into a RuntimeError.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "SIZE_STATUS",
    "Shape",
    "c_array",
    "c_pointer",
    "check_status",
    "checked",
    "format_shape",
    "status_defines",
]

Shape = Sequence[int | None]
"""An expected shape; ``None`` stands for a dimension of any size."""

SIZE_STATUS: dict[str, tuple[int, str]] = {
    "RHC_BAD_D": (-1, "the particle length d is not the compiled n_z"),
    "RHC_BAD_NP": (-2, "the parameter vector's length is not the compiled n_p"),
    "RHC_BAD_N": (-3, "the particle count must be at least 1"),
    "RHC_BAD_L": (-4, "the generation count must not be negative"),
    "RHC_BAD_RANDOMS": (-5, "the random-number buffer does not hold L·2·n·d numbers"),
    "RHC_BAD_SMC": (-6, "the SMC sizes need candidates ≥ particles and rounds ≥ 0"),
    "RHC_BAD_SMC_RANDOMS": (-7, "an SMC random-number buffer does not have its length"),
    "RHC_BAD_K": (-8, "the vehicle count must not be negative"),
    "RHC_BAD_COUNT": (-9, "a call or repetition count is negative"),
    "RHC_BAD_LANES": (-10, "the lane loop needs the lane cost and at least RHC_W particles"),
    "RHC_BAD_HISTORY": (-11, "the history buffer does not hold L + 1 numbers per solve"),
}
"""Status codes of a size mismatch in the C entry points: macro → (code, meaning)."""


def status_defines() -> str:
    """The ``#define`` lines of :data:`SIZE_STATUS`, for the C sources."""
    return "\n".join(f"#define {name} ({code})" for name, (code, _) in SIZE_STATUS.items())


def check_status(where: str, status: int) -> None:
    """Raise for a nonzero status returned by the C entry point ``where``.

    Raises
    ------
    ValueError
        For a size mismatch (a negative :data:`SIZE_STATUS` code).
    RuntimeError
        For any other nonzero status (a failure inside C).
    """
    if status == 0:
        return
    for code, meaning in SIZE_STATUS.values():
        if status == code:
            raise ValueError(f"{where}: {meaning} (C status {status})")
    raise RuntimeError(f"{where} failed with status {status}")


def format_shape(shape: Shape) -> str:
    """``shape`` as numpy prints it, with ``any`` for a free dimension."""
    parts = ["any" if s is None else str(s) for s in shape]
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def _shape_matches(got: tuple[int, ...], shape: Shape) -> bool:
    return len(got) == len(shape) and all(
        e is None or e == g for g, e in zip(got, shape, strict=True)
    )


def checked(
    where: str,
    name: str,
    array: object,
    shape: Shape,
    dtype: npt.DTypeLike = np.float64,
    *,
    writable: bool = False,
) -> npt.NDArray[Any]:
    """``array`` itself once it is fit to cross into C, else a ValueError.

    Parameters
    ----------
    where
        The call, for the message (e.g. ``"CompiledSwarm.run"``).
    name
        The argument, for the message.
    array
        What the caller passed; never converted.
    shape
        The exact expected shape (``None``: any size in that dimension).
    dtype
        The expected dtype.
    writable
        Whether the C writes into the array.

    Raises
    ------
    ValueError
        If ``array`` is not an ``ndarray`` of ``dtype``, C-contiguous, aligned,
        (writeable,) of ``shape``.
    """
    if isinstance(array, np.ndarray):  # the fast path: a few attribute reads
        flags = array.flags
        if (
            array.dtype == dtype
            and flags.c_contiguous
            and flags.aligned
            and (flags.writeable or not writable)
            and _shape_matches(array.shape, shape)
        ):
            return array
    raise _refusal(where, name, array, shape, np.dtype(dtype), writable)


def _refusal(
    where: str, name: str, array: object, shape: Shape, want: np.dtype[Any], writable: bool
) -> ValueError:
    """The ValueError of :func:`checked` for ``array``."""
    expected = (
        f"a C-contiguous{', writeable' if writable else ''} {want} array of shape "
        f"{format_shape(shape)}"
    )
    if not isinstance(array, np.ndarray):
        return ValueError(
            f"{where}: {name}: expected {expected}, got: {type(array).__name__} (not an ndarray)"
        )
    flags = array.flags
    faults = {
        "non-contiguous": not flags.c_contiguous,
        "unaligned": not flags.aligned,
        "read-only": writable and not flags.writeable,
    }
    got = " ".join([*(word for word, fault in faults.items() if fault), str(array.dtype)])
    return ValueError(
        f"{where}: {name}: expected {expected}, got: {got}, shape {format_shape(array.shape)}"
    )


def c_pointer(
    where: str,
    name: str,
    array: object,
    shape: Shape,
    dtype: npt.DTypeLike = np.float64,
    *,
    writable: bool = False,
) -> int:
    """The address of ``array`` for a ctypes call, after :func:`checked`.

    The caller keeps ``array`` alive for the duration of the call.
    """
    return int(checked(where, name, array, shape, dtype, writable=writable).ctypes.data)


def c_array(
    where: str,
    name: str,
    value: npt.ArrayLike,
    shape: Shape,
    dtype: npt.DTypeLike = np.float64,
    *,
    copy: bool = False,
) -> npt.NDArray[Any]:
    """``value`` as a C-contiguous array of ``dtype`` and exactly ``shape``.

    The converting form for public entry points (module docstring): ``value`` is
    converted when its dtype casts safely to ``dtype`` and copied when it is not
    C-contiguous or aligned (always with ``copy``); its shape is never changed.

    Raises
    ------
    ValueError
        For a dtype that does not cast safely, a ragged sequence or a wrong shape.
    """
    want = np.dtype(dtype)
    try:
        array = np.asarray(value)
    except ValueError as error:
        raise ValueError(f"{where}: {name}: not an array ({error})") from None
    if not np.can_cast(array.dtype, want, casting="safe"):
        raise ValueError(
            f"{where}: {name}: expected {want} values (or a dtype that casts to {want} "
            f"safely), got {array.dtype}"
        )
    if not _shape_matches(array.shape, shape):
        raise ValueError(
            f"{where}: {name}: expected shape {format_shape(shape)}, got "
            f"{format_shape(array.shape)}"
        )
    converted = np.array(array, dtype=want, order="C", copy=True) if copy else array
    converted = np.require(converted, dtype=want, requirements=["C", "A"])
    return checked(where, name, converted, shape, want)
