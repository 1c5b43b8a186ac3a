"""Frozen, validated scenario dataclasses (DESIGN.md §4 and §6).

A :class:`Scenario` is pure data: every number of the paper scenario is a field here,
nothing is a constant in code. Each table checks its own fields here; the checks across
tables are in :mod:`rhc_toolbox.config.parse`, and those that need the world's maths (a
corner radius that fits, headway against the current, a grid file's coverage) in
:mod:`rhc_toolbox.world.checks`. Build one with :func:`rhc_toolbox.load_scenario`, which
runs them all at load time.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import types
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Self

from rhc_toolbox.config import registry
from rhc_toolbox.config.convert import check, field_values, to_plain
from rhc_toolbox.config.registry import Spec
from rhc_toolbox.errors import ScenarioError

Vec2 = tuple[float, float]
Pose = tuple[float, float, float]

MAX_VEHICLES = 64
"""The most vehicles a scenario may have (``vehicles.initial``, ``vehicles.count``).

Every vehicle solves a problem whose collision terms hold the N − 1 others, so the
generated C grows with N and a step's work with N² (N solves of N − 1 collision terms;
the record's pairwise distances). Measured for smc-pso at M = 10 (gcc 12, 2 shared
cores): 0.19 MB of C and 3.2 s of gcc at N = 4, 0.60 MB and 14 s at 16, 1.12 MB and 34 s
at 32, 2.18 MB, 133 s and 3.1 GB of compiler memory at 64. 64 is 16 times the paper's
fleet and 4 times the largest bundled one (``swarm16-gyre``); 200 vehicles would be
≈ 7 MB of C, ≈ 8 min by the fit of
:func:`rhc_toolbox.control.codegen.estimated_compile_seconds` (which underestimates the
many-vehicle sources by up to 1.5 times). The horizon is limited jointly with it
(:data:`rhc_toolbox.config.parse.PROBLEM_SIZE_LIMIT`).
"""

MAX_HORIZON = 100
"""The longest prediction horizon M (``controller.horizon``; the paper's is 10).

At δt = 0.2 s, 100 steps predict 20 s ahead, 10 m of the paper's 0.5 m/s path, and give
2M = 200 decision variables, far more than a swarm of tens of particles can search. The
generated C grows linearly with M (smc-pso, 4 vehicles: 0.19 MB at M = 10, 0.83 MB at
50, 1.62 MB at 100; gcc 3.2 s, 22 s and 49 s, 1.5 GB of compiler memory at 100);
``horizon = 500`` is 8.7 MB, ≈ 11 min by the fit of
:func:`rhc_toolbox.control.codegen.estimated_compile_seconds`. Limited jointly with the
vehicle count too (:data:`rhc_toolbox.config.parse.PROBLEM_SIZE_LIMIT`).
"""


@dataclass(frozen=True)
class VehiclesConfig:
    """Vehicle fleet: radius ρ, input bounds (Eq. 12b–c) and initial poses η_j(0)."""

    radius: float
    u_min: float
    u_max: float
    omega_max: float
    initial: tuple[Pose, ...]

    def __post_init__(self) -> None:
        check(self.radius > 0, "radius", f"must be > 0 m (got {self.radius})")
        check(self.u_min >= 0, "u_min", f"must be ≥ 0 m/s (Eq. 12b) (got {self.u_min})")
        check(
            self.u_max > self.u_min,
            "u_max",
            f"must be > u_min = {self.u_min} m/s (got {self.u_max})",
        )
        check(self.omega_max > 0, "omega_max", f"must be > 0 rad/s (got {self.omega_max})")
        check(
            1 <= len(self.initial) <= MAX_VEHICLES,
            "initial",
            f"must list 1..{MAX_VEHICLES} vehicle poses, one per vehicle (got {len(self.initial)})",
        )

    @property
    def count(self) -> int:
        """Number of vehicles N."""
        return len(self.initial)


@dataclass(frozen=True)
class ReferenceConfig:
    """Reference path η_r(t): a polyline through ``waypoints`` at constant ``speed``.

    ``corner_radius`` (m, default 0: sharp corners, as in the paper) turns every corner
    into a circular arc of that radius tangent to both segments, traversed at the path
    speed; it must fit the segments (checked at load time by
    :func:`rhc_toolbox.world.checks.check_world`).
    """

    kind: str
    waypoints: tuple[Vec2, ...]
    speed: float
    corner_radius: float = 0.0

    def __post_init__(self) -> None:
        check(self.kind == "polyline", "kind", f"must be 'polyline' (got {self.kind!r})")
        check(len(self.waypoints) >= 2, "waypoints", "must hold at least 2 points")
        check(self.speed > 0, "speed", f"must be > 0 m/s (got {self.speed})")
        for i, (a, b) in enumerate(zip(self.waypoints[:-1], self.waypoints[1:], strict=True)):
            check(
                math.hypot(b[0] - a[0], b[1] - a[1]) > 0,
                f"waypoints[{i + 1}]",
                "must differ from the previous waypoint",
            )


@dataclass(frozen=True)
class ScheduleEntry:
    """Pattern ``pattern`` becomes active at time ``start`` (s)."""

    start: float
    pattern: str


@dataclass(frozen=True)
class GraphConfig:
    """Neighbor graph of Eq. 2: μ_j (reference available) and N_j (1-based ids)."""

    mu: tuple[int, ...]
    neighbors: tuple[tuple[int, ...], ...]


@dataclass(frozen=True)
class FormationConfig:
    """Formation patterns (path-frame offsets p_j), their schedule and the graph.

    ``transition_time`` (s, default 0: patterns switch at once, as in the paper) blends
    the offsets linearly from one pattern to the next over that time, starting at the
    switch; it may not exceed the shortest interval between two schedule entries.
    """

    patterns: Mapping[str, tuple[Vec2, ...]]
    schedule: tuple[ScheduleEntry, ...]
    graph: GraphConfig
    transition_time: float = 0.0

    def __post_init__(self) -> None:
        check(len(self.patterns) >= 1, "patterns", "must define at least one pattern")
        check(len(self.schedule) >= 1, "schedule", "must list at least one entry")
        check(
            self.schedule[0].start == 0.0,
            "schedule[0].start",
            f"must be 0 s (got {self.schedule[0].start})",
        )
        for i, entry in enumerate(self.schedule):
            check(
                entry.pattern in self.patterns,
                f"schedule[{i}].pattern",
                f"unknown pattern {entry.pattern!r}; defined: {', '.join(self.patterns)}",
            )
            if i > 0:
                check(
                    entry.start > self.schedule[i - 1].start,
                    f"schedule[{i}].start",
                    f"must be later than schedule[{i - 1}].start = {self.schedule[i - 1].start}",
                )
        starts = [entry.start for entry in self.schedule]
        shortest = min((b - a for a, b in itertools.pairwise(starts)), default=math.inf)
        check(
            0 <= self.transition_time <= shortest,
            "transition_time",
            f"must be in [0, {shortest:g}] s, the shortest interval between schedule entries "
            f"(got {self.transition_time})",
        )


CURRENT_KINDS = ("gauss-markov", "double-gyre", "vortex", "grid")
"""Values of ``current.kind``; each kind but gauss-markov has its own sub-table."""

GRID_EDGES = ("error", "clamp")
"""Values of ``current.grid.edge``."""


FIELD_TABLES = ("double_gyre", "vortex", "grid")
"""The field sub-tables of ``[current]`` and ``[forecast]``, each for the kind of the same
name (``double_gyre`` ↔ ``double-gyre``)."""


def check_field_tables(table: object, kind: str) -> None:
    """Exactly the sub-table of ``kind`` is given (none for a kind without one)."""
    for name in FIELD_TABLES:
        wanted = name.replace("_", "-") == kind
        check(
            (getattr(table, name) is not None) == wanted,
            name,
            f"required with kind = {kind!r}"
            if wanted
            else f"only allowed with kind = {name.replace('_', '-')!r} (kind is {kind!r})",
        )


@dataclass(frozen=True)
class DoubleGyreConfig:
    """``[current.double_gyre]``: the time-periodic double gyre (Shadden et al. 2005).

    ψ̂ = sin(π f(x̂, t)) sin(π ŷ), f = a x̂² + b x̂, a = ε sin ωt, b = 1 − 2ε sin ωt,
    ω = 2π/period, on [0, 2] × [0, 1], mapped onto ``domain = [x0, y0, x1, y1]`` (m).
    ``amplitude`` U (m/s) is the peak of the x velocity; see :mod:`rhc_toolbox.world.fields`.
    """

    amplitude: float
    period: float
    epsilon: float
    domain: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        check(self.amplitude > 0, "amplitude", f"must be > 0 m/s (got {self.amplitude})")
        check(self.period > 0, "period", f"must be > 0 s (got {self.period})")
        check(0 <= self.epsilon < 0.5, "epsilon", f"must be in [0, 0.5) (got {self.epsilon})")
        x0, y0, x1, y1 = self.domain
        check(x1 > x0, "domain", f"[x0, y0, x1, y1] needs x1 > x0 (got x0 = {x0}, x1 = {x1})")
        check(y1 > y0, "domain", f"[x0, y0, x1, y1] needs y1 > y0 (got y0 = {y0}, y1 = {y1})")

    @property
    def peak_speed(self) -> float:
        """An upper bound of |V_c| on the domain: U·√(1 + ((s_y/s_x)(1 + 2ε))²)."""
        x0, y0, x1, y1 = self.domain
        ratio = (y1 - y0) / ((x1 - x0) / 2.0)
        return self.amplitude * math.hypot(1.0, ratio * (1.0 + 2.0 * self.epsilon))


@dataclass(frozen=True)
class VortexConfig:
    """``[current.vortex]``: a Lamb–Oseen vortex drifting with a uniform background.

    V = drift + Γ/(2π r²)(1 − exp(−r²/r_c²))·(−(y − c_y), x − c_x), with the centre
    c(t) = centre + drift·t; ``circulation`` Γ (m²/s, counter-clockwise),
    ``core_radius`` r_c (m), ``centre`` (m) at t = 0 and ``drift`` (m/s).
    """

    circulation: float
    core_radius: float
    centre: Vec2
    drift: Vec2 = (0.0, 0.0)

    #: max over s of (1 − exp(−s²))/s = 0.638172686…, at s = r/r_c = 1.120906…
    PEAK_FACTOR: ClassVar[float] = 0.6381726863389515

    def __post_init__(self) -> None:
        check(self.circulation > 0, "circulation", f"must be > 0 m²/s (got {self.circulation})")
        check(self.core_radius > 0, "core_radius", f"must be > 0 m (got {self.core_radius})")

    @property
    def peak_speed(self) -> float:
        """|drift| + 0.6382·Γ/(2π r_c), a bound of |V_c| anywhere (reached with the swirl
        along the drift)."""
        swirl = self.PEAK_FACTOR * self.circulation / (2.0 * math.pi * self.core_radius)
        return math.hypot(*self.drift) + swirl


@dataclass(frozen=True)
class GridConfig:
    """``[current.grid]``: a gridded field V_c(x, y, t) from a file.

    ``file`` is a netCDF file (read through xarray, the ``fields`` extra) or an ``.npz``
    holding 1-D coordinates ``x``, ``y`` (m), ``t`` (s from the run's start) and the
    components ``u``, ``v`` (m/s) shaped (t, y, x); a relative path is relative to the
    scenario file's folder. Interpolation is bilinear in space and linear in time.
    ``edge`` is what happens outside the grid: ``"error"`` stops the run naming the
    vehicle, ``"clamp"`` holds the edge values. ``margin`` (m) grows the used region
    (:func:`rhc_toolbox.world.checks.current_region`) that the grid must cover without NaN.
    """

    file: str
    edge: str = "error"
    margin: float = 5.0

    def __post_init__(self) -> None:
        check(bool(self.file), "file", "must be a path to a .nc or .npz file")
        check(
            self.edge in GRID_EDGES,
            "edge",
            f"must be one of {', '.join(repr(e) for e in GRID_EDGES)} (got {self.edge!r})",
        )
        check(self.margin >= 0, "margin", f"must be ≥ 0 m (got {self.margin})")


@dataclass(frozen=True)
class CurrentBand:
    """The published current band and Gauss–Markov parameters of Eq. 30–31 (DESIGN.md §3).

    Each vehicle's mean speed is drawn uniformly in speed·(1 ± speed_spread), its mean
    direction in direction_deg·(1 ± direction_spread); the bands are also the clip
    ranges. ``lambda_*`` are the per-step correlation factors, ``sigma_*`` the
    stationary standard deviations of the driving noise. This is all an estimator is
    told about the current (:class:`rhc_toolbox.estimation.estimators.EstimatorSetup`).
    """

    speed: float
    speed_spread: float
    direction_deg: float
    direction_spread: float
    lambda_speed: float
    lambda_direction: float
    sigma_speed: float
    sigma_direction_deg: float

    def __post_init__(self) -> None:
        check(self.speed >= 0, "speed", f"must be ≥ 0 m/s (got {self.speed})")
        for name in ("speed_spread", "direction_spread"):
            value = getattr(self, name)
            check(0 <= value < 1, name, f"must be in [0, 1) (got {value})")
        for name in ("lambda_speed", "lambda_direction"):
            value = getattr(self, name)
            check(0 <= value < 1, name, f"must be in [0, 1) (got {value})")
        for name in ("sigma_speed", "sigma_direction_deg"):
            value = getattr(self, name)
            check(value >= 0, name, f"must be ≥ 0 (got {value})")

    @property
    def band(self) -> CurrentBand:
        """Only the band's keys (what an estimator may know)."""
        return CurrentBand(
            **{f.name: getattr(self, f.name) for f in dataclasses.fields(CurrentBand)}
        )


@dataclass(frozen=True)
class CurrentConfig(CurrentBand):
    """The ``[current]`` table: the band keys of :class:`CurrentBand` and the ``kind``.

    ``kind`` (default ``"gauss-markov"``: the per-vehicle Gauss–Markov current drawn
    from the band) selects the true current field (see :mod:`rhc_toolbox.world.currents` and
    :mod:`rhc_toolbox.world.fields`); every other kind takes its keys from its own sub-table
    (``double_gyre``, ``vortex``, ``grid``). The band keys stay required under every
    kind: they are what the estimators may know of the current (the Kalman filter's
    process model), and only gauss-markov draws the true current from them.
    """

    kind: str = "gauss-markov"
    double_gyre: DoubleGyreConfig | None = None
    vortex: VortexConfig | None = None
    grid: GridConfig | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        check(
            self.kind in CURRENT_KINDS,
            "kind",
            f"must be one of {', '.join(CURRENT_KINDS)} (got {self.kind!r})",
        )
        check_field_tables(self, self.kind)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (TOML layout): a default kind and absent sub-tables are left out,
        so a gauss-markov scenario's data (and its hash) are what they were before kinds."""
        data: dict[str, Any] = to_plain(self)
        if self.kind == "gauss-markov":
            del data["kind"]
        return {k: v for k, v in data.items() if v is not None}


FORECAST_KINDS = ("none", "truth", "double-gyre", "vortex", "grid")
"""Values of ``forecast.kind``: none (the paper's prediction), the true field itself, or
a field of its own (each with its sub-table, as under ``[current]``)."""
MAX_FORECAST_MODES = 256
"""The most random Fourier modes of the generated forecast error (each costs one cosine
per predicted step and particle)."""


@dataclass(frozen=True)
class ForecastConfig:
    """The ``[forecast]`` table: a forecast of the current field that the controllers'
    prediction model samples along the predicted trajectory (issue 25, part 1).

    Without it (``kind = "none"``, the default) every controller holds its estimate V̂_c
    constant over the horizon, as the paper does. With a forecast F the prediction uses
    V̂_c(p^m, t_k + mδt) = F(p^m, t_k + mδt) + ĉ at every predicted step m, where ĉ is
    the vehicle's estimator's output, which then estimates the *forecast's error* (the
    nowcast correction; ``estimator.name = "none"`` trusts the forecast alone). The
    forecast is

        F(p, t) = a · R(φ) · F₀(p, t + τ) + e(p),

    F₀ the base field (``kind``: ``truth`` is the scenario's own ``[current]`` field,
    which must then be a field kind; ``double-gyre``, ``vortex`` and ``grid`` take their
    sub-table, e.g. a separate forecast file), ``amplitude`` a, ``rotation_deg`` φ and
    ``time_offset`` τ its amplitude, direction and phase errors (F₀ smoothed first over
    ``smoothing`` metres when > 0, a coarse model's view of the field), and e a spatially
    correlated error: ``error_modes`` random Fourier modes of a Gaussian process with
    standard deviation ``error_speed`` per component and correlation length
    ``error_length`` (:mod:`rhc_toolbox.world.forecast`), drawn from the run's own stream
    for every forecast issued: once per run, or every ``refresh`` seconds when > 0 (a new
    forecast run arrives).

    Attributes
    ----------
    kind
        One of :data:`FORECAST_KINDS`.
    double_gyre, vortex, grid
        The base field's sub-table, with the kind of the same name.
    amplitude
        a ≥ 0 (1: no amplitude error), at most 10.
    rotation_deg
        φ in [−180, 180] degrees.
    time_offset
        τ (s), |τ| ≤ 86400.
    error_speed
        Standard deviation of e per component (m/s), in [0, 10].
    error_length
        Correlation length of e (m), > 0.
    error_modes
        Random Fourier modes of e, 1..MAX_FORECAST_MODES.
    refresh
        Seconds between forecasts (0: one per run), ≥ 0.
    smoothing
        Width L (m) of a box filter on F₀, in [0, 1e4] (0: none): what a forecast model
        too coarse for the field's small scales gives.
    """

    kind: str = "none"
    double_gyre: DoubleGyreConfig | None = None
    vortex: VortexConfig | None = None
    grid: GridConfig | None = None
    amplitude: float = 1.0
    rotation_deg: float = 0.0
    time_offset: float = 0.0
    error_speed: float = 0.0
    error_length: float = 20.0
    error_modes: int = 8
    refresh: float = 0.0
    smoothing: float = 0.0

    def __post_init__(self) -> None:
        check(
            self.kind in FORECAST_KINDS,
            "kind",
            f"must be one of {', '.join(FORECAST_KINDS)} (got {self.kind!r})",
        )
        check_field_tables(self, self.kind)
        check(0 <= self.amplitude <= 10, "amplitude", f"must be in [0, 10] (got {self.amplitude})")
        check(
            -180 <= self.rotation_deg <= 180,
            "rotation_deg",
            f"must be in [-180, 180] degrees (got {self.rotation_deg})",
        )
        check(
            abs(self.time_offset) <= 86400,
            "time_offset",
            f"must be in [-86400, 86400] s (got {self.time_offset})",
        )
        check(
            0 <= self.error_speed <= 10,
            "error_speed",
            f"must be in [0, 10] m/s (got {self.error_speed})",
        )
        check(
            0 < self.error_length <= 1e6,
            "error_length",
            f"must be in (0, 1e6] m (got {self.error_length})",
        )
        check(
            1 <= self.error_modes <= MAX_FORECAST_MODES,
            "error_modes",
            f"must be an integer in 1..{MAX_FORECAST_MODES} (got {self.error_modes})",
        )
        check(self.refresh >= 0, "refresh", f"must be ≥ 0 s (got {self.refresh})")
        check(
            0 <= self.smoothing <= 1e4,
            "smoothing",
            f"must be in [0, 1e4] m (got {self.smoothing})",
        )
        if self.kind == "none":
            changed = [
                f.name
                for f in dataclasses.fields(self)
                if f.name != "kind" and getattr(self, f.name) != f.default
            ]
            check(
                not changed,
                changed[0] if changed else "kind",
                "applies to a forecast only; set forecast.kind (truth, double-gyre, vortex "
                "or grid) or leave the key out",
            )

    @property
    def enabled(self) -> bool:
        """True when the controllers predict with a forecast."""
        return self.kind != "none"

    def to_dict(self) -> dict[str, Any]:
        """Plain data (TOML layout) without the absent sub-tables."""
        return {k: v for k, v in to_plain(self).items() if v is not None}


@dataclass(frozen=True)
class MeasurementConfig:
    """Gaussian noise on the measured pose used by controllers and estimators."""

    position_std: float
    heading_std: float

    def __post_init__(self) -> None:
        for name in ("position_std", "heading_std"):
            value = getattr(self, name)
            check(value >= 0, name, f"must be ≥ 0 (got {value})")


LINK_MODELS = ("independent", "gilbert-elliott")
"""Packet-loss models of ``[communication]``."""
MAX_DELAY = 50
"""The longest broadcast delay (control steps): 10 s at δt = 0.2 s, longer than any
horizon a vehicle could use a plan over."""
MAX_LOSS = 0.95
"""The largest loss rate: at 1 no plan would ever arrive (the vehicles would be blind to
each other, which ``collision_penalty = 0`` says more plainly)."""


@dataclass(frozen=True)
class CommunicationConfig:
    """The ``[communication]`` table: the links over which the vehicles exchange their
    predicted trajectories (Alg. 1's broadcasts). The default is the paper's: every
    broadcast reaches every other vehicle at the next step, bit for bit as without it.

    A broadcast sent at step s reaches a receiver at step s + 1 + ``delay`` unless it is
    lost on that link; a vehicle uses the latest plan it has received from each other
    vehicle, shifted by its age (steps since it was sent) and extended at constant
    velocity. Losses are drawn per link and per broadcast from the run's own stream:
    ``independent`` with probability ``loss``, or ``gilbert-elliott``, a two-state chain
    per link (every broadcast in the bad state is lost) with stationary loss rate
    ``loss`` and mean burst length ``burst`` broadcasts.

    Attributes
    ----------
    delay
        Broadcast delay in control steps, 0..MAX_DELAY.
    loss
        Share of broadcasts lost per link, in [0, MAX_LOSS].
    model
        ``independent`` or ``gilbert-elliott``.
    burst
        Mean length of a run of lost broadcasts (``gilbert-elliott``; ≥ 1, and
        ``independent`` reads none, so it must stay 1 there).
    """

    delay: int = 0
    loss: float = 0.0
    model: str = "independent"
    burst: float = 1.0

    def __post_init__(self) -> None:
        check(
            0 <= self.delay <= MAX_DELAY,
            "delay",
            f"must be an integer in 0..{MAX_DELAY} control steps (got {self.delay})",
        )
        check(0 <= self.loss <= MAX_LOSS, "loss", f"must be in [0, {MAX_LOSS}] (got {self.loss})")
        check(
            self.model in LINK_MODELS,
            "model",
            f"must be one of {', '.join(LINK_MODELS)} (got {self.model!r})",
        )
        check(self.burst >= 1, "burst", f"must be ≥ 1 broadcast (got {self.burst})")
        if self.model == "independent":
            check(
                self.burst == 1,
                "burst",
                f"applies to model = 'gilbert-elliott' only; must be 1 here (got {self.burst})",
            )
        elif self.loss > 0:
            # the chain's good → bad probability loss / (burst (1 − loss)) must be ≤ 1
            check(
                self.loss <= self.burst / (1 + self.burst),
                "burst",
                f"must be ≥ loss / (1 − loss) = {self.loss / (1 - self.loss):g} for a "
                f"gilbert-elliott chain with loss = {self.loss} (got {self.burst})",
            )

    @property
    def perfect(self) -> bool:
        """Every broadcast received at the next step: the paper's exchange."""
        return self.delay == 0 and self.loss == 0


PLANT_MODELS = ("kinematic", "dynamic")
"""Values of ``plant.model``."""
MAX_BANDWIDTH = 20.0
"""The largest low-level bandwidth (1/s): 20 times the hull's own rates (≈ 1/s), and the
RK4 sub-step of the dynamic plant (:data:`rhc_toolbox.world.hull_control.MAX_SUBSTEP`)
is chosen stable up to it."""


@dataclass(frozen=True)
class PlantConfig:
    """The ``[plant]`` table: how the true vehicles move. The default is the paper's:
    the kinematics of Eq. 1 (DESIGN.md §3), bit for bit as without the table.

    ``model = "dynamic"`` moves every vehicle as a 3-DOF hull (surge, sway, yaw; the
    2 m Otter USV of Fossen 2021, :mod:`rhc_toolbox.world.hull`) under a low-level
    controller that makes its surge speed and yaw rate follow the RHC's commanded
    (u, ω) (:mod:`rhc_toolbox.world.hull_control`); the controllers still predict with
    Eq. 1.

    Attributes
    ----------
    model
        ``kinematic`` (Eq. 1) or ``dynamic`` (the hull).
    surge_bandwidth
        k_u (1/s), the low-level surge loop's proportional gain per unit mass: the
        closed-loop surge time constant is 1/(k_u + |X_u|/M_11) (0.34 s at the default
        2, against the hull's own 1.1 s), in (0, MAX_BANDWIDTH].
    yaw_bandwidth
        k_r (1/s), the yaw-rate loop's: time constant ≈ 1/(k_r + 1/T_yaw) (0.2 s at the
        default 4, one control step δt = 0.2 s; the hull's own is T_yaw = 1 s), in
        (0, MAX_BANDWIDTH]. ``dynamic`` reads both; ``kinematic`` none.
    """

    model: str = "kinematic"
    surge_bandwidth: float = 2.0
    yaw_bandwidth: float = 4.0

    def __post_init__(self) -> None:
        check(
            self.model in PLANT_MODELS,
            "model",
            f"must be one of {', '.join(PLANT_MODELS)} (got {self.model!r})",
        )
        for name in ("surge_bandwidth", "yaw_bandwidth"):
            value = getattr(self, name)
            check(
                0 < value <= MAX_BANDWIDTH,
                name,
                f"must be in (0, {MAX_BANDWIDTH:g}] 1/s (got {value})",
            )


NEIGHBOUR_PREDICTIONS = ("plan", "pose")
"""Values of ``controller.neighbour_prediction``."""
COLLISION_SCOPES = ("all", "graph")
"""Values of ``controller.collision_scope``."""
READING_DEFAULTS = {"neighbour_prediction": "plan", "collision_scope": "all"}
"""The paper scenario's readings (issue 33, item 6): left out of a scenario's data."""


@dataclass(frozen=True)
class ControllerConfig:
    """RHC parameters: horizon M, δt, weights of Eq. 10, gains of Eq. 19, d_safe.

    ``collision_slots`` (default 0: every other vehicle, the brute force) is the number
    of other vehicles a solve's collision terms hold; the vehicles that cannot come
    within d_safe over the horizon are left out, exactly (:mod:`rhc_toolbox.control.reach`),
    and a step with more reachable vehicles than slots uses the full problem. Slots
    ≥ N − 1 hold every vehicle anyway: no pruning (a study may vary N under one value).

    Two readings of the paper's RHPSO (issue 33, item 6) change what every vehicle's
    collision terms see, for every backend, and nothing else (collisions are counted
    between the true poses as always):

    - ``neighbour_prediction``: ``"plan"`` (default: each other vehicle where its last
      broadcast plan, shifted one step, puts it) or ``"pose"`` (held over the horizon at
      the position that plan gives for now: the others as static obstacles);
    - ``collision_scope``: ``"all"`` (default: every other vehicle) or ``"graph"``
      (only the vehicle's own graph neighbours N_j, Alg. 1's "best particles of
      neighbors"; the others are moved :data:`rhc_toolbox.sim.fleet.FAR_AWAY` off, out of
      every penalty).
    """

    horizon: int
    dt: float
    gamma: float
    Q: tuple[float, float, float]
    R: tuple[float, float]
    collision_penalty: float
    K_x: float
    K_psi: float
    d_safe: float
    collision_slots: int = 0
    neighbour_prediction: str = "plan"
    collision_scope: str = "all"

    def to_dict(self) -> dict[str, Any]:
        """Plain data (TOML layout) with the readings left out at their defaults, so a
        scenario's data and hash (and a study cell's key, and its seeds) are what they
        were before the readings existed."""
        data: dict[str, Any] = to_plain(self)
        for name, default in READING_DEFAULTS.items():
            if data[name] == default:
                del data[name]
        return data

    def __post_init__(self) -> None:
        check(
            self.neighbour_prediction in NEIGHBOUR_PREDICTIONS,
            "neighbour_prediction",
            f"must be one of {', '.join(NEIGHBOUR_PREDICTIONS)} "
            f"(got {self.neighbour_prediction!r})",
        )
        check(
            self.collision_scope in COLLISION_SCOPES,
            "collision_scope",
            f"must be one of {', '.join(COLLISION_SCOPES)} (got {self.collision_scope!r})",
        )
        check(
            1 <= self.horizon <= MAX_HORIZON,
            "horizon",
            f"must be an integer in 1..{MAX_HORIZON} (got {self.horizon})",
        )
        check(self.dt > 0, "dt", f"must be > 0 s (got {self.dt})")
        check(self.gamma > 0, "gamma", f"must be > 0 (got {self.gamma})")
        check(all(q >= 0 for q in self.Q), "Q", f"entries must be ≥ 0 (got {list(self.Q)})")
        check(all(r >= 0 for r in self.R), "R", f"entries must be ≥ 0 (got {list(self.R)})")
        check(
            self.collision_penalty >= 0,
            "collision_penalty",
            f"must be ≥ 0 (got {self.collision_penalty})",
        )
        check(self.K_x > 0, "K_x", f"must be > 0 (got {self.K_x})")
        check(self.K_psi > 0, "K_psi", f"must be > 0 (got {self.K_psi})")
        check(self.d_safe > 0, "d_safe", f"must be > 0 m (got {self.d_safe})")
        check(
            self.collision_slots >= 0,
            "collision_slots",
            f"must be an integer ≥ 0 (0: all other vehicles) (got {self.collision_slots})",
        )


@dataclass(frozen=True)
class MetricsConfig:
    """Evaluation settings: Eq. 29 weights, corner windows, steady-state window."""

    error_weights: tuple[float, float, float]
    collision_windows: tuple[tuple[float, float], ...]
    steady_window: float

    def __post_init__(self) -> None:
        check(
            all(w >= 0 for w in self.error_weights),
            "error_weights",
            f"entries must be ≥ 0 (got {list(self.error_weights)})",
        )
        for i, (lo, hi) in enumerate(self.collision_windows):
            check(lo < hi, f"collision_windows[{i}]", f"needs start < end (got [{lo}, {hi}])")
        check(self.steady_window > 0, "steady_window", f"must be > 0 s (got {self.steady_window})")


@dataclass(frozen=True)
class NamedConfig:
    """A ``{name = ..., <options>}`` table: the chosen entry, its typed options, and the
    whole validated table, so that any other registered entry gets the keys that apply
    to it (``--solver ipopt`` on a file that names smc-pso still sees ``max_iter``).

    Attributes
    ----------
    name
        The chosen entry of the registry.
    options
        Its options (an instance of the spec's options class).
    table
        Every key of the table (but ``name``), validated by each options class that
        declares it, as plain values, plus the chosen entry's options in force.
    """

    REGISTRY: ClassVar[tuple[Spec, ...]] = ()
    PATH: ClassVar[str] = ""

    name: str
    options: Any
    table: Mapping[str, Any] = dataclasses.field(default_factory=lambda: types.MappingProxyType({}))

    @classmethod
    def parse(cls, data: Mapping[str, Any]) -> Self:
        """Validate a table against the registry (see :func:`parse_named_table`)."""
        name, options, table = parse_named_table(data, cls.REGISTRY, cls.PATH)
        return cls(name, options, table)

    def options_for(self, name: str) -> Any:
        """Options of registered entry ``name`` from this table (its defaults elsewhere)."""
        if name == self.name:
            return self.options
        spec = registry.lookup(self.REGISTRY, name, f"{self.PATH}.name")
        return spec.options_from(self.table, self.PATH)

    def named(self, name: str) -> Self:
        """The same table with entry ``name`` chosen."""
        return dataclasses.replace(self, name=name, options=self.options_for(name))

    def to_dict(self) -> dict[str, Any]:
        """Plain data: the name and the whole table (which :meth:`parse` reads back)."""
        return {"name": self.name, **self.table, **to_plain(self.options)}


@dataclass(frozen=True)
class SolverConfig(NamedConfig):
    """The ``[solver]`` table: backend name and options (see :class:`NamedConfig`)."""

    REGISTRY = registry.BACKENDS
    PATH = "solver"


@dataclass(frozen=True)
class EstimatorConfig(NamedConfig):
    """The ``[estimator]`` table: current-estimator name and options."""

    REGISTRY = registry.ESTIMATORS
    PATH = "estimator"


def parse_named_table(
    table: Mapping[str, Any], specs: tuple[Spec, ...], path: str
) -> tuple[str, Any, Mapping[str, Any]]:
    """Validate a ``{name = ..., <options>}`` table against registered specs.

    Every key must belong to at least one registered options class (so a typo is an
    error, while keys meant for another entry may stay in the file). The chosen entry's
    options are checked first, with all their checks, so its errors name its own keys.
    Then every key is type- and range-checked by each other class that declares it: an
    invalid value is an error under any choice. Another class's check *across* fields
    (:attr:`~rhc_toolbox.errors.ScenarioError.related`, e.g. smc-pso's ``candidates ≥
    particles``) is not an error for a chosen entry that does not read one of the keys
    involved (``--solver pso`` with ``particles = 1000``); that entry is refused when it is
    chosen (:meth:`NamedConfig.options_for`). Checks of single values come before
    checks across fields in every ``__post_init__``, so a class that fails such a check
    has passed all its checks of single values.

    Returns
    -------
    tuple
        ``(name, options of that entry, the validated table without name, with that
    entry's options in force)``.
    """
    if "name" not in table:
        raise ScenarioError(f"{path}.name", f"missing; one of: {', '.join(registry.names(specs))}")
    spec = registry.lookup(specs, table["name"], f"{path}.name")
    rest = {k: v for k, v in table.items() if k != "name"}
    known = {key for s in specs for key in s.option_names}
    unknown = sorted(set(rest) - known)
    if unknown:
        raise ScenarioError(
            f"{path}.{unknown[0]}",
            f"unknown key; allowed keys here: name, {', '.join(sorted(known))}",
        )
    chosen = spec.options_from(rest, path)
    read = set(spec.option_names)
    validated: dict[str, Any] = {}
    for s in specs:
        own = {k: v for k, v in rest.items() if k in s.option_names}
        if s is not spec:
            try:
                s.options_from(own, path)
            except ScenarioError as error:
                involved = {error.field.removeprefix(f"{path}."), *error.related}
                if not error.related or involved <= read:
                    raise
        validated.update(to_plain(field_values(s.options, own, path)))
    validated.update(to_plain(chosen))  # the chosen entry's defaults are in force too
    return spec.name, chosen, types.MappingProxyType(validated)


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario (DESIGN.md §4, §6)."""

    name: str
    duration: float
    seed: int
    vehicles: VehiclesConfig
    reference: ReferenceConfig
    formation: FormationConfig
    current: CurrentConfig
    measurement: MeasurementConfig
    controller: ControllerConfig
    metrics: MetricsConfig
    solver: SolverConfig
    estimator: EstimatorConfig
    communication: CommunicationConfig = CommunicationConfig()
    forecast: ForecastConfig = ForecastConfig()
    plant: PlantConfig = PlantConfig()

    @property
    def steps(self) -> int:
        """Number of control steps: duration / δt, rounded."""
        return round(self.duration / self.controller.dt)

    @property
    def d_safe_formula(self) -> float:
        """The paper's formula d_safe = 2(ρ + δt·u_max), shown beside the stated value."""
        return 2.0 * (self.vehicles.radius + self.controller.dt * self.vehicles.u_max)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested data (TOML layout) that
        :func:`rhc_toolbox.scenarios.scenario_from_dict` reads back."""
        data: dict[str, Any] = to_plain(self)
        data["current"] = self.current.to_dict()
        data["controller"] = self.controller.to_dict()
        data["solver"] = self.solver.to_dict()
        data["estimator"] = self.estimator.to_dict()
        for key, cls in OPTIONAL_TABLES.items():
            if getattr(self, key) == cls():
                del data[key]  # at its defaults (the paper's): left out, so hashes stay
        if "forecast" in data:
            data["forecast"] = self.forecast.to_dict()
        return data


CORE_TABLES = {
    "vehicles": VehiclesConfig,
    "reference": ReferenceConfig,
    "formation": FormationConfig,
    "current": CurrentConfig,
    "measurement": MeasurementConfig,
    "controller": ControllerConfig,
    "metrics": MetricsConfig,
}
TOP_LEVEL = ("name", "duration", "seed", *CORE_TABLES, "solver", "estimator")
OPTIONAL_TABLES = {
    "communication": CommunicationConfig,
    "forecast": ForecastConfig,
    "plant": PlantConfig,
}
"""Tables a scenario may leave out (their defaults: the paper's)."""
