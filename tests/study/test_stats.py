"""ANOVA and Holm post-hoc tests against hand-worked examples and the reference libraries."""

import json
import math

import numpy as np
import pytest
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.study.stats import anova, compare, compare_all, holm, pairwise_ttests, summarize

GROUPS = {"User": [1, 2, 3], "Individual": [4, 5, 6], "General": [7, 8, 9]}


def test_anova_hand_worked():
    # means 2, 5, 8; grand mean 5
    # SS_between = 3 * (9 + 0 + 9) = 54 over df 2 -> 27; SS_within = 3 * 2 = 6 over df 6 -> 1
    r = anova(GROUPS)
    assert (r.df_between, r.df_within) == (2, 6)
    assert r.F == pytest.approx(27.0)
    assert r.p == pytest.approx(sps.f.sf(27.0, 2, 6))
    assert r.eta_squared == pytest.approx(54 / 60)
    assert r.significant and r.groups == ["User", "Individual", "General"]
    assert r.reason == "" and r.excluded == {}


def test_anova_agrees_with_scipy_on_random_data():
    rng = np.random.default_rng(3)
    g = {f"g{i}": rng.normal(i * 0.3, 1, size=n) for i, n in enumerate([12, 9, 15, 10])}
    ref = sps.f_oneway(*g.values())
    r = anova(g)
    assert r.F == pytest.approx(ref.statistic) and r.p == pytest.approx(ref.pvalue)
    assert (r.df_between, r.df_within) == (3, 42)


def test_not_significant_means_no_posthoc():
    c = compare({"a": [1, 2, 3, 4], "b": [1.5, 2.5, 2, 3.5]}, measure="time_s")
    assert not c.anova.significant and c.posthoc == []
    assert c.measure == "time_s"


def test_pairwise_student_t_hand_worked():
    # a = (1, 2, 3), b = (4, 5, 6): pooled variance 1, t = (2 - 5) / sqrt(1/3 + 1/3)
    res = pairwise_ttests({"a": [1, 2, 3], "b": [4, 5, 6]})
    assert len(res) == 1
    t = -3 / math.sqrt(2 / 3)
    assert res[0].t == pytest.approx(t)
    assert res[0].p == pytest.approx(2 * sps.t.sf(abs(t), 4))
    assert res[0].df == 4 and res[0].mean_diff == pytest.approx(-3)
    # a family of one: Holm leaves the p-value as it is
    assert res[0].p_holm == pytest.approx(res[0].p)


def _holm_by_hand(p):
    """Step-down Holm: sort ascending, p_(i) * (m - i), running max, capped at 1."""
    p = np.asarray(p)
    m = len(p)
    order = np.argsort(p)
    adj = np.empty(m)
    running = 0.0
    for i, j in enumerate(order):
        running = max(running, (m - i) * p[j])
        adj[j] = min(1.0, running)
    return adj


