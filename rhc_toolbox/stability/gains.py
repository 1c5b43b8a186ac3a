"""Stability conditions of Section 3.1 (Eq. 21, 24, 25) for a scenario: hold, margin, ranges.

Conditions checked, over the scenario's desired motion along its reference
(:mod:`rhc_toolbox.control.desired_motion`) and its current band:

- **Eq. 21, x_e**: γK_x − q_x − r_uK_x² ≥ 0 and **Eq. 21, ψ_e**: γK_ψ − q_ψ − r_ωK_ψ² ≥ 0.
  With them, on Ω (y_e = 0, Eq. 22) the closed form of Eq. 20 is
  ġ + L = −(γK_x − q_x − r_uK_x²)x_e² − (γK_ψ − q_ψ − r_ωK_ψ²)ψ_e² ≤ 0 (Eq. 18).
  Solved in closed form, for K > 0 (Eq. 19) and r > 0:
  K ∈ [2q/(γ + √(γ² − 4rq)), (γ + √(γ² − 4rq))/(2r)] (empty when γ² < 4rq), and for γ
  given the others: γ ≥ q/K + rK.
- **Eq. 24** (the speed condition that follows it): u_max ≥ 2·sup(u_jd + V_c), with
  sup u_jd over the steady desired motion (saturated to [0, u_max]) and V_c at the top
  of the band, V̄(1 + speed_spread). Eq. 24 itself bounds K_x·x_e to
  [sup(u_jd + V_c), u_max − sup(u_jd + V_c)]; that band of x_e is reported in the note.
- **Eq. 25**: 0 < K_ψ ≤ ω_max/π. Derived from Eq. 23b with ω = ω_jd + K_ψψ_e and
  |ψ_e| ≤ π, the bound is (ω_max − sup|ω_jd|)/π; the paper prints ω_max/π, which is
  the same whenever the steady desired yaw rate is zero (straight segments, as on the
  paper's square). The derived bound is the one checked.

One-step transients of u_jd, ω_jd at corners and pattern switches (before saturation)
are reported as warnings with their size, never as failures.

The paper's algebra is checked rather than trusted (:mod:`rhc_toolbox.stability.lyapunov`):
CasADi derives ġ + L along the closed loop and compares it with Eq. 20 (it agrees;
the last line of Eq. 8 as printed does not, see there), and an empirical check counts
violations of the Lyapunov decrease of Eq. 18 from sampled terminal states in Ω.
"""

from __future__ import annotations

import functools
import json
import math
import warnings
from dataclasses import asdict, dataclass
from typing import Any

from rhc_toolbox.config.convert import SeedLike, seed_value
from rhc_toolbox.config.scenario import ControllerConfig, Scenario, VehiclesConfig
from rhc_toolbox.control.desired_motion import MotionBounds, Transient, motion_bounds
from rhc_toolbox.errors import StabilityWarning
from rhc_toolbox.scenarios import ScenarioLike, as_scenario
from rhc_toolbox.stability.lyapunov import (
    EmpiricalCheck,
    SamplingBands,
    SymbolicCheck,
    empirical_check,
    symbolic_check,
)

__all__ = [
    "Condition",
    "GainReport",
    "Interval",
    "StabilityWarning",
    "check_gains",
    "eq21_conditions",
    "eq24_condition",
    "eq25_condition",
    "gain_interval",
    "gamma_lower_bound",
    "warn_if_violated",
]


