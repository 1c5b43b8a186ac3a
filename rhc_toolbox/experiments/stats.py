"""Tests and intervals for the comparisons a study report makes (issue 33).

Every comparative sentence of a report is generated from one of these, never from the
counts alone: two cells *differ* only when the test says so at the report's α, and a
non-significant contrast is worded "no difference detected with n runs per cell",
beside the smallest difference those runs could detect, never "refuted".

- Counts and rates: :class:`Rate` (k of n) with its Clopper–Pearson (exact) or Wilson
  interval (``scipy.stats.binomtest``); :func:`compare_rates`, Fisher's exact test of
  two independent cells (``scipy.stats.fisher_exact``) with the odds ratio's conditional
  maximum-likelihood interval (``scipy.stats.contingency.odds_ratio``), and
  :func:`minimum_detectable`, the smallest change from a cell's rate that Fisher's
  test finds with the given power for the runs each cell has (exact power over both
  binomials).
- Paired seeds: :func:`mcnemar` (exact: the discordant pairs under a fair coin) and
  :func:`compare_paired_rates` for colliding / not per seed, and :func:`compare_paired`
  (Wilcoxon signed-rank, with a paired bootstrap interval of the mean difference) for a
  per-seed value such as the steady error.
- Independent cells' per-run values: :func:`compare_means` (Mann–Whitney U, with a
  bootstrap interval of the difference of the means).
- :func:`mean_interval`: a bootstrap interval of a mean (``scipy.stats.bootstrap``,
  BCa, a fixed seed so a report is the same each time it is written).
- :func:`holm`: Holm's step-down adjustment, where a report makes several contrasts;
  :func:`holm_adjusted` applies it to contrasts, and :func:`verdict` turns them into a
  claim's verdict (reproduced, contradicted or not shown; never "refuted").
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any, Protocol, Self, TypeVar

import numpy as np
import numpy.typing as npt
from scipy import stats
from scipy.stats.contingency import odds_ratio

__all__ = [
    "ALPHA",
    "POWER",
    "Contrast",
    "MeanContrast",
    "PairedContrast",
    "PairedRateContrast",
    "Rate",
    "RateContrast",
    "compare_means",
    "compare_paired",
    "compare_paired_rates",
    "compare_rates",
    "detectable_rates",
    "fisher_p_values",
    "fisher_power",
    "holm",
    "holm_adjusted",
    "mcnemar",
    "mean_interval",
    "minimum_detectable",
    "verdict",
]

FloatArray = npt.NDArray[np.float64]

ALPHA = 0.05
"""The reports' significance level (two-sided), before any Holm adjustment."""
POWER = 0.8
"""The power at which a report states the smallest detectable difference."""
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 20261222
"""The bootstrap's resamples and seed: fixed, so a report is the same each time."""


def _check_count(k: int, n: int, what: str = "rate") -> None:
    if isinstance(k, bool) or isinstance(n, bool) or int(k) != k or int(n) != n:
        raise ValueError(f"{what}: counts must be integers (got k = {k!r}, n = {n!r})")
    if n < 1:
        raise ValueError(f"{what}: n must be ≥ 1 (got {n})")
    if not 0 <= k <= n:
        raise ValueError(f"{what}: k must be in [0, n = {n}] (got {k})")


