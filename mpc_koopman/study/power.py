"""Effect sizes and statistical power: was an effect absent, or was the study too small?

For the one-way ANOVA over k groups: Cohen's f = sqrt(eta^2 / (1 - eta^2)), and the power
of the F test at effect f with N observations in all, from the noncentral F distribution with
noncentrality f^2 N (as G*Power and ``statsmodels``' ``FTestAnovaPower``, against which it is
tested). For two groups: Cohen's d with the pooled standard deviation, and the power of the
two-sided Student t-test from the noncentral t distribution (``TTestIndPower``). The
participants a study would need for 80 % power is the smallest equal group size that
reaches it.

:func:`judge_null` says of an effect that was not found whether it is absent or the study
lacked the power to see it, from the confidence interval of the mean difference: an
interval that excludes every effect of at least :data:`SMALLEST_OF_INTEREST` (Cohen's d, a
"medium" effect) says absent; one that holds 0 and such effects says underpowered; one that
excludes 0 (uncorrected) says present, though the ANOVA or Holm's correction did not find it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import special  # (not scipy.stats: importing it costs a second at every start)

from mpc_koopman.core.validation import check_scalar

__all__ = [
    "cohens_f",
    "cohens_d",
    "anova_power",
    "ttest_power",
    "n_for_power",
    "mean_difference_ci",
    "judge_null",
    "power_summary",
    "null_verdict",
    "SMALLEST_OF_INTEREST",
    "TARGET_POWER",
]

SMALLEST_OF_INTEREST = 0.5  # Cohen's d of an effect worth finding (a "medium" effect)
TARGET_POWER = 0.8
MAX_N = 100_000  # the search for a group size stops here (None: not reachable)


def cohens_f(eta_squared: float) -> float:
    """Cohen's f of an ANOVA's eta^2 (in [0, 1]): inf for eta^2 = 1, NaN for NaN."""
    if not math.isfinite(eta_squared):
        return math.nan
    check_scalar(eta_squared, "eta_squared", low=0.0, high=1.0)
    return math.inf if eta_squared == 1.0 else math.sqrt(eta_squared / (1.0 - eta_squared))


def cohens_d(x: ArrayLike, y: ArrayLike) -> float:
    """Cohen's d of ``mean(x) - mean(y)`` over the pooled standard deviation (ddof 1); NaN
    with fewer than 2 values in a group or no spread at all."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 2 or y.size < 2:
        return math.nan
    pooled = ((x.size - 1) * x.var(ddof=1) + (y.size - 1) * y.var(ddof=1)) / (x.size + y.size - 2)
    if pooled <= 0.0:
        return math.nan
    return float((x.mean() - y.mean()) / math.sqrt(pooled))


def anova_power(f: float, k: int, n_total: int, alpha: float = 0.05) -> float:
    """Power of the one-way ANOVA F test at effect ``f`` for ``k`` groups and ``n_total``
    observations (NaN when f is not finite or n_total <= k)."""
    if not math.isfinite(f) or n_total <= k or k < 2:
        return math.nan
    df_b, df_w = k - 1, n_total - k
    crit = special.fdtri(df_b, df_w, 1.0 - alpha)
    return float(1.0 - special.ncfdtr(df_b, df_w, f * f * n_total, crit))


def ttest_power(d: float, n1: int, n2: int, alpha: float = 0.05) -> float:
    """Power of the two-sided two-sample Student t-test at effect ``d`` (NaN when d is not
    finite or a group has fewer than 2)."""
    if not math.isfinite(d) or n1 < 2 or n2 < 2:
        return math.nan
    df = n1 + n2 - 2
    nc = abs(d) * math.sqrt(n1 * n2 / (n1 + n2))
    crit = special.stdtrit(df, 1.0 - alpha / 2)
    return float(1.0 - special.nctdtr(df, nc, crit) + special.nctdtr(df, nc, -crit))


