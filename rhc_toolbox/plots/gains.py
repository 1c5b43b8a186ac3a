"""The admissible region of the terminal-controller gains (K_x, K_ψ) of Eq. 19, from the
closed forms of :mod:`rhc_toolbox.stability.gains`, as data and as a figure.

Eq. 21 (x_e) bounds K_x alone, Eq. 21 (ψ_e) and Eq. 25 bound K_ψ alone, so the region
where all three hold is a rectangle: K_x in the Eq. 21 (x_e) interval, K_ψ in the
intersection of the Eq. 21 (ψ_e) and Eq. 25 intervals. Eq. 24 does not involve the
gains (it bounds u_max against the desired speed and the current) and is reported
beside the region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.plots.style import new_figure
from rhc_toolbox.stability.gains import GainReport, Interval, check_gains


def intersect(a: Interval, b: Interval, parameter: str, symbol: str) -> Interval:
    """The intersection of two intervals of one parameter (open where either end is)."""
    if a.low > b.low or (a.low == b.low and a.low_open):
        low, low_open = a.low, a.low_open
    else:
        low, low_open = b.low, b.low_open
    if a.high < b.high or (a.high == b.high and a.high_open):
        high, high_open = a.high, a.high_open
    else:
        high, high_open = b.high, b.high_open
    return Interval(parameter, symbol, low, high, low_open, high_open)


@dataclass(frozen=True)
class GainRegion:
    """Admissible gains of a scenario (others fixed), from the closed forms.

    Attributes
    ----------
    k_x
        K_x with γK_x − q_x − r_uK_x² ≥ 0 (Eq. 21, x_e).
    k_psi_eq21
        K_ψ with γK_ψ − q_ψ − r_ωK_ψ² ≥ 0 (Eq. 21, ψ_e).
    k_psi_eq25
        0 < K_ψ ≤ (ω_max − sup|ω_jd|)/π (Eq. 25).
    point
        The scenario's (K_x, K_ψ).
    eq24_holds
        Whether Eq. 24 (u_max ≥ 2·sup(u_jd + V_c), independent of the gains) holds.
    """

    k_x: Interval
    k_psi_eq21: Interval
    k_psi_eq25: Interval
    point: tuple[float, float]
    eq24_holds: bool

    @property
    def k_psi(self) -> Interval:
        """K_ψ where both Eq. 21 (ψ_e) and Eq. 25 hold."""
        return intersect(self.k_psi_eq21, self.k_psi_eq25, "controller.K_psi", "K_ψ")

    def contains(self, k_x: float, k_psi: float) -> bool:
        """Whether (K_x, K_ψ) satisfies Eq. 21 (both) and Eq. 25."""
        return self.k_x.contains(k_x) and self.k_psi.contains(k_psi)

    def violated(self, k_x: float, k_psi: float) -> list[str]:
        """The conditions (K_x, K_ψ) breaks, by name."""
        out = []
        if not self.k_x.contains(k_x):
            out.append("Eq. 21 (x_e)")
        if not self.k_psi_eq21.contains(k_psi):
            out.append("Eq. 21 (ψ_e)")
        if not self.k_psi_eq25.contains(k_psi):
            out.append("Eq. 25")
        return out


def _interval(report: GainReport, name: str, parameter: str) -> Interval:
    condition = next(c for c in report.conditions if c.name == name)
    return next(i for i in condition.admissible if i.parameter == parameter)


def admissible_gains(scenario: Scenario) -> GainRegion:
    """The admissible (K_x, K_ψ) of ``scenario`` (the other parameters fixed).

    Uses :func:`rhc_toolbox.stability.gains.check_gains` without its random checks, so the
    intervals are exactly those ``rhc-toolbox check-gains`` prints.
    """
    report = check_gains(scenario, symbolic_points=0, empirical_samples=0)
    eq24 = next(c for c in report.conditions if c.name == "Eq. 24")
    c = scenario.controller
    return GainRegion(
        k_x=_interval(report, "Eq. 21 (x_e)", "controller.K_x"),
        k_psi_eq21=_interval(report, "Eq. 21 (ψ_e)", "controller.K_psi"),
        k_psi_eq25=_interval(report, "Eq. 25", "controller.K_psi"),
        point=(c.K_x, c.K_psi),
        eq24_holds=eq24.holds,
    )


def _limits(interval: Interval, value: float) -> tuple[float, float]:
    finite = [v for v in (interval.low, interval.high, value) if math.isfinite(v) and v > 0]
    return min(finite) / 5.0, max(finite) * 5.0


def _clip(interval: Interval, limits: tuple[float, float]) -> tuple[float, float] | None:
    if interval.is_empty:
        return None
    low, high = max(interval.low, limits[0]), min(interval.high, limits[1])
    return (low, high) if low < high else None


def plot_gain_regions(
    scenario: Scenario,
    k_x_limits: tuple[float, float] | None = None,
    k_psi_limits: tuple[float, float] | None = None,
) -> Figure:
    """Where the stability conditions hold over (K_x, K_ψ), the scenario's gains marked.

    Parameters
    ----------
    scenario
        The scenario; its γ, Q, R, ω_max and desired motion fix the intervals, its
        K_x, K_ψ are the marked point.
    k_x_limits, k_psi_limits
        Axis limits (log scale); by default a factor 5 around the interval ends and the
        point.

    Returns
    -------
    Figure
        Shaded: the K_x band of Eq. 21 (x_e), the K_ψ bands of Eq. 21 (ψ_e) and of
        Eq. 25 (hatched), and the admissible rectangle where all three hold (a
        :class:`~matplotlib.patches.Rectangle` with ``gid="admissible"``). The point
        (``gid="scenario"``) is a green star inside it, a red cross outside, labelled
        with the conditions it breaks; the title states Eq. 24, which no gain changes.
    """
    region = admissible_gains(scenario)
    kx, kpsi = region.point
    x_lim = k_x_limits or _limits(region.k_x, kx)
    y_lim = k_psi_limits or _limits(
        region.k_psi if not region.k_psi.is_empty else region.k_psi_eq21, kpsi
    )
    fig = new_figure(6.5, 5.0)
    ax = fig.add_subplot()
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(*x_lim)
    ax.set_ylim(*y_lim)
    span = _clip(region.k_x, x_lim)
    if span:
        ax.axvspan(*span, color="tab:blue", alpha=0.12, lw=0, label=f"Eq. 21 (x_e): {region.k_x}")
    span = _clip(region.k_psi_eq21, y_lim)
    if span:
        ax.axhspan(
            *span, color="tab:green", alpha=0.12, lw=0, label=f"Eq. 21 (ψ_e): {region.k_psi_eq21}"
        )
    span = _clip(region.k_psi_eq25, y_lim)
    if span:
        ax.axhspan(
            *span,
            fill=False,
            hatch="//",
            edgecolor="tab:purple",
            lw=0,
            alpha=0.5,
            label=f"Eq. 25: {region.k_psi_eq25}",
        )
    x_span, y_span = _clip(region.k_x, x_lim), _clip(region.k_psi, y_lim)
    if x_span and y_span:
        ax.add_patch(
            Rectangle(
                (x_span[0], y_span[0]),
                x_span[1] - x_span[0],
                y_span[1] - y_span[0],
                facecolor="0.35",
                alpha=0.3,
                edgecolor="k",
                lw=1.2,
                gid="admissible",
                label="admissible: Eq. 21 (both) and Eq. 25",
            )
        )
    broken = region.violated(kx, kpsi)
    inside = not broken
    ax.plot(
        [kx],
        [kpsi],
        marker="*" if inside else "X",
        ms=14,
        ls="none",
        color="tab:green" if inside else "tab:red",
        markeredgecolor="k",
        gid="scenario",
        label=f"scenario K_x = {kx:g}, K_ψ = {kpsi:g}: "
        + ("admissible" if inside else "breaks " + ", ".join(broken)),
    )
    ax.set_xlabel("K_x (Eq. 19)")
    ax.set_ylabel("K_ψ (Eq. 19)")
    ax.set_title(
        f"{scenario.name}: admissible terminal gains; Eq. 24 "
        + ("holds" if region.eq24_holds else "FAILS")
        + " (independent of the gains)",
        fontsize=9,
    )
    fig.legend(fontsize=7, loc="outside lower center", ncol=2)
    ax.grid(alpha=0.3, which="both")
    return fig