@dataclass(frozen=True)
class Rate:
    """``k`` of ``n`` (runs colliding of the runs of a cell, events of passes, …).

    Attributes
    ----------
    k, n
        The count and the number of trials (0 ≤ k ≤ n, n ≥ 1).
    """

    k: int
    n: int

    def __post_init__(self) -> None:
        _check_count(self.k, self.n)

    @property
    def value(self) -> float:
        """k / n."""
        return self.k / self.n

    def interval(self, confidence: float = 1 - ALPHA, method: str = "exact") -> tuple[float, float]:
        """The rate's two-sided interval: Clopper–Pearson (``"exact"``, the default) or
        Wilson (``"wilson"``)."""
        if method not in ("exact", "wilson"):
            raise ValueError(f"method: must be 'exact' or 'wilson' (got {method!r})")
        if not 0 < confidence < 1:
            raise ValueError(f"confidence: must be in (0, 1) (got {confidence})")
        ci = stats.binomtest(self.k, self.n).proportion_ci(confidence, method=method)
        return float(ci.low), float(ci.high)

    def describe(self, digits: int = 0) -> str:
        """``"17/30 (57 %, 95 % CI 37–75 %)"``."""
        low, high = self.interval()
        pct = f"{{:.{digits}f}}"
        return (
            f"{self.k}/{self.n} ({pct.format(100 * self.value)} %, 95 % CI "
            f"{pct.format(100 * low)}–{pct.format(100 * high)} %)"
        )


class _Judged:
    """What every contrast shares: judged at :attr:`alpha` by :attr:`p_value`, and
    re-judged by a (Holm-)adjusted one. A plain base of the frozen dataclasses below
    (its annotations are theirs to declare as fields)."""

    p_value: float
    alpha: float

    @property
    def differs(self) -> bool:
        """Whether the test tells the cells apart at :attr:`alpha`."""
        return self.p_value < self.alpha

    def adjusted(self, p_value: float) -> Self:
        """The same contrast judged by a (Holm-)adjusted p-value."""
        return dataclasses.replace(self, p_value=p_value)  # type: ignore[type-var]  # every subclass is a dataclass


@dataclass(frozen=True)
class RateContrast(_Judged):
    """Two independent cells' rates compared by Fisher's exact test.

    Attributes
    ----------
    a, b
        The two cells' rates.
    p_value
        Fisher's exact two-sided p-value.
    odds_ratio, odds_interval
        The conditional maximum-likelihood odds ratio of a against b and its 95 %
        interval.
    detectable
        The rates of b's cell that the test would tell from a's rate with
        :data:`POWER` for these cell sizes (below, above a's; ``None`` where no rate
        on that side can be told).
    alpha
        The level the contrast is judged at (after a Holm adjustment where the report
        makes several: then ``p_value`` is the adjusted one).
    """

    a: Rate
    b: Rate
    p_value: float
    odds_ratio: float
    odds_interval: tuple[float, float]
    detectable: tuple[float | None, float | None]
    alpha: float = ALPHA

    @property
    def direction(self) -> int:
        """+1 when a's rate is the higher, −1 when b's, 0 when equal."""
        return int(np.sign(self.a.k * self.b.n - self.b.k * self.a.n))

    def describe(self, unit: str = "run") -> str:
        """The sentence a report prints: "differs (…)" or "no difference detected …";
        ``unit`` names the trials (a run, a corner window, a pass)."""
        counts = f"{self.a.k}/{self.a.n} vs {self.b.k}/{self.b.n}"
        test = f"Fisher's exact p = {_p(self.p_value)}"
        if self.differs:
            low, high = self.odds_interval
            return (
                f"differs ({counts}; {test}; odds ratio {_num(self.odds_ratio)}, "
                f"95 % CI {_num(low)}–{_num(high)})"
            )
        sizes = (
            f"{self.a.n} {unit}{'' if self.a.n == 1 else 's'} per cell"
            if self.a.n == self.b.n
            else f"{self.a.n} and {self.b.n} {unit}s"
        )
        sides = detectable_rates(self.detectable)
        reach = f"; detectable at {100 * POWER:.0f} % power: a rate {sides}"
        return (
            f"no difference detected with {sizes} ({counts}; {test}"
            f"{reach if sides else f'; no rate is detectable with so few {unit}s'})"
        )


def detectable_rates(detectable: tuple[float | None, float | None]) -> str:
    """``"≤ 19 % or ≥ 90 %"``: the sides of :func:`minimum_detectable`'s answer that
    exist, or ``""`` when no rate is detectable."""
    below, above = detectable
    sides = [f"≤ {100 * below:.0f} %"] if below is not None else []
    sides += [f"≥ {100 * above:.0f} %"] if above is not None else []
    return " or ".join(sides)


