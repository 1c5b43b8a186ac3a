"""Load-time checks of a scenario that need the world's maths (DESIGN.md §4).

A corner radius must fit the reference's segments (:mod:`rhc_toolbox.world.geometry`),
the current must leave the vehicles headway (its peak speed below u_max), and a grid
file must be readable and cover the region the vehicles use without NaN
(:mod:`rhc_toolbox.world.gridfile`). :func:`check_world` runs them all; the loader calls
it after the structural parse (:func:`rhc_toolbox.config.parse.parse_scenario`).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.convert import check
from rhc_toolbox.config.scenario import GridConfig, Scenario
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.world import geometry, gridfile


def check_world(s: Scenario) -> Scenario:
    """Run the world's checks on a parsed scenario and return it unchanged.

    Raises
    ------
    ScenarioError
        Naming the field: ``reference.corner_radius`` when its arcs do not fit a
        segment, the current's field when it leaves no headway or a grid file does not
        cover the used region, ``forecast.kind`` or ``forecast.grid`` likewise.
    """
    largest = geometry.max_corner_radius(s.reference.waypoints)
    radius = s.reference.corner_radius
    check(
        0 <= radius <= largest,
        "reference.corner_radius",
        f"must be in [0, {largest:.6g}] m, the largest radius whose arcs fit every "
        f"segment (got {radius})",
    )
    check_current(s)
    check_forecast(s)
    return s


def current_region(s: Scenario, margin: float) -> tuple[float, float, float, float]:
    """The region [x0, y0, x1, y1] the vehicles use, for a current field's checks.

    The bounding box of the reference waypoints and the initial positions, grown on
    every side by the largest formation offset |p_j| (any pattern) plus ``margin`` (m).
    """
    points = [*s.reference.waypoints, *((x, y) for x, y, _ in s.vehicles.initial)]
    offsets = [math.hypot(*p) for pattern in s.formation.patterns.values() for p in pattern]
    grow = max(offsets, default=0.0) + margin
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    return min(xs) - grow, min(ys) - grow, max(xs) + grow, max(ys) + grow


def check_current(s: Scenario) -> None:
    """The current kind's peak speed must leave the vehicles headway; a grid file must
    be readable and cover the used region without NaN."""
    c, u_max = s.current, s.vehicles.u_max
    if c.kind == "gauss-markov":
        top = current_peak_speed(s)
        _check_headway(
            top,
            u_max,
            "current.speed",
            f"the band's top speed speed·(1 + speed_spread) = {top:g} m/s",
            f": speed must be < {u_max / (1 + c.speed_spread):.6g} m/s",
        )
    elif c.double_gyre is not None:
        gyre = c.double_gyre
        peak = gyre.peak_speed
        _check_headway(
            peak,
            u_max,
            "current.double_gyre.amplitude",
            f"the gyre's peak speed bound U·√(1 + ((2(y1 − y0)/(x1 − x0))(1 + 2ε))²) = "
            f"{peak:g} m/s",
            f": amplitude must be < {gyre.amplitude * u_max / peak:.6g} m/s",
        )
    elif c.vortex is not None:
        peak = c.vortex.peak_speed
        _check_headway(
            peak,
            u_max,
            "current.vortex.circulation",
            f"the peak speed |drift| + 0.6382·Γ/(2π r_c) = {peak:g} m/s",
        )
    elif c.grid is not None:
        _check_grid(s, c.grid)


def check_forecast(s: Scenario) -> None:
    """A ``truth`` forecast needs a field to forecast (not the per-vehicle Gauss–Markov
    current); a forecast grid is checked like the current's (coverage, times, NaN)."""
    f = s.forecast
    check(
        f.kind != "truth" or s.current.kind != "gauss-markov",
        "forecast.kind",
        "'truth' forecasts the scenario's current field, but current.kind = 'gauss-markov' "
        "is a per-vehicle random process with no field to forecast; use a field kind "
        "(double-gyre, vortex, grid) under [current] or a forecast field of its own",
    )
    if f.grid is not None:
        _check_grid(s, f.grid, "forecast")


