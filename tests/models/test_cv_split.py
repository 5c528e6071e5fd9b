"""Cross-validation's folds other than random episodes (issue 25): with ``groups`` a fold
holds out every episode of its groups (each candidate scored on groups it was not fitted
on), with ``validation`` each candidate is fitted on all the episodes and scored on each
set; the random folds are as they were; bad arguments are refused in one line."""

import math

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.models.cv import Candidate, cross_validate, multi_step_error, window_errors
from mpc_koopman.models.fit import fit_model
from mpc_koopman.models.shrink import fit_toward_linear

CANDIDATES = [Candidate("poly:degree=3"), Candidate("poly:degree=3", shrink=100.0),
              Candidate("linear")]


def _pilot(bias, seed, n=3, T=24):
    """``n`` episodes of x+ = 0.5 x + 0.4 sin x + 0.5 u flown with inputs about ``bias``."""
    rng, out = np.random.default_rng(seed), []
    for _ in range(n):
        X, U = [rng.uniform(-3, 3, 1)], bias + 0.3 * rng.uniform(-1, 1, (T, 1))
        for u in U:
            X.append(0.5 * X[-1] + 0.4 * np.sin(X[-1]) + 0.5 * u
                     + 0.01 * rng.standard_normal(1))
        out.append((np.array(X), U))
    return out


def _fit(c, train):
    return (fit_toward_linear(train, c.basis, c.shrink) if c.shrink else
            fit_model(train, "ltv", basis=c.basis))


def _score(model, test, aggregate):
    return (multi_step_error(model, test, 10) if aggregate == "rms" else
            float(np.median(window_errors(model, test, 10))))


@pytest.mark.parametrize("aggregate", ["rms", "median"])
def test_group_folds_hold_out_whole_groups(aggregate):
    pilots = [_pilot(b, seed) for seed, b in enumerate((-1.0, 0.0, 1.0))]
    episodes = [e for p in pilots for e in p]
    labels = [f"G{j}" for j, p in enumerate(pilots) for _ in p]
    result = cross_validate(episodes, CANDIDATES, k=3, horizon=10, groups=labels,
                            aggregate=aggregate)
    assert result.split == "groups" and result.k == 3
    assert "over held-out groups" in result.table()
    for row in result.rows:  # (3 groups in 3 folds: leave one pilot out)
        expect = [_score(_fit(row.candidate, [e for i, p in enumerate(pilots) if i != j
                                              for e in p]), pilots[j], aggregate)
                  for j in range(3)]
        assert sorted(row.errors) == pytest.approx(sorted(expect), rel=1e-12)
    # random folds of the same episodes mix the pilots: other scores
    mixed = cross_validate(episodes, CANDIDATES, k=3, horizon=10, aggregate=aggregate)
    assert mixed.split == "episodes"
    assert {r.candidate: r.mean for r in mixed.rows} != pytest.approx(
        {r.candidate: r.mean for r in result.rows}, rel=1e-6)


def test_validation_sets_score_the_fit_on_all_the_episodes():
    episodes = _pilot(0.0, 0)
    others = [_pilot(-1.0, 1), _pilot(1.0, 2)]
    result = cross_validate(episodes, CANDIDATES, horizon=10, validation=others,
                            aggregate="median")
    assert result.split == "validation" and result.k == 2
    assert "scored on 2 validation sets" in result.table()
    for row in result.rows:
        model = _fit(row.candidate, episodes)
        assert row.errors == pytest.approx([_score(model, v, "median") for v in others],
                                           rel=1e-12)


def test_random_episode_folds_are_those_of_before():
    """The episodes shuffled by the seed and dealt into k folds (the study's choice of
    before with ``groups`` and ``validation`` absent)."""
    episodes = [e for seed in range(2) for e in _pilot(0.5 * seed, seed)]
    result = cross_validate(episodes, CANDIDATES[2:], k=3, horizon=10, seed=7)
    order = np.random.default_rng(7).permutation(len(episodes))
    expect = []
    for i in range(3):
        held = set(order[i::3])
        train = [episodes[j] for j in order if j not in held]
        expect.append(multi_step_error(fit_model(train, "ltv", basis="linear"),
                                       [episodes[j] for j in order[i::3]], 10))
    assert result.rows[0].errors == pytest.approx(expect, rel=1e-12)


def test_bad_splits_are_refused():
    episodes = _pilot(0.0, 0)
    with pytest.raises(ArgumentError, match="a label per episode"):
        cross_validate(episodes, CANDIDATES, k=2, groups=["a"])
    with pytest.raises(ArgumentError, match="at least 3 groups"):
        cross_validate(episodes, CANDIDATES, k=3, groups=["a", "a", "b"])
    with pytest.raises(ArgumentError, match="not both"):
        cross_validate(episodes, CANDIDATES, groups=["a", "b", "c"], validation=[episodes])
    with pytest.raises(ArgumentError, match="at least one"):
        cross_validate(episodes, CANDIDATES, validation=[])
    wide = [(np.hstack([X, X]), U) for X, U in episodes]
    with pytest.raises(ArgumentError, match="2 states"):
        cross_validate(episodes, CANDIDATES, validation=[wide])
    assert math.isfinite(cross_validate(episodes, CANDIDATES, horizon=10,
                                        validation=[episodes]).rows[0].mean)
