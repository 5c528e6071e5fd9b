"""study.fitting: the model of ``mpc-koopman fit`` from trial files."""

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.rollout.demonstrations import pilot_demonstrations
from mpc_koopman.study import StudyConfig, TrialRecord, trial_path
from mpc_koopman.study.fitting import fit_trials, trial_files
from mpc_koopman.study.runner import fit_group_model
from scenarios.lunar_lander import make_task

TASK = make_task()


def write_trials(out, n=3):
    paths = []
    for k, (X, U) in enumerate(pilot_demonstrations(TASK, n, seed=5, noise=0.2)):
        rec = TrialRecord(participant="P01", paradigm="none", phase="observation", trial=k,
                          seed=5 + k, X=X, U_user=U, U_opt=np.full_like(U, np.nan),
                          U_applied=U, outcome="success", dt=TASK.dt)
        paths.append(rec.save(trial_path(out, "P01", "observation", "none", k)))
    return paths


def test_the_fit_is_the_studys_and_measures_its_error(tmp_path):
    paths = write_trials(tmp_path)
    fit = fit_trials([tmp_path / "trials"], TASK)
    want = fit_group_model(paths, TASK, StudyConfig())
    np.testing.assert_allclose(fit.model.A, want.A)
    np.testing.assert_allclose(fit.model.B, want.B)
    assert fit.n_samples == sum(r.steps for r in fit.records) and fit.n_features == 9
    assert fit.rmse.shape == (TASK.nx,) and np.isfinite(fit.rmse).all()
    assert fit.model.extra == {"trials": 3, "participants": ["P01"], "phases": ["observation"]}
    assert trial_files([tmp_path / "trials", paths[0]]) == [*paths, paths[0]]


def test_nothing_to_fit(tmp_path):
    write_trials(tmp_path, 1)
    with pytest.raises(ArgumentError, match="no trials with data to fit"):
        fit_trials([tmp_path], TASK, phases=["training"])
    with pytest.raises(FileNotFoundError, match="no such file or folder"):
        fit_trials([tmp_path / "nowhere"], TASK)
