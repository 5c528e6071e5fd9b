"""Effect sizes and power, against statsmodels' power classes and constructed data."""

import math

import numpy as np
import pytest
from statsmodels.stats.power import FTestAnovaPower, TTestIndPower

from mpc_koopman.study.power import (
    anova_power,
    cohens_d,
    cohens_f,
    judge_null,
    mean_difference_ci,
    n_for_power,
    ttest_power,
)


@pytest.mark.parametrize("f, k, n", [(0.1, 4, 64), (0.25, 4, 40), (0.4, 3, 30), (0.8, 2, 10)])
def test_anova_power_equals_statsmodels(f, k, n):
    want = FTestAnovaPower().power(effect_size=f, nobs=n, alpha=0.05, k_groups=k)
    assert anova_power(f, k, n) == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("d, n1, n2", [(0.2, 16, 16), (0.5, 20, 30), (1.0, 8, 8), (-0.7, 12, 9)])
def test_ttest_power_equals_statsmodels(d, n1, n2):
    want = TTestIndPower().power(effect_size=abs(d), nobs1=n1, alpha=0.05, ratio=n2 / n1)
    assert ttest_power(d, n1, n2) == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("d", [0.3, 0.5, 0.8])
def test_the_group_size_for_80_percent_power_is_statsmodels_rounded_up(d):
    want = TTestIndPower().solve_power(effect_size=d, alpha=0.05, power=0.8)
    n = n_for_power(lambda n: ttest_power(d, n, n))
    assert n == math.ceil(want)
    assert ttest_power(d, n, n) >= 0.8 > ttest_power(d, n - 1, n - 1)


def test_anova_group_size_and_the_unreachable_cases():
    f = 0.25
    n = n_for_power(lambda n: anova_power(f, 4, 4 * n))
    want = FTestAnovaPower().solve_power(effect_size=f, alpha=0.05, power=0.8, k_groups=4)
    assert n == math.ceil(want / 4)
    assert n_for_power(lambda n: anova_power(0.0, 4, 4 * n)) is None
    assert n_for_power(lambda n: math.nan) is None


def test_effect_sizes_of_constructed_data():
    x, y = np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.0, 1.0, 2.0, 3.0])
    assert cohens_d(x, y) == pytest.approx(1.0 / np.std(x, ddof=1))
    assert math.isnan(cohens_d([1.0], y)) and math.isnan(cohens_d([1.0, 1.0], [1.0, 1.0]))
    assert cohens_f(0.2) == pytest.approx(0.5) and cohens_f(1.0) == math.inf
    assert math.isnan(cohens_f(math.nan))


def test_the_difference_interval_is_students():
    rng = np.random.default_rng(1)
    x, y = rng.normal(1.0, 1.0, 30), rng.normal(0.0, 1.0, 25)
    from scipy import stats

    res = stats.ttest_ind(x, y)
    low, high = mean_difference_ci(x, y)
    ci = res.confidence_interval(0.95)
    assert (low, high) == pytest.approx((ci.low, ci.high), rel=1e-12)


def test_a_null_result_is_absent_when_narrow_and_underpowered_when_wide():
    rng = np.random.default_rng(2)
    big_x = rng.normal(0.0, 1.0, 2000)
    big_y = rng.permutation(big_x)  # the same values: a difference of 0, +-0.06 sd
    assert judge_null(big_x, big_y)[0] == "absent"
    small_x, small_y = rng.normal(0.0, 1.0, 5), rng.normal(0.0, 1.0, 5)
    verdict, (low, high), bound = judge_null(small_x, small_y)
    assert verdict == "underpowered" and (high - low) > 2 * bound
    assert judge_null([1.0], [2.0])[0] == "-"
    shifted = rng.normal(1.0, 1.0, 200)
    assert judge_null(shifted, rng.normal(0.0, 1.0, 200))[0] == "present"