def compare_rates(a: Rate, b: Rate, alpha: float = ALPHA) -> RateContrast:
    """Fisher's exact test of ``a`` against ``b`` (independent cells), the odds ratio
    with its interval and the rates of ``b``'s cell detectable from ``a``'s."""
    table = np.array([[a.k, a.n - a.k], [b.k, b.n - b.k]])
    p = float(stats.fisher_exact(table).pvalue)
    result = odds_ratio(table, kind="conditional")
    ci = result.confidence_interval(1 - ALPHA)
    return RateContrast(
        a,
        b,
        p,
        float(result.statistic),
        (float(ci.low), float(ci.high)),
        minimum_detectable(a.value, a.n, b.n, alpha),
        alpha,
    )


RELATIVE_TOLERANCE = 1 + 1e-7
"""Tables whose probability is within this factor of the observed one's count as "as
extreme" in the two-sided test, as in ``scipy.stats.fisher_exact``."""


def fisher_p_values(n_a: int, n_b: int) -> FloatArray:
    """Fisher's exact two-sided p-value of every outcome (k_a, k_b) of two cells of
    ``n_a`` and ``n_b`` runs, shape (n_a + 1, n_b + 1): for each total t = k_a + k_b, the
    hypergeometric probability of every table with the margins summed over those no
    more probable than the observed one (times :data:`RELATIVE_TOLERANCE`). The same
    values as ``scipy.stats.fisher_exact`` (tested on every table up to 15 + 15 runs),
    for every outcome at once, which the power needs."""
    out = np.ones((n_a + 1, n_b + 1))
    total = n_a + n_b
    for t in range(total + 1):
        k_a = np.arange(max(0, t - n_b), min(n_a, t) + 1)
        pmf = stats.hypergeom.pmf(k_a, total, n_a, t)
        extreme = pmf[None, :] <= pmf[:, None] * RELATIVE_TOLERANCE
        out[k_a, t - k_a] = np.minimum(1.0, (extreme * pmf[None, :]).sum(axis=1))
    return out


@cache
def _rejections(n_a: int, n_b: int, alpha: float) -> npt.NDArray[np.bool_]:
    """Whether Fisher's test rejects at ``alpha`` for each outcome (k_a, k_b)."""
    return fisher_p_values(n_a, n_b) < alpha


def fisher_power(p_a: float, p_b: float, n_a: int, n_b: int, alpha: float = ALPHA) -> float:
    """The exact power of Fisher's two-sided test at ``alpha`` for true rates ``p_a``,
    ``p_b`` and cells of ``n_a``, ``n_b`` runs: the probability of a rejection summed
    over every outcome of both binomials."""
    for name, p in (("p_a", p_a), ("p_b", p_b)):
        if not 0 <= p <= 1:
            raise ValueError(f"{name}: must be in [0, 1] (got {p})")
    pmf_a = stats.binom.pmf(np.arange(n_a + 1), n_a, p_a)
    pmf_b = stats.binom.pmf(np.arange(n_b + 1), n_b, p_b)
    return float(pmf_a @ _rejections(n_a, n_b, alpha) @ pmf_b)


def minimum_detectable(
    base: float, n_a: int, n_b: int, alpha: float = ALPHA, power: float = POWER
) -> tuple[float | None, float | None]:
    """The rates of a second cell that Fisher's test tells from ``base`` with ``power``.

    Parameters
    ----------
    base
        The first cell's true rate (a report passes its observed rate).
    n_a, n_b
        The runs of the first and the second cell.

    Returns
    -------
    (below, above)
        The largest rate below ``base`` and the smallest above it detected with at
        least ``power`` (to 0.001), ``None`` on a side where even 0 or 1 is not.
    """
    _check_count(0, n_a, "n_a")
    _check_count(0, n_b, "n_b")
    if not 0 <= base <= 1:
        raise ValueError(f"base: must be in [0, 1] (got {base})")

    def side(far: float) -> float | None:
        if fisher_power(base, far, n_a, n_b, alpha) < power:
            return None
        near = base  # power(near) < power ≤ power(far): bisect
        for _ in range(30):
            mid = (near + far) / 2
            if fisher_power(base, mid, n_a, n_b, alpha) >= power:
                far = mid
            else:
                near = mid
            if abs(far - near) < 1e-3:
                break
        return far

    return side(0.0), side(1.0)