def n_for_power(power_of_n: Callable[[int], float], power: float = TARGET_POWER) -> int | None:
    """The smallest group size n >= 2 with ``power_of_n(n) >= power`` (power grows with n),
    or None when none up to :data:`MAX_N` does (or the effect is 0 or not finite)."""
    high = 2
    while not power_of_n(high) >= power:  # doubling (noncentral tails are slow and inexact
        if high >= MAX_N:  # far out, so the search stays near the answer); NaN never reaches
            return None
        high = min(2 * high, MAX_N)
    low = max(2, high // 2)
    while low < high:
        mid = (low + high) // 2
        if power_of_n(mid) >= power:
            high = mid
        else:
            low = mid + 1
    return low


def mean_difference_ci(x: ArrayLike, y: ArrayLike, level: float = 0.95) -> tuple[float, float]:
    """The Student confidence interval of ``mean(x) - mean(y)`` (pooled variance):
    ``(low, high)``, NaN each with fewer than 2 values in a group."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 2 or y.size < 2:
        return math.nan, math.nan
    df = x.size + y.size - 2
    pooled = ((x.size - 1) * x.var(ddof=1) + (y.size - 1) * y.var(ddof=1)) / df
    half = special.stdtrit(df, 1 - (1 - level) / 2) * math.sqrt(pooled * (1 / x.size + 1 / y.size))
    diff = float(x.mean() - y.mean())
    return diff - half, diff + half


def judge_null(
    x: ArrayLike, y: ArrayLike, smallest: float = SMALLEST_OF_INTEREST
) -> tuple[str, tuple[float, float], float]:
    """Of a difference ``mean(x) - mean(y)`` that the study's tests did not find: ``"present"``
    when its 95 % interval (uncorrected) excludes 0 all the same, ``"absent"`` when it
    excludes every effect of at least ``smallest`` pooled standard deviations either way,
    ``"underpowered"`` when it holds 0 and such an effect, ``"-"`` without enough data.
    Returns ``(verdict, (low, high), smallest in the measure's units)``.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    low, high = mean_difference_ci(x, y)
    if not (math.isfinite(low) and math.isfinite(high)):
        return "-", (low, high), math.nan
    df = x.size + y.size - 2
    sd = math.sqrt(((x.size - 1) * x.var(ddof=1) + (y.size - 1) * y.var(ddof=1)) / df)
    bound = smallest * sd
    if low > 0.0 or high < 0.0:
        verdict = "present"
    else:
        verdict = "absent" if -bound < low and high < bound else "underpowered"
    return verdict, (low, high), bound


def _finite(values: ArrayLike) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    result: np.ndarray = arr[np.isfinite(arr)]
    return result


def _equal_groups_power(d: float, alpha: float, n: int) -> float:
    """:func:`ttest_power` at effect ``d`` with ``n`` in each of the two groups."""
    return ttest_power(d, n, n, alpha)


def _none(value: float | None) -> float | None:
    return value if value is None or math.isfinite(value) else None


def power_summary(
    groups: Mapping[str, ArrayLike],
    anova: Mapping[str, Any],
    against: str = "user",
    alpha: float = 0.05,
) -> dict[str, Any]:
    """Effect sizes and power of one measure (JSON-ready; NaN and inf as None).

    Parameters
    ----------
    groups : mapping of str to array_like
        The values per paradigm the ANOVA was run on.
    anova : dict
        Its :class:`~mpc_koopman.study.stats.AnovaResult` as a dict (``eta_squared``, ``groups``,
        ``df_within``).
    against : str
        The group each other one is compared with (User Control).

    Returns
    -------
    dict
        ``cohens_f``, ``power`` (at the observed f), ``n_per_group_80`` (None: out of reach),
        and ``pairs``: per other group, ``d``, ``power``, ``n_per_group_80``, ``ci`` (of the
        difference from ``against``) and ``verdict`` (:func:`judge_null`).
    """
    tested = list(anova.get("groups") or [])
    k = len(tested)
    eta2 = anova.get("eta_squared")
    f = cohens_f(eta2) if eta2 is not None else math.nan
    n_total = (anova.get("df_within") or 0) + k
    out: dict[str, Any] = {
        "cohens_f": _none(f),
        "power": _none(anova_power(f, k, n_total, alpha)),
        "n_per_group_80": n_for_power(lambda n: anova_power(f, k, k * n, alpha)),
        "pairs": {},
    }
    if against not in groups:
        return out
    y = _finite(groups[against])
    for name, values in groups.items():
        if name == against:
            continue
        x = _finite(values)
        d = cohens_d(x, y)
        verdict, (low, high), _ = judge_null(x, y)
        out["pairs"][name] = {
            "d": _none(d),
            "power": _none(ttest_power(d, x.size, y.size, alpha)),
            "n_per_group_80": n_for_power(partial(_equal_groups_power, d, alpha)),
            "ci": [_none(low), _none(high)],
            "verdict": verdict,
        }
    return out


def null_verdict(summary: Mapping[str, Any]) -> str:
    """A line on a non-significant result: the ANOVA's power at the observed effect, the
    participants per group 80 % power would need, and per pair whether the effect is absent
    or the study underpowered (its interval)."""
    f, power, n80 = summary["cohens_f"], summary["power"], summary["n_per_group_80"]
    parts = []
    if f is not None and power is not None:
        need = f"{n80} per group" if n80 is not None else "out of reach"
        parts.append(f"power {power:.2f} at the observed f = {f:.2f} (80 % needs {need})")
    for name, pair in summary["pairs"].items():
        low, high = pair["ci"]
        if low is not None and high is not None:
            parts.append(f"{name} - user {pair['verdict']} [{low:.3g}, {high:.3g}]")
    return "; ".join(parts)
