"""The study's statistics: a one-way ANOVA per measure and Holm-corrected pairwise t-tests.

As in the paper: per measure, a one-way ANOVA over the groups (the paradigms); when it is
significant at ``alpha`` (0.05), Student t-tests (equal variances) between every pair of
groups, their p-values adjusted by Holm-Bonferroni (:func:`holm`). The statistics are
computed here and the distributions come from ``scipy.special`` (``fdtrc``, ``stdtr``); the
tests check them against ``scipy.stats.f_oneway``, ``scipy.stats.ttest_ind`` and
``statsmodels``' ``multipletests(method="holm")`` (whose default method is Holm-Sidak, not
Holm). Importing those two takes about half a second, more than the rest of a report.

Data rules and degenerate inputs (a result, never an exception):

* Non-finite values (NaN for a measure that is undefined on a trial, such as time on a
  failed one) are dropped first; ``n`` reports what remains.
* A group with fewer than 2 values is left out of the tests and listed in ``excluded`` with
  the reason. With fewer than 2 groups left, the ANOVA is not run: F and p are NaN,
  ``significant`` is False and ``reason`` says why.
* All values identical (zero variance between and within): F and p are NaN, not significant.
* Zero variance within every group but different means: F = inf, p = 0, significant (the
  groups are perfectly separated); the reason notes it. Pairwise tests follow the same rules;
  a pair whose t is undefined (both groups constant and equal) gets NaN and is left out of
  the Holm family.

``to_dict`` gives JSON-ready values: floats, ints, strings, lists, with non-finite floats
written as ``None`` (the ``reason`` says why a value is missing).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from functools import partial
from itertools import combinations
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import special

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_scalar

__all__ = [
    "GroupSummary",
    "AnovaResult",
    "PairwiseResult",
    "Comparison",
    "summarize",
    "anova",
    "pairwise_ttests",
    "compare",
    "compare_all",
    "holm",
]

ALPHA = 0.05


def _json(value: Any) -> Any:
    """Recursively turn a result into JSON-ready Python values (non-finite floats -> None)."""
    if isinstance(value, dict):
        return {str(k): _json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json(v) for v in value]
    if hasattr(value, "__dataclass_fields__"):
        return {f.name: _json(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


class _Result:
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (see the module docstring)."""
        result: dict[str, Any] = _json(self)
        return result


@dataclass
class GroupSummary(_Result):
    """Descriptive statistics of one group's finite values.

    Attributes
    ----------
    n : int
    mean, sd, sem : float
        Mean, sample standard deviation (ddof = 1) and standard error; NaN where undefined.
    n_dropped : int
        Non-finite values left out.
    """

    n: int
    mean: float
    sd: float
    sem: float
    n_dropped: int = 0


@dataclass
class AnovaResult(_Result):
    """One-way ANOVA.

    Attributes
    ----------
    F, p : float
        Statistic and p-value (NaN when not computed).
    df_between, df_within : int
        k - 1 and N - k over the groups tested (0 when not computed).
    eta_squared : float
        Between-group share of the total sum of squares.
    significant : bool
        ``p < alpha``.
    alpha : float
    groups : list of str
        The groups tested.
    excluded : dict of str to str
        Groups left out, with the reason.
    reason : str
        Empty, or why the result is degenerate.
    """

    F: float
    p: float
    df_between: int
    df_within: int
    eta_squared: float
    significant: bool
    alpha: float
    groups: list[str]
    excluded: dict[str, str] = field(default_factory=dict)
    reason: str = ""


@dataclass
class PairwiseResult(_Result):
    """A Student t-test between two groups, Holm-adjusted within its family.

    Attributes
    ----------
    a, b : str
        Group names; ``mean_diff = mean(a) - mean(b)``.
    t, p : float
        Statistic and unadjusted p-value.
    df : int
        n_a + n_b - 2.
    p_holm : float
        Holm-adjusted p-value (NaN when the pair is out of the family).
    alpha_holm : float
        The step-down threshold ``alpha / (m - rank)`` this pair's raw p faced (rank 0 = the
        smallest p); reject iff every smaller-ranked pair was rejected and ``p <= alpha_holm``,
        which is the same as ``p_holm <= alpha``.
    significant : bool
    reason : str
    """

    a: str
    b: str
    mean_diff: float
    t: float
    p: float
    df: int
    p_holm: float
    alpha_holm: float
    significant: bool
    reason: str = ""


