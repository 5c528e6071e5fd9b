"""Simulation-based power (issue 28): on a normal toy population, where the formula's
assumptions hold, the simulated ANOVA power agrees with statsmodels' FTestAnovaPower within
its Monte-Carlo error (and a wrong effect does not); the repeated-measures ANOVA agrees with
statsmodels' AnovaRM; a pool of a study's rows draws participants as the analysis counts
them; the command refuses bad --n values."""

import math

import numpy as np
import pytest
from scipy import stats

from mpc_koopman.cli import build_parser
from mpc_koopman.rollout import PARADIGMS
from mpc_koopman.study.analysis import MEASURES
from mpc_koopman.study.power_sim import (
    Pool,
    empirical_power,
    formula_power,
    normal_draw,
    rm_anova_p,
    simulate,
)
from mpc_koopman.study.within import repeated_measures_anova

MEANS = {"a": 0.0, "b": 0.25, "c": 0.5, "d": 0.25}
NS = [8, 16, 32, 64, 128]
STUDIES = 400


def _zscores(seed, f_scale=1.0):
    mu = np.array(list(MEANS.values()))
    f = math.sqrt(((mu - mu.mean()) ** 2).mean())  # sd 1: Cohen's f of the population
    curve = empirical_power(normal_draw(MEANS, 1.0), NS, STUDIES, np.random.default_rng(seed))
    formula = formula_power(f * f_scale, len(MEANS), NS)
    # the standard error at the formula's power (the simulated share's own is 0 at 0 or 1)
    se = [math.sqrt(p * (1 - p) / STUDIES) for p in formula]
    return np.array([(e - p) / s for e, p, s in zip(curve["anova"], formula, se)])


@pytest.mark.parametrize("seed", [0, 1])
def test_simulated_anova_power_matches_the_formula_on_a_normal_population(seed):
    z = _zscores(seed)
    assert np.all(np.abs(z) < 3), z  # every N within 3 standard errors
    assert (z**2).sum() < stats.chi2.ppf(0.999, len(NS)), z  # and all together


def test_a_wrong_effect_is_told_apart():
    z = _zscores(0, f_scale=1.3)
    assert (z**2).sum() > stats.chi2.ppf(0.999, len(NS)), z


def _rows(rng, people=12, trials=3):
    rows = []
    for i in range(people):
        skill = rng.normal()
        for j, paradigm in enumerate(PARADIGMS):
            for k in range(trials):
                success = int(rng.random() < 0.5 + 0.1 * j)
                rows.append({"participant": f"P{i:02d}", "phase": "paradigm",
                             "paradigm": paradigm, "trial": k, "success": success,
                             "time_s": 20 - j + skill + rng.normal(),
                             "path_length": 30 - j + rng.normal(), "cost": 5 + rng.normal(),
                             # (no u* under User Control: no agreement)
                             "agreement": rng.uniform() if j else math.nan,
                             "ergodicity": j + rng.normal()})
    return rows


def test_repeated_measures_anova_matches_anova_rm():
    rows = _rows(np.random.default_rng(3))
    pool = Pool(rows)
    for measure in ("time_s", "agreement"):
        want = repeated_measures_anova(rows, measure)["p"]
        assert rm_anova_p(pool.tables[measure]) == pytest.approx(want, rel=1e-9)


def test_pool_draws_participants_as_the_analysis_counts_them():
    rows = _rows(np.random.default_rng(4))
    pool = Pool(rows)
    study = pool.draw("time_s")(5, np.random.default_rng(0))
    assert set(study.groups) == set(PARADIGMS) and all(len(v) == 5 for v in study.groups.values())
    assert study.table.shape == (5, len(PARADIGMS))
    ergodicity = pool.draw("ergodicity")(5, np.random.default_rng(0))
    assert all(len(v) == 5 * 3 for v in ergodicity.groups.values())  # the trial is the unit
    assert pool.effect("ergodicity")[2] == 3.0 and pool.effect("agreement")[2] == 1.0
    assert 0.0 < pool.effect("cost")[2] <= 1.0  # (a person with no success has no mean)
    result = simulate(pool, [4, 8], 10, seed=1)
    assert set(result["measures"]) == set(MEASURES)
    for curve in result["measures"].values():
        assert all(0.0 <= p <= 1.0 for p in curve["anova"] + curve["reproduced"])
    assert simulate(pool, [4, 8], 10, seed=1) == result  # reproducible


@pytest.mark.parametrize("bad", ["1,16", "16,16", "8,x", "200000"])
def test_power_refuses_bad_n(bad, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["power", "--n", bad, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "--n" in capsys.readouterr().err