def mcnemar(a: Sequence[bool], b: Sequence[bool]) -> tuple[int, int, float]:
    """McNemar's exact test of paired binary outcomes (one pair per seed).

    Returns
    -------
    (only_a, only_b, p)
        The discordant pairs (true in ``a`` only, in ``b`` only) and the two-sided
        p-value of ``only_a`` of ``only_a + only_b`` under a fair coin (1 without any).
    """
    x, y = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"mcnemar: a and b must be paired 1-D (got {x.shape}, {y.shape})")
    only_a, only_b = int((x & ~y).sum()), int((~x & y).sum())
    if only_a + only_b == 0:
        return 0, 0, 1.0
    return only_a, only_b, float(stats.binomtest(only_a, only_a + only_b, 0.5).pvalue)


@dataclass(frozen=True)
class PairedRateContrast(_Judged):
    """Two cells' binary outcomes on paired seeds (run i of each has the same seed),
    compared by McNemar's exact test.

    Attributes
    ----------
    a, b
        Each cell's rate over the pairs.
    only_a, only_b
        The discordant pairs: seeds where the outcome holds in a only, in b only.
    p_value
        McNemar's exact two-sided p-value (Holm-adjusted where the report says so).
    detectable
        The rates of b's cell detectable from a's as for *independent* cells of these
        sizes (:func:`minimum_detectable`): pairing can only detect smaller ones, so
        this is what the runs are sure to detect.
    """

    a: Rate
    b: Rate
    only_a: int
    only_b: int
    p_value: float
    detectable: tuple[float | None, float | None]
    alpha: float = ALPHA

    @property
    def direction(self) -> int:
        """+1 when a's rate is the higher, −1 when b's, 0 when equal."""
        return int(np.sign(self.a.k - self.b.k))

    def describe(self, unit: str = "seed") -> str:
        """The sentence a report prints: "differs (…)" or "no difference detected …";
        ``unit`` names what is paired (a seed, or a replayed case)."""
        counts = (
            f"{self.a.k}/{self.a.n} vs {self.b.k}/{self.b.n}; {self.only_a} {unit}s in the "
            f"first only, {self.only_b} in the second only; McNemar's exact p = "
            f"{_p(self.p_value)}"
        )
        if self.differs:
            return f"differs ({counts})"
        sides = detectable_rates(self.detectable)
        reach = (
            f"; detectable at {100 * POWER:.0f} % power: a rate {sides}"
            if sides
            else f"; no rate is detectable with so few {unit}s"
        )
        seeds = f"{self.a.n} paired {unit}{'' if self.a.n == 1 else 's'}"
        return f"no difference detected with {seeds} ({counts}{reach})"


def compare_paired_rates(
    a: Sequence[bool], b: Sequence[bool], alpha: float = ALPHA
) -> PairedRateContrast:
    """McNemar's exact test of two cells' outcomes on paired seeds (equal lengths)."""
    only_a, only_b, p = mcnemar(a, b)
    x, y = Rate(int(np.sum(a)), len(a)), Rate(int(np.sum(b)), len(b))
    return PairedRateContrast(
        x, y, only_a, only_b, p, minimum_detectable(x.value, x.n, y.n, alpha), alpha
    )


