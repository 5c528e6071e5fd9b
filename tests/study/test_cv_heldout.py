"""``study --cv K`` with the ltv form chooses a group model's shrink weight on held-out
pilots (``study/runner.py:chosen_basis``; issue 25): the Expert's model, fitted on the
expert's narrow data, is scored on the participants' trials and so chooses another, more
linear, candidate than cross-validation on its own data; the General model is scored by
leave-pilots-out folds; an Individual's by its own episodes as before; the rule is in the
digest only where it applies; a tiny study files the models the rule chooses."""

import glob
import json

import numpy as np
import pytest

from mpc_koopman.cli import main
from mpc_koopman.models.fit import fit_model
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.models.shrink import fit_toward_linear
from mpc_koopman.rollout import TrialRecord
from mpc_koopman.study import StudyConfig
from mpc_koopman.study.online import linearized
from mpc_koopman.study.runner import chosen_basis, fit_group_model
from scenarios.lunar_lander import make_task

POLY = "poly:degree=3"
CONFIG = StudyConfig(basis=POLY, cv=4, form="ltv", controller="mpc")


@pytest.fixture(scope="module")
def task():
    return make_task()


def _step(x, u):
    return 0.5 * x + 0.4 * np.sin(x) + 0.5 * u


def _narrow(seed, n=6, T=40, centre=1.0, width=0.3):
    """An expert's data: states and inputs in a narrow band about ``centre``."""
    rng, out = np.random.default_rng(seed), []
    for _ in range(n):
        X, U = [centre + rng.uniform(-width, width, 1)], width * rng.uniform(-1, 1, (T, 1))
        for u in U:
            X.append(_step(X[-1], u) + 0.01 * rng.standard_normal(1))
        out.append((np.array(X), U))
    return out


def _biased(bias, seed, n=3, T=40):
    """A pilot's data: inputs about their own ``bias``, so states about their own rest."""
    rng, out = np.random.default_rng(seed), []
    for _ in range(n):
        X, U = [rng.uniform(-3, 3, 1)], bias + 0.3 * rng.uniform(-1, 1, (T, 1))
        for u in U:
            X.append(_step(X[-1], u) + 0.01 * rng.standard_normal(1))
        out.append((np.array(X), U))
    return out


def _more_linear(c):
    return c.basis == "linear" or c.shrink >= 100


@pytest.mark.parametrize("seed", range(3))
def test_a_narrow_fit_scored_on_other_pilots_chooses_a_more_linear_model(task, seed):
    narrow = _narrow(seed)
    others = [_narrow(10 + seed + i, n=3, centre=0.0, width=3.0) for i in range(2)]
    own = chosen_basis(narrow, task, CONFIG)
    held = chosen_basis(narrow, task, CONFIG, validation=others)
    assert own.basis == POLY and own.shrink <= 10  # (on its own band the curvature pays)
    assert _more_linear(held)  # (off it the cubic diverges)


def test_a_pooled_fit_is_scored_on_the_pilots_it_was_not_fitted_on(task):
    data, pilots = [], []
    for j, bias in enumerate((-1.5, 0.0, 1.5)):
        data += _biased(bias, j)
        pilots += [f"G{j}"] * 3
    mixed = chosen_basis(data, task, CONFIG)
    held = chosen_basis(data, task, CONFIG, pilots)
    assert mixed.basis == POLY and mixed.shrink <= 1  # (every fold sees every band)
    assert _more_linear(held)
    # one pilot: its own episodes' folds, as an Individual's
    assert chosen_basis(data[:3], task, CONFIG, pilots[:3]) == chosen_basis(data[:3], task,
                                                                              CONFIG)


def test_fit_group_model_scores_on_the_validation_trials_under_the_rule(task):
    def records(episodes, pid):
        return [TrialRecord(pid, "none", "observation", i, 0, X, U, U, U, "crash", task.dt)
                for i, (X, U) in enumerate(episodes)]

    narrow = _narrow(0)
    others = [records(_narrow(10 + i, n=3, centre=0.0, width=3.0), f"P0{i}") for i in (1, 2)]
    held = chosen_basis(narrow, task, CONFIG, validation=[[(r.X, r.U_applied) for r in o]
                                                          for o in others])
    model = fit_group_model(records(narrow, "E1"), task, CONFIG, validation=others)
    expect = (fit_toward_linear(narrow, POLY, held.shrink, dt=task.dt) if held.shrink else
              fit_model(narrow, "ltv", basis="linear", dt=task.dt))
    assert np.allclose(model.K_state, expect.K_state)
    # the joint form chooses on its own data's folds, as before
    joint = StudyConfig(basis=POLY, cv=4, form="joint", controller="mpc")
    assert (chosen_basis(narrow, task, joint, ["E1"] * 6, [_narrow(10, 3, 40, 0.0, 3.0)])
            == chosen_basis(narrow, task, joint))


def test_the_rule_is_in_the_digest_only_where_it_applies():
    ltv = dict(basis="poly:degree=2", form="ltv", ridge=1e-6, controller="mpc")
    # digests of studies recorded before the rule (commit a2db29e): the ltv with cv is
    # another study now, every other stays one
    assert StudyConfig(**ltv, cv=5).digest() != "8f2209ae17a26e53"
    assert StudyConfig(**ltv, cv=0).digest() == "0a8f16c53cfe946d"
    # (a study with delays is another one since the steady input of its history: a2db29e)
    assert StudyConfig(**ltv, cv=5, delays=1).digest() != "9c704741c25c2c7c"
    assert StudyConfig(**dict(ltv, form="joint", ridge=0.0), cv=5).digest() == \
        "bc469e67e0d65c32"
    assert StudyConfig(**dict(ltv, form="lifted", ridge=0.0), cv=5).digest() == \
        "6ba1be2e7d714c69"


def test_a_tiny_study_files_the_models_its_held_out_pilots_choose(tmp_path, task):
    out = tmp_path / "s"
    assert main(["study", "--participants", "2", "--trials", "1", "--observed", "3",
                 "--general", "2", "--max-training", "1", "--controller", "mpc",
                 "--horizon", "10", "--form", "ltv", "--basis", "poly:degree=2", "--ridge",
                 "1e-6", "--cv", "3", "--no-progress", "--out", str(out)]) == 0
    config = StudyConfig(**json.loads((out / "study.json").read_text())["config"])

    def observed(pid):
        return sorted(glob.glob(str(out / "trials" / pid / "observation-*.npz")))

    def filed(name):
        return LinearModel.load(out / "models" / f"{name}.npz")

    individuals = [observed(p) for p in ("P01", "P02")]
    for name, paths, validation in [("expert", observed("E1"), individuals),
                                    ("general", observed("G1") + observed("G2"), None)]:
        rule = linearized(fit_group_model(paths, task, config, validation=validation), task)
        # (own-data folds: each its pilots' episodes as one pilot's)
        recs = [TrialRecord.load(p) for p in paths]
        before = chosen_basis([(r.X, r.U_applied) for r in recs], task, config)
        assert before != chosen_basis([(r.X, r.U_applied) for r in recs], task, config,
                                      [r.participant for r in recs],
                                      [[(r.X, r.U_applied) for r in map(TrialRecord.load, v)]
                                       for v in validation] if validation else None)
        assert np.allclose(filed(name).A, rule.A) and np.allclose(filed(name).B, rule.B)