@dataclass
class Comparison(_Result):
    """A measure's ANOVA, its post-hoc tests (empty unless the ANOVA is significant), and the
    group summaries.

    Attributes
    ----------
    measure : str
    summary : dict of str to GroupSummary
    anova : AnovaResult
    posthoc : list of PairwiseResult
    """

    measure: str
    summary: dict[str, GroupSummary]
    anova: AnovaResult
    posthoc: list[PairwiseResult]


def _clean(groups: Mapping[str, ArrayLike]) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """Finite float arrays per group, in the given order, and the number dropped per group."""
    if not hasattr(groups, "items"):
        raise ArgumentError(
            f"groups must be a mapping of group name to values, got {type(groups).__name__}"
        )
    out: dict[str, np.ndarray] = {}
    dropped: dict[str, int] = {}
    for name, values in groups.items():
        arr = np.asarray(values, dtype=float).ravel()
        finite = arr[np.isfinite(arr)]
        out[str(name)] = finite
        dropped[str(name)] = int(arr.size - finite.size)
    return out, dropped


def summarize(groups: Mapping[str, ArrayLike]) -> dict[str, GroupSummary]:
    """Per-group n, mean, sd and sem of the finite values.

    Parameters
    ----------
    groups : mapping of str to array_like
        Values per group.

    Returns
    -------
    dict of str to GroupSummary
    """
    data, dropped = _clean(groups)
    out: dict[str, GroupSummary] = {}
    for name, x in data.items():
        n = x.size
        mean = float(x.mean()) if n else float("nan")
        sd = float(x.std(ddof=1)) if n > 1 else float("nan")
        out[name] = GroupSummary(n, mean, sd, sd / math.sqrt(max(n, 1)), dropped[name])
    return out


def _check_alpha(alpha: float) -> float:
    return float(check_scalar(alpha, "alpha", low=0.0, high=1.0, low_inclusive=False))


def anova(groups: Mapping[str, ArrayLike], alpha: float = ALPHA) -> AnovaResult:
    """One-way ANOVA over the groups (``scipy.stats.f_oneway``).

    Parameters
    ----------
    groups : mapping of str to array_like
        Values per group (non-finite values are dropped).
    alpha : float
        Significance level.

    Returns
    -------
    AnovaResult
    """
    alpha = _check_alpha(alpha)
    data, _ = _clean(groups)
    excluded = {
        name: f"{x.size} finite value{'s' if x.size != 1 else ''}; need >= 2"
        for name, x in data.items()
        if x.size < 2
    }
    tested = {name: x for name, x in data.items() if name not in excluded}
    k = len(tested)
    nan = float("nan")
    # every outcome below shares alpha, the groups tested and those excluded
    result = partial(AnovaResult, alpha=alpha, groups=list(tested), excluded=excluded)
    if k < 2:
        reason = f"{k} group{'s' if k != 1 else ''} with >= 2 values; need >= 2"
        return result(nan, nan, 0, 0, nan, False, reason=reason)
    n_total = sum(x.size for x in tested.values())
    df_b, df_w = k - 1, n_total - k
    allx = np.concatenate(list(tested.values()))
    grand = allx.mean()
    ss_total = float(((allx - grand) ** 2).sum())
    ss_within = float(sum(((x - x.mean()) ** 2).sum() for x in tested.values()))
    # the between-groups sum directly (not ss_total - ss_within, which rounds below 0 when
    # the means are equal and would give a negative F and a NaN p)
    ss_between = float(sum(x.size * (x.mean() - grand) ** 2 for x in tested.values()))
    # Decide the degenerate cases on relative size, so rounding in a constant group counts as 0.
    scale = max(1.0, float(np.abs(allx).max())) ** 2 * n_total
    if ss_total <= 1e-24 * scale:
        return result(nan, nan, df_b, df_w, nan, False, reason="all values identical")
    eta2 = ss_between / ss_total
    if ss_within <= 1e-24 * scale:
        reason = "zero variance within every group; the groups differ"
        return result(math.inf, 0.0, df_b, df_w, eta2, True, reason=reason)
    F = (ss_between / df_b) / (ss_within / df_w)
    p = float(special.fdtrc(df_b, df_w, F))  # the F distribution's survival function
    return result(F, p, df_b, df_w, eta2, bool(p < alpha))


