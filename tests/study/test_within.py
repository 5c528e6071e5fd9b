"""Within-subject analysis against a constructed data set with a known answer."""

import numpy as np
import pytest

from mpc_koopman.study.within import mixed_success, repeated_measures_anova, within_subject

PARADIGMS = ("user", "individual", "general", "expert")


def _rows(values, measure="cost", trials=1):
    """trials.csv-like rows: ``values[i][j]`` for participant i in paradigm j."""
    rows = []
    for i, per_paradigm in enumerate(values):
        for paradigm, v in zip(PARADIGMS, per_paradigm):
            for _ in range(trials):
                rows.append({"participant": f"P{i + 1:02d}", "phase": "paradigm",
                             "paradigm": paradigm, "success": 1.0, measure: v})
    rows.append({"participant": "P01", "phase": "training", "paradigm": "none", measure: 1e9})
    return rows


def test_repeated_measures_anova_gives_the_hand_computed_f():
    """y_ij = a_i + b_j + e_ij: F = (SS_paradigm / (k - 1)) / (SS_error / ((n - 1)(k - 1))),
    SS_error the interaction's sum of squares."""
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 3, size=6), np.array([0.0, 0.5, 1.0, 1.5])
    Y = a[:, None] + b[None, :] + rng.normal(0, 0.4, size=(6, 4))
    n, k = Y.shape
    grand = Y.mean()
    ss_p = n * ((Y.mean(axis=0) - grand) ** 2).sum()
    ss_e = ((Y - Y.mean(axis=1, keepdims=True) - Y.mean(axis=0, keepdims=True) + grand) ** 2).sum()
    F = (ss_p / (k - 1)) / (ss_e / ((n - 1) * (k - 1)))
    got = repeated_measures_anova(_rows(Y.tolist(), trials=3), "cost")
    assert got["F"] == pytest.approx(F, rel=1e-10)
    assert (got["df_num"], got["df_den"], got["participants"]) == (3, 15, 6)
    from scipy import stats

    assert got["p"] == pytest.approx(stats.f.sf(F, 3, 15), rel=1e-9)


def test_time_path_and_cost_count_successful_trials_only():
    rows = _rows([[1.0, 2.0, 3.0, 4.0], [2.0, 2.5, 3.5, 4.1], [0.5, 1.0, 2.2, 3.0]])
    failed = [dict(r, success=0.0, cost=1e6) for r in rows if r["phase"] == "paradigm"]
    assert repeated_measures_anova(rows + failed, "cost") == repeated_measures_anova(rows, "cost")


def test_participants_missing_a_paradigm_are_left_out_and_degenerate_cases_say_why():
    rows = _rows([[1.0, 2.0, 3.0, 4.0], [2.0, 2.5, 3.5, 4.1], [0.5, 1.0, 2.2, 3.0]])
    rows = [r for r in rows if not (r["participant"] == "P03" and r["paradigm"] == "expert")]
    assert repeated_measures_anova(rows, "cost")["participants"] == 2
    one = repeated_measures_anova(_rows([[1.0, 2.0, 3.0, 4.0]]), "cost")
    assert one["F"] is None and "fewer than 2" in one["reason"]
    exact = repeated_measures_anova(_rows([[1.0, 2.0, 3.0, 4.0], [2.0, 3.0, 4.0, 5.0]]), "cost")
    assert exact["F"] is None and "no variance" in exact["reason"]


def test_the_mixed_model_recovers_a_known_paradigm_effect():
    """Success probability 0.3 under User Control and 0.3 + 0.2 j in paradigm j, many trials
    per participant, participant offsets: the fixed effects come back near 0.2, 0.4, 0.6."""
    rng = np.random.default_rng(3)
    rows = []
    for i in range(12):
        offset = rng.uniform(-0.1, 0.1)
        for j, paradigm in enumerate(PARADIGMS):
            p = 0.3 + 0.2 * j * (j < 3) + 0.1 * (j == 3) + offset
            for s in rng.random(60) < p:
                rows.append({"participant": f"P{i}", "phase": "paradigm",
                             "paradigm": paradigm, "success": float(s)})
    got = mixed_success(rows)
    want = {"individual": 0.2, "general": 0.4, "expert": 0.1}
    for paradigm, coef in want.items():
        e = got["effects"][paradigm]
        assert e["coef"] == pytest.approx(coef, abs=0.05)
        assert e["ci_low"] < e["coef"] < e["ci_high"]
    assert got["effects"]["general"]["p"] < 1e-6 and got["trials"] == 12 * 4 * 60


def test_the_mixed_model_says_why_when_success_never_varies():
    rows = _rows([[1.0] * 4, [1.0] * 4], measure="success")
    got = mixed_success(rows)
    assert got["effects"] == {} and "never varies" in got["reason"]
    both = within_subject(rows, ["success"])
    assert set(both) == {"anova_rm", "mixed_success"}
    assert both["anova_rm"]["success"]["F"] is None
