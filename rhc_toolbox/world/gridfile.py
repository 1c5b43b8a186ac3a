"""Reading and checking a gridded current file (``current.kind = "grid"``).

A grid file holds 1-D coordinates ``x``, ``y`` (m) and ``t`` (s from the run's start)
and the velocity components ``u``, ``v`` (m/s) shaped (t, y, x). Two formats:

- ``.npz`` (numpy): arrays named ``x``, ``y``, ``t``, ``u``, ``v``;
- netCDF (``.nc``): variables ``u``, ``v`` with dimensions ``(t, y, x)`` and coordinate
  variables ``x``, ``y``, ``t``, read through xarray (the ``fields`` extra:
  ``pip install "rhc-toolbox[fields]"``). netCDF3 files need nothing more (xarray's
  scipy engine reads them); netCDF4/HDF5 files need the ``netCDF4`` or ``h5netcdf``
  package as well.

Every problem with a file is one :class:`~rhc_toolbox.errors.ScenarioError` line naming
``current.grid.file``, the file and what is wrong.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.errors import ScenarioError

FloatArray = npt.NDArray[np.float64]

FIELD = "current.grid.file"
COORDS = ("x", "y", "t")
COMPONENTS = ("u", "v")
MAX_GRID_SPEED = 100.0
"""m/s: the largest current component a grid file may hold (NaN aside, for land). The
fastest ocean and tidal currents reach a few m/s; no field in m/s comes near 100, while
±1e300 (which ended in numerical errors mid-run) or most fields written in cm/s do not
pass."""


@dataclass(frozen=True, eq=False)
class GridData:
    """A checked grid: strictly increasing coordinates, u and v shaped (t, y, x).

    NaN values are allowed here (land, say); the scenario check rejects NaN inside
    the region the vehicles use (:func:`rhc_toolbox.world.checks.current_region`).
    """

    x: FloatArray
    y: FloatArray
    t: FloatArray
    u: FloatArray
    v: FloatArray

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """[x0, y0, x1, y1] covered by the grid (m)."""
        return float(self.x[0]), float(self.y[0]), float(self.x[-1]), float(self.y[-1])

    def describe_extent(self) -> str:
        """The extent in words, for error messages."""
        x0, y0, x1, y1 = self.extent
        return (
            f"x ∈ [{x0:g}, {x1:g}] m, y ∈ [{y0:g}, {y1:g}] m, t ∈ [{self.t[0]:g}, {self.t[-1]:g}] s"
        )


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


def _read_npz(path: Path) -> dict[str, Any]:
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [name for name in (*COORDS, *COMPONENTS) if name not in data.files]
            if missing:
                raise ScenarioError(
                    FIELD,
                    f"{path} has no array {missing[0]!r}; an .npz grid needs arrays "
                    f"x, y, t, u, v (u, v shaped (t, y, x))",
                )
            return {name: np.asarray(data[name]) for name in (*COORDS, *COMPONENTS)}
    except ScenarioError:
        raise
    except Exception as error:
        raise ScenarioError(
            FIELD, f"{path} is not a readable .npz file: {_one_line(error)}"
        ) from None


def _read_netcdf(path: Path) -> dict[str, Any]:
    try:
        import xarray as xr
    except ImportError:
        raise ScenarioError(
            FIELD,
            f"reading {path} needs xarray: pip install 'rhc-toolbox[fields]' (or use an .npz)",
        ) from None
    try:
        dataset = xr.open_dataset(path)
    except Exception as error:
        reason = _one_line(error).split(". ")[0].rstrip(".:")
        raise ScenarioError(
            FIELD,
            f"{path} is not a readable netCDF file ({reason}); netCDF4/HDF5 files need "
            f"the netCDF4 or h5netcdf package beside xarray",
        ) from None
    with dataset:
        out: dict[str, Any] = {}
        for name in (*COORDS, *COMPONENTS):
            if name not in dataset.variables:
                raise ScenarioError(
                    FIELD,
                    f"{path} has no variable {name!r}; a netCDF grid needs variables u, v "
                    f"with dimensions (t, y, x) and coordinates x, y, t",
                )
        for name in COMPONENTS:
            dims = tuple(str(d) for d in dataset[name].dims)
            if dims != ("t", "y", "x"):
                raise ScenarioError(
                    FIELD,
                    f"{path}: variable {name!r} has dimensions {dims}; must be ('t', 'y', 'x')",
                )
        for name in (*COORDS, *COMPONENTS):
            out[name] = np.asarray(dataset[name].values)
    return out


def read_grid(file: str) -> GridData:
    """Read and check a grid file (see the module docstring).

    Raises
    ------
    ScenarioError
        One line naming ``current.grid.file``: a missing or unreadable file, a missing
        variable, wrong dimensions or shapes, non-finite or non-increasing coordinates.
    """
    path = Path(file)
    if not path.is_file():
        raise ScenarioError(FIELD, f"no such file: {path}")
    stat = path.stat()
    return _read_checked(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=8)
def _read_checked(file: str, mtime_ns: int, size: int) -> GridData:
    """:func:`read_grid` of one version of a file (its modification time and size are
    part of the key), read once however often a scenario is validated, its stability
    checked and its field built; the arrays are read-only, as they are shared."""
    path = Path(file)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        raw = _read_npz(path)
    elif suffix in (".nc", ".nc4", ".cdf", ".netcdf"):
        raw = _read_netcdf(path)
    else:
        raise ScenarioError(FIELD, f"{path}: must be a netCDF (.nc) or numpy (.npz) file")
    arrays: dict[str, FloatArray] = {}
    for name, value in raw.items():
        if not np.issubdtype(value.dtype, np.number) or np.issubdtype(
            value.dtype, np.complexfloating
        ):
            raise ScenarioError(
                FIELD, f"{path}: {name!r} must hold real numbers (got {value.dtype})"
            )
        arrays[name] = np.asarray(value, dtype=np.float64)
    for name in COORDS:
        c = arrays[name]
        minimum = 1 if name == "t" else 2
        if c.ndim != 1 or c.size < minimum:
            raise ScenarioError(
                FIELD,
                f"{path}: coordinate {name!r} must be 1-D with at least {minimum} values "
                f"(got shape {c.shape})",
            )
        if not np.isfinite(c).all():
            raise ScenarioError(FIELD, f"{path}: coordinate {name!r} has non-finite values")
        steps = np.diff(c)
        if (steps <= 0).any():
            i = int(np.argmax(steps <= 0))
            raise ScenarioError(
                FIELD,
                f"{path}: coordinate {name!r} must be strictly increasing "
                f"({name}[{i + 1}] = {c[i + 1]:g} follows {name}[{i}] = {c[i]:g})",
            )
    shape = (arrays["t"].size, arrays["y"].size, arrays["x"].size)
    for name in COMPONENTS:
        if arrays[name].shape != shape:
            raise ScenarioError(
                FIELD,
                f"{path}: {name!r} has shape {arrays[name].shape}; must be (t, y, x) = {shape}",
            )
        speeds = np.abs(arrays[name][np.isfinite(arrays[name])])
        if speeds.size and speeds.max() > MAX_GRID_SPEED:
            raise ScenarioError(
                FIELD,
                f"{path}: {name!r} must be within ±{MAX_GRID_SPEED:g} m/s, far beyond the "
                f"fastest ocean currents (a few m/s; a field in cm/s?) "
                f"(got {speeds.max():.3g} m/s)",
            )
    for value in arrays.values():
        value.flags.writeable = False
    return GridData(**arrays)