@dataclass(frozen=True)
class Interval:
    """An admissible interval of one parameter; ``low > high`` means empty.

    Attributes
    ----------
    parameter
        What it bounds: a scenario field for ``--set`` (``"controller.K_x"``,
        ``"controller.gamma"``, ``"vehicles.u_max"``) or ``"current.top_speed"``
        (V̄·(1 + speed_spread)).
    symbol
        The paper's symbol, for display (``"K_x"``, ``"γ"``, ``"u_max"``).
    low, high
        Bounds (±inf when unbounded).
    low_open, high_open
        Whether the bound itself is excluded.
    """

    parameter: str
    symbol: str
    low: float
    high: float
    low_open: bool = False
    high_open: bool = False

    @classmethod
    def empty(cls, parameter: str, symbol: str) -> Interval:
        """The empty interval."""
        return cls(parameter, symbol, math.inf, -math.inf)

    @property
    def is_empty(self) -> bool:
        """No value is admissible."""
        return self.low > self.high or (self.low == self.high and (self.low_open or self.high_open))

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the interval."""
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def __str__(self) -> str:
        if self.is_empty:
            return f"{self.symbol} ∈ ∅"
        if math.isinf(self.high):
            return f"{self.symbol} {'>' if self.low_open else '≥'} {self.low:.4g}"
        left = "(" if self.low_open else "["
        right = ")" if self.high_open else "]"
        return f"{self.symbol} ∈ {left}{self.low:.4g}, {self.high:.4g}{right}"


@dataclass(frozen=True)
class Condition:
    """One stability condition evaluated for a scenario.

    Attributes
    ----------
    name
        Short name, e.g. ``"Eq. 21 (x_e)"``.
    equation
        ``"Eq. 21"``, ``"Eq. 24"`` or ``"Eq. 25"``.
    requirement
        The inequality, e.g. ``"γK_x − q_x − r_uK_x² ≥ 0"``.
    value
        Its left-hand side for the scenario.
    bound
        Its right-hand side.
    margin
        How far inside the condition is (≥ 0 holds), in the unit of ``value``.
    holds
        Whether the condition holds.
    admissible
        Admissible interval of each parameter with the others fixed.
    note
        Extra information (derived bounds, Eq. 24's band of x_e).
    """

    name: str
    equation: str
    requirement: str
    value: float
    bound: float
    margin: float
    holds: bool
    admissible: tuple[Interval, ...]
    note: str = ""


@dataclass(frozen=True)
class GainReport:
    """Everything ``rhc-toolbox check-gains`` shows.

    Attributes
    ----------
    scenario
        Scenario name.
    conditions
        Eq. 21 (x_e), Eq. 21 (ψ_e), Eq. 24, Eq. 25.
    motion
        Bounds of the desired motion and the current band, transients.
    symbolic
        CasADi derivation versus Eq. 6, 8, 20 (``None`` when skipped).
    empirical
        Eq. 18 violation rates from Ω (``None`` when skipped).
    """

    scenario: str
    conditions: tuple[Condition, ...]
    motion: MotionBounds
    symbolic: SymbolicCheck | None
    empirical: EmpiricalCheck | None

    @property
    def holds(self) -> bool:
        """Every condition holds."""
        return all(c.holds for c in self.conditions)

    @property
    def failures(self) -> tuple[Condition, ...]:
        """The conditions that fail."""
        return tuple(c for c in self.conditions if not c.holds)

    @property
    def transients(self) -> tuple[Transient, ...]:
        """One-step peaks at corners and pattern switches (warnings, not failures)."""
        return self.motion.transients

    def failure_summary(self) -> str:
        """One line naming every failing condition and its equation."""
        return "; ".join(
            f"{c.name}: {c.requirement} fails ({c.value:.4g} vs {c.bound:.4g}, "
            f"margin {c.margin:+.4g}; {', '.join(str(i) for i in c.admissible)})"
            for c in self.failures
        )

    def table(self) -> str:
        """A readable table: condition, equation, value, margin, admissible interval."""
        head = ("condition", "equation", "value", "margin", "admissible")
        rows = [
            (
                c.requirement,
                c.name,
                f"{c.value:.4g}",
                f"{c.margin:+.4g}",
                "; ".join(str(i) for i in c.admissible),
            )
            for c in self.conditions
        ]
        widths = [max(len(r[k]) for r in (head, *rows)) for k in range(len(head))]

        def line(cells: tuple[str, ...]) -> str:
            return "  ".join(cell.ljust(w) for cell, w in zip(cells, widths, strict=True))

        m = self.motion
        out = [
            f"Stability conditions (Section 3.1) for {self.scenario}",
            f"desired motion: sup u_jd = {m.sup_u_d:.4g} m/s, sup |ω_jd| = {m.sup_omega_d:.4g}"
            f" rad/s (steady, saturated; {m.samples} samples); top current V_c = "
            f"{m.top_current:.4g} m/s",
            "",
            line(head),
            line(tuple("-" * w for w in widths)),
            *(line(r) for r in rows),
        ]
        notes = [f"  {c.name}: {c.note}" for c in self.conditions if c.note]
        if notes:
            out += ["", "notes:", *notes]
        if m.transients:
            out += ["", "warning: one-step transients before saturation (not failures):"]
            out += [
                f"  t = {t.time:g} s ({t.cause}): {_QUANTITY[t.quantity]} = {t.raw:.4g} "
                f"{_UNIT[t.quantity]} (vehicle {t.vehicle}), saturated to {t.saturated:.4g}"
                for t in m.transients
            ]
        if self.symbolic is not None:
            s = self.symbolic
            verdict = "agrees" if s.eq20_agrees else "DISAGREES"
            out += [
                "",
                f"symbolic check (CasADi, {s.points} random points): ġ + L vs Eq. 20 "
                f"max |Δ| = {s.eq20_max_error:.2g} (relative {s.eq20_max_relative_error:.2g})"
                f": {verdict}; Eq. 6 max |Δ| = {s.eq6_max_error:.2g}; Eq. 8 last line as "
                f"printed max |Δ| = {s.eq8_max_error:.3g} (a −ω x_e y_e typo; "
                f"corrected {s.eq8_corrected_max_error:.2g})",
            ]
        if self.empirical is not None:
            e = self.empirical
            out += [
                "",
                f"empirical check (Eq. 18, {e.samples} terminal states in Ω, x_e ≤ {e.x_max:g}"
                f" m, seed {e.seed}; Eq. 19 clipped to Eq. 12b–c, RK4 plant, {e.steps} steps):"
                f" ġ + L > 0 at the state {100 * e.instant_rate:.2f} %, decrease violated on "
                f"the first step {100 * e.first_step_rate:.2f} %, on any step "
                f"{100 * e.any_step_rate:.2f} % ({100 * e.step_rate:.2f} % of steps; inputs "
                f"clipped on {100 * e.clipped_rate:.2f} % of steps)",
            ]
        out += [
            "",
            "all conditions hold"
            if self.holds
            else f"FAILED: {', '.join(c.name for c in self.failures)} — {self.failure_summary()}",
        ]
        return "\n".join(out)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-compatible data (infinities as ``None``)."""
        data: dict[str, Any] = {
            "scenario": self.scenario,
            "holds": self.holds,
            "failures": [c.name for c in self.failures],
            **{key: asdict(getattr(self, key)) for key in ("motion",)},
            "conditions": [asdict(c) for c in self.conditions],
            "symbolic": None if self.symbolic is None else asdict(self.symbolic),
            "empirical": None if self.empirical is None else asdict(self.empirical),
        }
        plain: dict[str, Any] = _finite(data)
        return plain


_QUANTITY = {"u_jd": "u_jd", "omega_jd": "|ω_jd|"}
_UNIT = {"u_jd": "m/s", "omega_jd": "rad/s"}


def _finite(data: Any) -> Any:
    """Replace ±inf by ``None`` so that the data is strict JSON."""
    if isinstance(data, dict):
        return {k: _finite(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [_finite(v) for v in data]
    if isinstance(data, float) and math.isinf(data):
        return None
    return data


def gain_interval(parameter: str, symbol: str, gamma: float, q: float, r: float) -> Interval:
    """Gains K > 0 with γK − q − rK² ≥ 0 (one inequality of Eq. 21), in closed form.

    Parameters
    ----------
    parameter, symbol
        Field and symbol of the gain, for the returned interval.
    gamma, q, r
        γ > 0 and the weights q ≥ 0, r ≥ 0 of the error and input it multiplies.

    Returns
    -------
    Interval
        For r > 0: [2q/(γ + √(γ² − 4rq)), (γ + √(γ² − 4rq))/(2r)] (the roots of the
        quadratic, written to avoid cancellation), empty when γ² < 4rq; for r = 0:
        K ≥ q/γ. The lower end is open at 0 when q = 0 (Eq. 19 asks K > 0).
    """
    if r == 0:
        return Interval(parameter, symbol, q / gamma, math.inf, low_open=q == 0)
    disc = gamma * gamma - 4.0 * r * q
    if disc < 0:
        return Interval.empty(parameter, symbol)
    root = math.sqrt(disc)
    low, high = 2.0 * q / (gamma + root), (gamma + root) / (2.0 * r)
    return Interval(parameter, symbol, low, high, low_open=q == 0)


def gamma_lower_bound(q: float, r: float, gain: float) -> Interval:
    """γ with γK − q − rK² ≥ 0 for a gain K > 0 (Eq. 21 solved for γ): γ ≥ q/K + rK."""
    low = q / gain + r * gain
    return Interval("controller.gamma", "γ", low, math.inf, low_open=low == 0)


def _eq21(
    axis: str, field: str, gain_name: str, gain: float, gamma: float, q: float, r: float, names: str
) -> Condition:
    value = gamma * gain - q - r * gain * gain
    return Condition(
        name=f"Eq. 21 ({axis})",
        equation="Eq. 21",
        requirement=f"γ{gain_name} − {names} ≥ 0",
        value=value,
        bound=0.0,
        margin=value,
        holds=value >= 0,
        admissible=(
            gain_interval(field, gain_name, gamma, q, r),
            gamma_lower_bound(q, r, gain),
        ),
    )


def eq21_conditions(controller: ControllerConfig) -> tuple[Condition, Condition]:
    """The two inequalities of Eq. 21 with their admissible K and γ."""
    q_x, _, q_psi = controller.Q
    r_u, r_w = controller.R
    gamma = controller.gamma
    return (
        _eq21("x_e", "controller.K_x", "K_x", controller.K_x, gamma, q_x, r_u, "q_x − r_uK_x²"),
        _eq21(
            "ψ_e", "controller.K_psi", "K_ψ", controller.K_psi, gamma, q_psi, r_w, "q_ψ − r_ωK_ψ²"
        ),
    )


def eq25_condition(
    controller: ControllerConfig, vehicles: VehiclesConfig, motion: MotionBounds
) -> Condition:
    """Eq. 25: 0 < K_ψ ≤ (ω_max − sup|ω_jd|)/π (= ω_max/π, as printed, when ω_jd = 0)."""
    bound = (vehicles.omega_max - motion.sup_omega_d) / math.pi
    k = controller.K_psi
    note = (
        "bound (ω_max − sup|ω_jd|)/π derived from Eq. 23b; equals the printed ω_max/π "
        "since the steady ω_jd is 0"
        if motion.sup_omega_d == 0
        else f"bound (ω_max − sup|ω_jd|)/π = {bound:.4g} derived from Eq. 23b; the printed "
        f"ω_max/π = {vehicles.omega_max / math.pi:.4g} ignores ω_jd"
    )
    return Condition(
        name="Eq. 25",
        equation="Eq. 25",
        requirement="0 < K_ψ ≤ (ω_max − sup|ω_jd|)/π",
        value=k,
        bound=bound,
        margin=bound - k,
        holds=0 < k <= bound,
        admissible=(
            Interval("controller.K_psi", "K_ψ", 0.0, bound, low_open=True)
            if bound > 0
            else Interval.empty("controller.K_psi", "K_ψ"),
            Interval("vehicles.omega_max", "ω_max", math.pi * k + motion.sup_omega_d, math.inf),
        ),
        note=note,
    )


def eq24_condition(
    controller: ControllerConfig, vehicles: VehiclesConfig, motion: MotionBounds
) -> Condition:
    """The speed condition after Eq. 24: u_max ≥ 2·sup(u_jd + V_c)."""
    top = motion.sup_u_d + motion.top_current
    bound = 2.0 * top
    k = controller.K_x
    band = (
        f"Eq. 24 itself: {top:.4g} ≤ K_x·x_e ≤ {vehicles.u_max - top:.4g} m/s, i.e. "
        f"x_e ∈ [{top / k:.4g}, {(vehicles.u_max - top) / k:.4g}] m for K_x = {k:g}"
        if vehicles.u_max >= bound
        else "Eq. 24 admits no K_x·x_e"
    )
    return Condition(
        name="Eq. 24",
        equation="Eq. 24",
        requirement="u_max ≥ 2·sup(u_jd + V_c)",
        value=vehicles.u_max,
        bound=bound,
        margin=vehicles.u_max - bound,
        holds=vehicles.u_max >= bound,
        admissible=(
            Interval("vehicles.u_max", "u_max", bound, math.inf),
            Interval("current.top_speed", "top V_c", 0.0, vehicles.u_max / 2.0 - motion.sup_u_d)
            if vehicles.u_max / 2.0 >= motion.sup_u_d
            else Interval.empty("current.top_speed", "top V_c"),
        ),
        note=band,
    )


def sampling_bands(scenario: Scenario, motion: MotionBounds) -> SamplingBands:
    """Bands of the empirical check: steady desired motion and the scenario's current
    (the Gauss–Markov band, or, for another ``current.kind``, every direction and the
    speeds up to the field's peak, :func:`rhc_toolbox.world.checks.current_peak_speed`)."""
    c = scenario.current
    if c.kind != "gauss-markov":  # a field: any direction, speeds up to its peak
        return SamplingBands(
            u_d=(0.0, motion.sup_u_d),
            omega_d=motion.sup_omega_d,
            current_speed=(0.0, motion.top_current),
            current_direction=(-math.pi, math.pi),
        )
    direction = math.radians(c.direction_deg)
    spread = abs(direction) * c.direction_spread
    return SamplingBands(
        u_d=(0.0, motion.sup_u_d),
        omega_d=motion.sup_omega_d,
        current_speed=(c.speed * (1 - c.speed_spread), motion.top_current),
        current_direction=(direction - spread, direction + spread),
    )


def check_gains(
    scenario: ScenarioLike,
    *,
    symbolic_points: int = 1000,
    empirical_samples: int = 2000,
    seed: SeedLike = 0,
) -> GainReport:
    """Evaluate the stability conditions of Section 3.1 for ``scenario``.

    Parameters
    ----------
    scenario
        A validated scenario, or a bundled scenario's name or a scenario file's path
        (:func:`~rhc_toolbox.scenarios.as_scenario`).
    symbolic_points
        Random points of the CasADi check of Eq. 20 (0 skips it).
    empirical_samples
        Terminal states sampled in Ω for the Eq. 18 check (0 skips it).
    seed
        Seed of both random checks (an integer in 0..2**64 - 1).

    Returns
    -------
    GainReport
        The conditions (Eq. 21 ×2, Eq. 24, Eq. 25) with margins and admissible
        intervals, the desired-motion bounds and transients, and both checks.

    Raises
    ------
    ScenarioError
        For an invalid scenario name or file, or a ``seed`` that is not an integer in 0..2**64 - 1.
    """
    scenario = as_scenario(scenario)
    seed = seed_value(seed)
    motion = motion_bounds(scenario)
    c, v = scenario.controller, scenario.vehicles
    conditions = (
        *eq21_conditions(c),
        eq24_condition(c, v, motion),
        eq25_condition(c, v, motion),
    )
    symbolic = symbolic_check(symbolic_points, seed) if symbolic_points > 0 else None
    empirical = (
        empirical_check(c, v, sampling_bands(scenario, motion), empirical_samples, seed)
        if empirical_samples > 0
        else None
    )
    return GainReport(scenario.name, conditions, motion, symbolic, empirical)


class _ByConditions:
    """A scenario hashed and compared by the tables the gain conditions read (not its
    seed, backend or estimator), so the runs of a study share one check."""

    __slots__ = ("key", "scenario")

    def __init__(self, scenario: Scenario) -> None:
        data = scenario.to_dict()
        for name in ("seed", "solver", "estimator"):
            data.pop(name)
        self.scenario = scenario
        self.key = json.dumps(data, sort_keys=True)

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _ByConditions) and other.key == self.key


@functools.lru_cache(maxsize=16)
def _deterministic_report(scenario: _ByConditions) -> GainReport:
    return check_gains(scenario.scenario, symbolic_points=0, empirical_samples=0)


def warn_if_violated(scenario: Scenario) -> GainReport:
    """Check the conditions (no random checks) and warn if any fails; never raises.

    Issues exactly one :class:`~rhc_toolbox.errors.StabilityWarning` naming every
    failing condition and its equation, and none when all hold. Meant to be called by
    the simulator before a run. The check itself runs once per scenario (cached on
    everything but the seed, backend and estimator); the warning is issued every call.
    """
    report = _deterministic_report(_ByConditions(scenario))
    if not report.holds:
        warnings.warn(
            f"scenario {scenario.name!r} breaks the stability conditions of Section 3.1: "
            f"{report.failure_summary()}",
            StabilityWarning,
            stacklevel=2,
        )
    return report