def test_holm_step_down_by_hand_and_statsmodels():
    p = [0.01, 0.04, 0.03, 0.005]
    # sorted 0.005, 0.01, 0.03, 0.04 -> 0.02, 0.03, max(0.03, 0.06)=0.06, max(0.06, 0.04)=0.06
    np.testing.assert_allclose(_holm_by_hand(p), [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(multipletests(p, method="holm")[1], [0.03, 0.06, 0.06, 0.02])
    # statsmodels' default is Holm-Sidak, which differs: the reason to name the method
    assert not np.allclose(multipletests(p)[1], [0.03, 0.06, 0.06, 0.02])


@pytest.mark.parametrize("seed", range(6))
def test_holm_agrees_with_statsmodels(seed):
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 0.08, size=rng.integers(1, 9))
    p[rng.integers(len(p))] = p[0]  # a tie
    adjusted, reject, thresholds = holm(p, alpha=0.05)
    ref_reject, ref_adjusted, _, _ = multipletests(p, alpha=0.05, method="holm")
    np.testing.assert_allclose(adjusted, ref_adjusted, rtol=1e-12)
    np.testing.assert_array_equal(reject, ref_reject)
    assert np.all(thresholds > 0) and thresholds.max() == pytest.approx(0.05)


@pytest.mark.parametrize("seed", range(4))
def test_student_t_agrees_with_scipy(seed):
    rng = np.random.default_rng(seed)
    g = {"a": rng.normal(0, 1, 9), "b": rng.normal(0.8, 1.5, 14)}
    (r,) = pairwise_ttests(g)
    ref = sps.ttest_ind(g["a"], g["b"], equal_var=True)
    assert r.t == pytest.approx(ref.statistic, rel=1e-12)
    assert r.p == pytest.approx(ref.pvalue, rel=1e-10)


def test_pairwise_holm_over_the_family():
    rng = np.random.default_rng(7)
    g = {
        "U": rng.normal(0, 1, 10),
        "I": rng.normal(1.2, 1, 10),
        "G": rng.normal(1.0, 1, 10),
        "E": rng.normal(0.2, 1, 10),
    }
    res = pairwise_ttests(g)
    assert [(r.a, r.b) for r in res] == [
        ("U", "I"),
        ("U", "G"),
        ("U", "E"),
        ("I", "G"),
        ("I", "E"),
        ("G", "E"),
    ]
    raw = [sps.ttest_ind(g[r.a], g[r.b]).pvalue for r in res]
    np.testing.assert_allclose([r.p for r in res], raw)
    np.testing.assert_allclose([r.p_holm for r in res], _holm_by_hand(raw))
    assert [r.significant for r in res] == [bool(x <= 0.05) for x in _holm_by_hand(raw)]
    # step-down thresholds: alpha / 6 for the smallest raw p, alpha / 1 for the largest
    order = np.argsort(raw)
    assert res[order[0]].alpha_holm == pytest.approx(0.05 / 6)
    assert res[order[-1]].alpha_holm == pytest.approx(0.05)


def test_compare_runs_posthoc_when_significant_and_serialises():
    c = compare(GROUPS, measure="cost")
    assert c.anova.significant and len(c.posthoc) == 3
    assert c.summary["User"].mean == pytest.approx(2.0)
    assert c.summary["User"].sd == pytest.approx(1.0)
    assert c.summary["User"].sem == pytest.approx(1 / math.sqrt(3))
    d = json.loads(json.dumps(c.to_dict(), allow_nan=False))
    assert d["anova"]["F"] == pytest.approx(27.0)
    assert d["posthoc"][0]["a"] == "User"
    both = compare_all({"cost": GROUPS, "time_s": GROUPS})
    assert set(both) == {"cost", "time_s"} and both["cost"].anova.F == pytest.approx(27.0)


def test_nan_values_dropped_and_counted():
    g = {"a": [1, 2, np.nan, 3], "b": [4, 5, 6, np.inf]}
    s = summarize(g)
    assert (s["a"].n, s["a"].n_dropped) == (3, 1)
    assert anova(g).F == pytest.approx(anova({"a": [1, 2, 3], "b": [4, 5, 6]}).F)


def test_small_group_excluded_with_reason():
    g = {"a": [1, 2, 3], "b": [4, 5, 6], "c": [7.0]}
    r = anova(g)
    assert r.groups == ["a", "b"] and "c" in r.excluded and "need >= 2" in r.excluded["c"]
    assert r.F == pytest.approx(anova({"a": [1, 2, 3], "b": [4, 5, 6]}).F)
    assert [(p.a, p.b) for p in pairwise_ttests(g)] == [("a", "b")]


def test_fewer_than_two_groups_is_not_tested():
    r = anova({"a": [1, 2, 3], "b": [4.0], "c": []})
    assert math.isnan(r.F) and math.isnan(r.p) and not r.significant
    assert "1 group" in r.reason
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert d["F"] is None and d["p"] is None


def test_zero_variance_cases():
    same = anova({"a": [2, 2, 2], "b": [2, 2]})
    assert math.isnan(same.p) and not same.significant and same.reason == "all values identical"
    sep = anova({"a": [1, 1, 1], "b": [3, 3]})
    assert sep.F == math.inf and sep.p == 0.0 and sep.significant
    assert "zero variance within" in sep.reason
    c = compare({"a": [1, 1, 1], "b": [3, 3], "c": [1, 1]})
    by_pair = {(p.a, p.b): p for p in c.posthoc}
    assert by_pair[("a", "b")].t == -math.inf and by_pair[("a", "b")].significant
    assert math.isnan(by_pair[("a", "c")].p) and math.isnan(by_pair[("a", "c")].p_holm)
    assert not by_pair[("a", "c")].significant
    # the undefined pair is out of the family: the other two are adjusted as a family of two
    assert by_pair[("a", "b")].alpha_holm == pytest.approx(0.05 / 2)
    assert by_pair[("b", "c")].alpha_holm == pytest.approx(0.05)
    json.dumps(c.to_dict(), allow_nan=False)


def test_bad_arguments():
    with pytest.raises(ArgumentError, match="mapping"):
        anova([[1, 2], [3, 4]])
    with pytest.raises(ArgumentError, match="alpha"):
        anova(GROUPS, alpha=0.0)


def test_equal_means_give_F_0_and_p_1():
    """Permutations of the same values: the between-groups sum is 0 exactly, not a rounding
    below 0 (which gave a negative F and a NaN p, as scipy's f_oneway still can)."""
    base = np.array(
        [0.1, 0.3, 0.2, 0.0, 0.4, 0.3, 0.1, 0.2, 0.5, 0.3, 0.1, 0.0, 0.2, 0.6, 0.1, 0.3]
    )
    rng = np.random.default_rng(4)
    for _ in range(50):
        r = anova({k: rng.permutation(base) for k in "abcd"})
        assert r.F >= 0 and r.eta_squared >= 0 and not r.significant
        assert r.p == pytest.approx(1.0, abs=1e-9)
