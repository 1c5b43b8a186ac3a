"""rhc_toolbox.experiments.stats against hand-computed values, closed forms and the
counts the referee of issue 33 quoted (Fisher p = 0.001, 1.5e-5 and 0.44; 30 runs per
cell detect a fall from 17 to about 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from rhc_toolbox.experiments.stats import (
    Rate,
    compare_means,
    compare_paired,
    compare_paired_rates,
    compare_rates,
    fisher_p_values,
    fisher_power,
    holm,
    holm_adjusted,
    mcnemar,
    mean_interval,
    minimum_detectable,
    verdict,
)


def test_fisher_of_the_smallest_perfect_table_is_the_hand_sum() -> None:
    """[[3, 0], [0, 3]]: of the C(6, 3) = 20 tables with these margins, the observed and
    its mirror are the two least likely (1/20 each): p = 0.1."""
    c = compare_rates(Rate(3, 3), Rate(0, 3))
    assert c.p_value == pytest.approx(0.1, abs=1e-12)
    assert not c.differs
    assert math.isinf(c.odds_ratio)


@pytest.mark.parametrize(
    ("a", "b", "p"),
    [((17, 30), (4, 30), 0.001), ((19, 90), (1, 90), 1.5e-5), ((17, 30), (13, 30), 0.44)],
)
def test_the_referees_contrasts(a: tuple[int, int], b: tuple[int, int], p: float) -> None:
    c = compare_rates(Rate(*a), Rate(*b))
    assert c.p_value == pytest.approx(p, rel=0.1)
    assert c.differs == (p < 0.05)


def test_every_outcomes_p_value_is_scipys() -> None:
    for n_a in (1, 2, 5, 15):
        for n_b in (1, 3, 8, 15):
            got = fisher_p_values(n_a, n_b)
            for k_a in range(n_a + 1):
                for k_b in range(n_b + 1):
                    table = [[k_a, n_a - k_a], [k_b, n_b - k_b]]
                    want = scipy_stats.fisher_exact(table).pvalue
                    assert got[k_a, k_b] == pytest.approx(want, abs=1e-12), (table, n_a, n_b)


def test_power_by_hand_for_one_run_per_cell() -> None:
    """With one run per cell no outcome rejects (every p-value is 1): power 0."""
    assert fisher_power(0.0, 1.0, 1, 1) == 0.0
    # 3 + 3 runs: only the two perfect tables give p = 0.1; nothing rejects at 0.05 and
    # everything at 0.2: power = P(3, 0) + P(0, 3)
    assert fisher_power(0.9, 0.1, 3, 3, alpha=0.05) == 0.0
    assert fisher_power(0.9, 0.1, 3, 3, alpha=0.2) == pytest.approx(0.9**3 * 0.9**3 + 0.1**6)


def test_the_detectable_fall_from_17_of_30_is_to_about_6() -> None:
    below, above = minimum_detectable(17 / 30, 30, 30)
    assert below is not None and above is not None
    assert 5 / 30 <= below <= 7 / 30
    assert fisher_power(17 / 30, below, 30, 30) >= 0.8
    assert fisher_power(17 / 30, below + 0.01, 30, 30) < 0.8
    assert above > 0.85
    # more runs detect smaller differences
    assert minimum_detectable(17 / 30, 100, 100)[0] > below  # type: ignore[operator]


def test_nothing_is_detectable_with_too_few_runs_and_the_wording_says_so() -> None:
    assert minimum_detectable(0.5, 2, 2) == (None, None)
    text = compare_rates(Rate(1, 2), Rate(1, 2)).describe()
    assert text.startswith("no difference detected with 2 runs per cell")
    assert "no rate is detectable" in text
    assert "refuted" not in text


def test_the_wording_of_a_difference_and_of_none() -> None:
    differs = compare_rates(Rate(17, 30), Rate(4, 30)).describe()
    assert differs.startswith("differs (17/30 vs 4/30; Fisher's exact p = 9.2e-04; odds ratio")
    none = compare_rates(Rate(17, 30), Rate(13, 30)).describe()
    assert none.startswith("no difference detected with 30 runs per cell (17/30 vs 13/30;")
    assert "detectable at 80 % power: a rate ≤ 19 % or ≥ 90 %" in none
    unequal = compare_rates(Rate(5, 10), Rate(4, 12)).describe()
    assert "with 10 and 12 runs" in unequal


def test_clopper_pearson_at_the_edges_is_the_closed_form() -> None:
    """k = 0: the upper bound is 1 − (α/2)^(1/n); k = n: the lower is (α/2)^(1/n)."""
    for n in (1, 7, 30):
        assert Rate(0, n).interval() == pytest.approx((0.0, 1 - 0.025 ** (1 / n)))
        assert Rate(n, n).interval() == pytest.approx((0.025 ** (1 / n), 1.0))


def test_wilson_is_the_closed_form() -> None:
    k, n, z = 17, 30, scipy_stats.norm.ppf(0.975)
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    assert Rate(k, n).interval(method="wilson") == pytest.approx((centre - half, centre + half))
    assert Rate(17, 30).describe() == "17/30 (57 %, 95 % CI 37–75 %)"


@pytest.mark.parametrize(
    ("k", "n", "message"),
    [(-1, 5, r"k must be in \[0, n = 5\]"), (6, 5, "k must be in"), (0, 0, "n must be ≥ 1"),
     (1.5, 4, "integers"), (True, 4, "integers")],
)  # fmt: skip
def test_a_bad_count_is_a_value_error_naming_it(k: float, n: int, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Rate(k, n)  # type: ignore[arg-type]


def test_bad_options_are_value_errors() -> None:
    with pytest.raises(ValueError, match="method"):
        Rate(1, 2).interval(method="wald")
    with pytest.raises(ValueError, match="confidence"):
        Rate(1, 2).interval(confidence=1.0)
    with pytest.raises(ValueError, match="base"):
        minimum_detectable(1.5, 3, 3)
    with pytest.raises(ValueError, match="p_b"):
        fisher_power(0.5, -0.1, 3, 3)


def test_mcnemar_counts_only_the_discordant_pairs() -> None:
    """6 seeds collide in a only, none in b only: p = 2 · 0.5⁶; concordant pairs do not
    count."""
    a = [True] * 6 + [True, False, False]
    b = [False] * 6 + [True, False, False]
    assert mcnemar(a, b) == (6, 0, pytest.approx(2 * 0.5**6))
    assert mcnemar([True, False], [True, False]) == (0, 0, 1.0)
    assert mcnemar([True, False, True], [False, True, False])[:2] == (2, 1)
    with pytest.raises(ValueError, match="paired"):
        mcnemar([True], [True, False])


def test_wilcoxon_of_all_positive_differences_is_the_exact_tail() -> None:
    """Six positive differences: the exact two-sided p = 2 / 2⁶."""
    c = compare_paired([1.0, 2.0, 3.0, 4.0, 5.0, 6.5], [0.0] * 6)
    assert c.p_value == pytest.approx(2 / 64)
    assert c.differs and c.n == 6
    assert c.mean_difference == pytest.approx(21.5 / 6)
    low, high = c.interval
    assert low < c.mean_difference < high
    same = compare_paired([1.0, 2.0], [1.0, 2.0])
    assert same.p_value == 1.0 and same.interval == (0.0, 0.0)
    assert same.describe().startswith("no difference detected (mean difference 0")
    shares = compare_paired([0.5] * 4 + [0.75] * 4, [0.25] * 8)
    assert shares.describe(" points", scale=100.0, pairs="cases").startswith(
        "differs (mean difference 37.5 points, 95 % CI "
    ) and shares.describe(" points", scale=100.0, pairs="cases").endswith("; 8 cases)")


def test_the_bootstrap_interval_is_fixed_and_covers_the_mean() -> None:
    x = np.random.default_rng(1).normal(3.0, 1.0, 40)
    a, b = mean_interval(x), mean_interval(x)
    assert a == b  # the same report each time
    assert a[0] < x.mean() < a[1]
    # about ±1.96 σ/√n around the mean for normal data (loose: a bootstrap)
    half = 1.96 * x.std(ddof=1) / math.sqrt(x.size)
    assert a[1] - a[0] == pytest.approx(2 * half, rel=0.25)
    assert mean_interval([2.0, 2.0, 2.0]) == (2.0, 2.0)
    with pytest.raises(ValueError, match="≥ 2 values"):
        mean_interval([1.0])
    with pytest.raises(ValueError, match="finite"):
        mean_interval([1.0, math.nan])


def test_holm_by_hand() -> None:
    """p = (0.01, 0.04, 0.03): sorted 0.01·3 = 0.03, 0.03·2 = 0.06, 0.04·1 → 0.06."""
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
    assert holm([]) == []
    with pytest.raises(ValueError, match="holm"):
        holm([0.5, 1.2])


def test_paired_rates_are_judged_by_mcnemar_and_worded_by_it() -> None:
    a = [True] * 7 + [False] * 23
    b = [True] * 3 + [False] * 27  # the 3 are also in a: 4 seeds in a only
    c = compare_paired_rates(a, b)
    assert (c.a.k, c.b.k, c.only_a, c.only_b) == (7, 3, 4, 0)
    assert c.p_value == pytest.approx(2 * 0.5**4)  # 0.125
    assert not c.differs and c.direction == 1
    text = c.describe()
    assert text.startswith("no difference detected with 30 paired seeds (7/30 vs 3/30; 4 seeds")
    assert "McNemar's exact p = 0.12" in text and "detectable at 80 % power" in text
    strong = compare_paired_rates([True] * 8 + [False] * 4, [False] * 12)
    assert strong.differs and strong.describe().startswith("differs (8/12 vs 0/12; 8 seeds")
    assert not strong.adjusted(0.2).differs  # judged by the adjusted p-value
    assert (
        compare_paired_rates([False], [True])
        .describe()
        .startswith("no difference detected with 1 paired seed (")
    )
    assert compare_paired_rates([False, True], [True, False]).direction == 0


def test_independent_cells_separated_completely_give_mann_whitneys_exact_p() -> None:
    """Five runs against five, every value of a below every value of b: of the C(10, 5)
    = 252 equally likely rankings, this one and its mirror are the most extreme, so the
    two-sided exact p = 2/252; the mean difference is −5 and its interval excludes 0."""
    c = compare_means([1.0, 2.0, 3.0, 4.0, 5.0], [6.0, 7.0, 8.0, 9.0, 10.0])
    assert c.p_value == pytest.approx(2 / 252)
    assert c.mean_difference == -5.0 and c.direction == -1 and c.differs
    low, high = c.interval
    assert low < -5.0 < high < 0.0
    assert c.describe().startswith("differs (3 vs 8; difference -5, 95 % CI")
    assert c.describe().endswith("Mann–Whitney p = 0.0079; 5 runs per cell)")
    assert (
        compare_means([1.0, 2.0], [1.0, 2.0, 3.0])
        .describe()
        .startswith("no difference detected with 2 and 3 runs (1.5 vs 2;")
    )
    flat = compare_means([2.0, 2.0], [1.0, 1.0])
    assert flat.interval == (1.0, 1.0)
    with pytest.raises(ValueError, match="≥ 2 values each"):
        compare_means([1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        compare_means([1.0, math.inf], [1.0, 2.0])


def test_a_claim_is_reproduced_only_when_every_contrast_differs_its_way() -> None:
    """Holm over (0.01, 0.04, 0.03) gives (0.03, 0.06, 0.06): one contrast stays
    significant. "a collides more" is then reproduced by it alone, not shown by the
    three (two no longer differ), and contradicted by one that differs the other way;
    no contrast at all shows nothing."""
    up = compare_rates(Rate(9, 10), Rate(1, 10))  # p ≈ 0.0011
    down = compare_rates(Rate(1, 10), Rate(9, 10))
    flat = compare_rates(Rate(5, 10), Rate(5, 10))
    assert up.direction == 1 and down.direction == -1 and flat.direction == 0
    assert verdict([up]) == "**reproduced**"
    assert verdict([up], expected=-1) == "**contradicted**"
    assert verdict([up, flat]) == "**not shown**"
    assert verdict([up, down]) == "**contradicted**"
    assert verdict([]) == "**not shown**"
    adjusted = holm_adjusted([up.adjusted(0.01), up.adjusted(0.04), up.adjusted(0.03)])
    assert [c.p_value for c in adjusted] == pytest.approx([0.03, 0.06, 0.06])
    assert verdict(adjusted[:1]) == "**reproduced**" and verdict(adjusted) == "**not shown**"
    assert adjusted[0].a == up.a and adjusted[0].odds_ratio == up.odds_ratio