@dataclass(frozen=True)
class PairedContrast(_Judged):
    """A per-seed value of two cells on paired seeds.

    Attributes
    ----------
    mean_difference, interval
        The mean of a − b over the pairs and its paired bootstrap interval (95 %).
    p_value
        Wilcoxon's signed-rank two-sided p-value (1 when every difference is 0).
    n
        The pairs.
    """

    mean_difference: float
    interval: tuple[float, float]
    p_value: float
    n: int
    alpha: float = ALPHA

    @property
    def direction(self) -> int:
        """+1 when a's mean is the higher, −1 when b's, 0 when equal."""
        return int(np.sign(self.mean_difference))

    def describe(self, unit: str = "", *, scale: float = 1.0, pairs: str = "paired seeds") -> str:
        """The verdict with its numbers; the difference and interval × ``scale`` in
        ``unit`` (e.g. shares as `` points`` with ``scale`` 100), the pairs named
        ``pairs``."""
        low, high = (scale * x for x in self.interval)
        what = (
            f"mean difference {_num(scale * self.mean_difference)}{unit}, 95 % CI "
            f"{_num(low)}–{_num(high)}{unit}; Wilcoxon p = {_p(self.p_value)}; "
            f"{self.n} {pairs}"
        )
        return f"differs ({what})" if self.differs else f"no difference detected ({what})"


def compare_paired(a: Sequence[float], b: Sequence[float], alpha: float = ALPHA) -> PairedContrast:
    """Wilcoxon's signed-rank test of paired values and the bootstrap interval of the
    mean difference."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape or x.ndim != 1 or x.size < 2:
        raise ValueError(
            f"compare_paired: a and b must be paired 1-D with ≥ 2 pairs (got {x.shape}, {y.shape})"
        )
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("compare_paired: every value must be finite")
    d = x - y
    p = 1.0 if not d.any() else float(stats.wilcoxon(x, y).pvalue)
    return PairedContrast(float(d.mean()), mean_interval(d), p, int(d.size), alpha)


@dataclass(frozen=True)
class MeanContrast(_Judged):
    """A per-run value (the steady error, …) of two independent cells.

    Attributes
    ----------
    a_mean, b_mean
        Each cell's mean.
    interval
        The bootstrap interval (95 %, BCa, each cell resampled on its own) of the
        difference of the means, a − b.
    p_value
        The Mann–Whitney U test's two-sided p-value (Holm-adjusted where the report says
        so).
    n_a, n_b
        The runs of each cell.
    """

    a_mean: float
    b_mean: float
    interval: tuple[float, float]
    p_value: float
    n_a: int
    n_b: int
    alpha: float = ALPHA

    @property
    def mean_difference(self) -> float:
        """a's mean − b's."""
        return self.a_mean - self.b_mean

    @property
    def direction(self) -> int:
        """+1 when a's mean is the higher, −1 when b's, 0 when equal."""
        return int(np.sign(self.mean_difference))

    def describe(self, unit: str = "") -> str:
        """ "differs (…)" or "no difference detected with n runs per cell (…)"."""
        low, high = self.interval
        same = self.n_a == self.n_b
        sizes = f"{self.n_a} runs per cell" if same else f"{self.n_a} and {self.n_b} runs"
        what = (
            f"{_num(self.a_mean)}{unit} vs {_num(self.b_mean)}{unit}; difference "
            f"{_num(self.mean_difference)}{unit}, 95 % CI {_num(low)}–{_num(high)}{unit}; "
            f"Mann–Whitney p = {_p(self.p_value)}"
        )
        if self.differs:
            return f"differs ({what}; {sizes})"
        return f"no difference detected with {sizes} ({what})"


def compare_means(a: Sequence[float], b: Sequence[float], alpha: float = ALPHA) -> MeanContrast:
    """The Mann–Whitney U test of two independent cells' per-run values and the
    bootstrap interval of the difference of their means (``scipy.stats``)."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.ndim != 1 or y.ndim != 1 or x.size < 2 or y.size < 2:
        raise ValueError(
            f"compare_means: a and b must be 1-D with ≥ 2 values each (got {x.shape}, {y.shape})"
        )
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("compare_means: every value must be finite")
    p = float(stats.mannwhitneyu(x, y, alternative="two-sided").pvalue)
    difference = float(x.mean() - y.mean())
    if np.all(x == x[0]) and np.all(y == y[0]):
        interval = (difference, difference)
    else:
        interval = _bootstrap((x, y), _difference_of_means)
    return MeanContrast(float(x.mean()), float(y.mean()), interval, p, x.size, y.size, alpha)