def _ttest(x: np.ndarray, y: np.ndarray) -> tuple[float, float, str]:
    """Student t and p, with the constant-group cases decided without scipy's warnings."""
    ss_within = ((x - x.mean()) ** 2).sum() + ((y - y.mean()) ** 2).sum()
    diff = x.mean() - y.mean()
    scale = max(1.0, float(np.abs(np.concatenate([x, y])).max())) ** 2 * (x.size + y.size)
    if ss_within <= 1e-24 * scale:
        if abs(diff) ** 2 * (x.size + y.size) <= 1e-24 * scale:
            return float("nan"), float("nan"), "both groups constant and equal"
        return math.copysign(math.inf, diff), 0.0, "zero variance within both groups"
    df = x.size + y.size - 2
    t = float(diff / math.sqrt(ss_within / df * (1.0 / x.size + 1.0 / y.size)))
    return t, float(2.0 * special.stdtr(df, -abs(t))), ""  # two-sided, Student's t


def holm(p: ArrayLike, alpha: float = ALPHA) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Holm-Bonferroni step-down over a family of p-values.

    The i-th smallest of m p-values is compared with ``alpha / (m - i)`` (i from 0), and the
    hypotheses are rejected up to the first that fails; the adjusted p-values are the running
    maximum of ``(m - i) p_(i)``, capped at 1 (as ``statsmodels``' ``multipletests(...,
    method="holm")``, against which it is tested; that function's default is Holm-Sidak).

    Parameters
    ----------
    p : array_like, (m,)
        Finite p-values.
    alpha : float
        Family-wise significance level.

    Returns
    -------
    p_adjusted : ndarray, (m,)
    reject : ndarray of bool, (m,)
    thresholds : ndarray, (m,)
        The level each p-value was compared with, ``alpha / (m - rank)``.
    """
    values = np.asarray(p, dtype=float)
    m = values.size
    order = np.argsort(values, kind="stable")
    ranked = values[order]
    steps = m - np.arange(m)
    adjusted = np.minimum(np.maximum.accumulate(ranked * steps), 1.0)
    passed = ranked <= alpha / steps
    first_fail = m if passed.all() else int(np.argmin(passed))
    out_p, reject, thresholds = np.empty(m), np.zeros(m, dtype=bool), np.empty(m)
    out_p[order], thresholds[order] = adjusted, alpha / steps
    reject[order[:first_fail]] = True
    return out_p, reject, thresholds


def pairwise_ttests(groups: Mapping[str, ArrayLike], alpha: float = ALPHA) -> list[PairwiseResult]:
    """Student t-tests between every pair of groups, Holm-Bonferroni adjusted.

    Parameters
    ----------
    groups : mapping of str to array_like
        Values per group (non-finite values dropped; groups with < 2 values left out).
    alpha : float
        Family-wise significance level.

    Returns
    -------
    list of PairwiseResult
        In the order of ``itertools.combinations`` over the groups kept.
    """
    alpha = _check_alpha(alpha)
    data, _ = _clean(groups)
    data = {name: x for name, x in data.items() if x.size >= 2}
    rows = []
    for a, b in combinations(data, 2):
        x, y = data[a], data[b]
        t, p, reason = _ttest(x, y)
        diff, df = float(x.mean() - y.mean()), x.size + y.size - 2
        # out of the Holm family (p_holm NaN, not significant) until it is found in it below
        rows.append(PairwiseResult(a, b, diff, t, p, df, math.nan, math.nan, False, reason))
    family = [r for r in rows if math.isfinite(r.p)]
    if family:
        p_holm, reject, thresholds = holm([r.p for r in family], alpha)
        for r, p_adj, rejected, threshold in zip(family, p_holm, reject, thresholds):
            r.p_holm, r.alpha_holm, r.significant = float(p_adj), float(threshold), bool(rejected)
    return rows


def compare(groups: Mapping[str, ArrayLike], measure: str = "", alpha: float = ALPHA) -> Comparison:
    """The paper's analysis of one measure: summary, ANOVA, and post-hoc tests if significant.

    Parameters
    ----------
    groups : mapping of str to array_like
        Values per group (paradigm).
    measure : str
        Name recorded in the result.
    alpha : float

    Returns
    -------
    Comparison
    """
    result = anova(groups, alpha)
    posthoc = pairwise_ttests(groups, alpha) if result.significant else []
    return Comparison(str(measure), summarize(groups), result, posthoc)


def compare_all(
    table: Mapping[str, Mapping[str, ArrayLike]], alpha: float = ALPHA
) -> dict[str, Comparison]:
    """:func:`compare` for several measures: ``table`` ``{measure: {group: values}}`` (mappings
    of str to mappings of str to array_like) gives ``{measure: Comparison}``."""
    return {str(m): compare(groups, m, alpha) for m, groups in table.items()}