def _check_headway(peak: float, u_max: float, field: str, what: str, fix: str = "") -> None:
    """The current's peak speed (``what`` names it with its value) must be below u_max,
    or the vehicles cannot make headway; ``fix`` ends the message (the bound to meet)."""
    check(
        peak < u_max,
        field,
        f"{what} must be below vehicles.u_max = {u_max:g} m/s, or the vehicles cannot make "
        f"headway{fix}",
    )


def _used_nodes(
    data: gridfile.GridData, region: tuple[float, float, float, float]
) -> tuple[slice, slice]:
    """(y, x) index slices of the grid nodes of every cell that meets ``region``."""
    x0, y0, x1, y1 = region

    def nodes(c: npt.NDArray[np.float64], lo: float, hi: float) -> slice:
        first = max(int(np.searchsorted(c, lo, "right")) - 1, 0)
        return slice(first, int(np.searchsorted(c, hi, "left")) + 1)

    return nodes(data.y, y0, y1), nodes(data.x, x0, x1)


def _check_grid(s: Scenario, grid: GridConfig, table: str = "current") -> None:
    """``table``'s grid (``current`` or ``forecast``) must be readable, cover the used
    region and the run's times without NaN; a current grid must leave headway too."""
    try:
        data = gridfile.read_grid(grid.file)
    except ScenarioError as error:  # read_grid names current.grid.file
        if table == "current":
            raise
        raise ScenarioError(f"{table}.grid.file", error.message) from None
    field = f"{table}.grid.file"
    x0, y0, x1, y1 = current_region(s, grid.margin)
    gx0, gy0, gx1, gy1 = data.extent
    region = (
        f"the used region x ∈ [{x0:g}, {x1:g}] m, y ∈ [{y0:g}, {y1:g}] m (waypoints and "
        f"initial positions grown by the largest formation offset plus "
        f"{table}.grid.margin = {grid.margin:g} m)"
    )
    check(
        gx0 <= x0 and gy0 <= y0 and gx1 >= x1 and gy1 >= y1,
        field,
        f"{grid.file}: the grid covers x ∈ [{gx0:g}, {gx1:g}] m, y ∈ [{gy0:g}, {gy1:g}] m "
        f"but must cover {region}",
    )
    t = data.t
    check(
        grid.edge == "clamp" or t.size == 1 or (t[0] <= 0.0 and t[-1] >= s.duration),
        field,
        f"{grid.file}: the grid's times t ∈ [{t[0]:g}, {t[-1]:g}] s must cover the run "
        f"[0, {s.duration:g}] s (or set {table}.grid.edge = 'clamp' to hold the edge values)",
    )
    iy, ix = _used_nodes(data, (x0, y0, x1, y1))
    for name in gridfile.COMPONENTS:
        values = getattr(data, name)[:, iy, ix]
        bad = ~np.isfinite(values)
        if bad.any():
            k, j, i = (int(a[0]) for a in np.nonzero(bad))
            raise ScenarioError(
                field,
                f"{grid.file}: {name} is not finite (NaN) at x = {data.x[ix][i]:g} m, "
                f"y = {data.y[iy][j]:g} m, t = {t[k]:g} s, inside {region}",
            )
    if table != "current":
        return
    peak = current_peak_speed(s)  # every node of the used region is finite here
    _check_headway(
        peak,
        s.vehicles.u_max,
        field,
        f"{grid.file}: the grid's peak speed in the used region, {peak:g} m/s,",
    )


def current_peak_speed(s: Scenario) -> float:
    """The largest true current speed the scenario's field can give (m/s): the band's top
    for gauss-markov, the analytic bound of the other kinds, the grid's largest speed
    in the used region (:func:`current_region`)."""
    c = s.current
    if c.double_gyre is not None:
        return c.double_gyre.peak_speed
    if c.vortex is not None:
        return c.vortex.peak_speed
    if c.grid is not None:
        data = gridfile.read_grid(c.grid.file)
        iy, ix = _used_nodes(data, current_region(s, c.grid.margin))
        return float(np.nanmax(np.hypot(data.u[:, iy, ix], data.v[:, iy, ix])))
    return c.speed * (1 + c.speed_spread)