def _difference_of_means(u: FloatArray, v: FloatArray, axis: int = -1) -> FloatArray:
    """mean(u) − mean(v) along ``axis`` (vectorised, as ``scipy.stats.bootstrap`` calls it)."""
    return np.asarray(np.mean(u, axis=axis) - np.mean(v, axis=axis), dtype=float)


class Contrast(Protocol):
    """What :func:`holm_adjusted` and :func:`verdict` need of a contrast."""

    @property
    def p_value(self) -> float: ...

    @property
    def differs(self) -> bool: ...

    @property
    def direction(self) -> int: ...

    def adjusted(self, p_value: float) -> Self: ...


C = TypeVar("C", bound=Contrast)


def holm_adjusted(contrasts: Sequence[C]) -> list[C]:
    """The contrasts judged by their Holm-adjusted p-values (a report's several claims)."""
    adjusted = holm([c.p_value for c in contrasts])
    return [c.adjusted(p) for c, p in zip(contrasts, adjusted, strict=True)]


def verdict(contrasts: Sequence[Contrast], expected: int = 1) -> str:
    """The verdict on a claim that every contrast's first cell is the higher
    (``expected`` = 1) or the lower (−1): ``**reproduced**`` when every one differs in
    that direction, ``**contradicted**`` when any differs in the other, and otherwise
    ``**not shown**``: a non-significant contrast never refutes."""
    if contrasts and all(c.differs and c.direction == expected for c in contrasts):
        return "**reproduced**"
    if any(c.differs and c.direction == -expected for c in contrasts):
        return "**contradicted**"
    return "**not shown**"


def _bootstrap(
    samples: tuple[FloatArray, ...],
    statistic: Callable[..., Any],
    confidence: float = 1 - ALPHA,
) -> tuple[float, float]:
    """``scipy.stats.bootstrap``'s BCa interval (:data:`BOOTSTRAP_RESAMPLES`, fixed
    seed), the percentile interval where BCa degenerates."""
    for method in ("BCa", "percentile"):
        result = stats.bootstrap(
            samples,
            statistic,
            confidence_level=confidence,
            n_resamples=BOOTSTRAP_RESAMPLES,
            method=method,
            rng=np.random.default_rng(BOOTSTRAP_SEED),
        )
        low, high = result.confidence_interval
        if math.isfinite(low) and math.isfinite(high):
            break
    return float(low), float(high)


def mean_interval(
    values: Sequence[float] | FloatArray, confidence: float = 1 - ALPHA
) -> tuple[float, float]:
    """The bootstrap (BCa, :data:`BOOTSTRAP_RESAMPLES`, fixed seed) interval of the mean
    of ``values``; a single point when they are all equal."""
    x = np.asarray(values, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"mean_interval: needs ≥ 2 values (got shape {x.shape})")
    if not np.isfinite(x).all():
        raise ValueError("mean_interval: every value must be finite")
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    return _bootstrap((x,), np.mean, confidence)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given: the i-th smallest p times
    (m − i), made monotone, capped at 1."""
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1 or ((p < 0) | (p > 1) | np.isnan(p)).any():
        raise ValueError(f"holm: p-values must be in [0, 1] (got {list(p_values)})")
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(1.0, np.maximum.accumulate(p[order] * (m - np.arange(m))))
    out = np.empty(m)
    out[order] = adjusted
    return [float(v) for v in out]


def _p(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def _num(x: float) -> str:
    if math.isinf(x):
        return "∞"
    return f"{x:.3g}"
