"""``mpc-koopman fit``, and the help of the participant program's commands."""

import numpy as np
import pytest

from mpc_koopman.cli import build_parser, main
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.rollout.demonstrations import pilot_demonstrations
from mpc_koopman.study import StudyConfig, TrialRecord, trial_path
from mpc_koopman.study.runner import fit_group_model
from scenarios.lunar_lander import make_task

TASK = make_task()


def write_trials(out, n=3):
    paths = []
    for k, (X, U) in enumerate(pilot_demonstrations(TASK, n, seed=5, noise=0.2)):
        rec = TrialRecord(
            participant="P01",
            paradigm="none",
            phase="observation",
            trial=k,
            seed=5 + k,
            X=X,
            U_user=U,
            U_opt=np.full_like(U, np.nan),
            U_applied=U,
            outcome="success",
            dt=TASK.dt,
        )
        paths.append(rec.save(trial_path(out, "P01", "observation", "none", k)))
    return paths


def test_fit_folder_matches_the_study_fit(tmp_path, capsys):
    paths = write_trials(tmp_path)
    model_path = tmp_path / "m.npz"
    assert (
        main(["fit", str(tmp_path / "trials"), "--basis", "linear", "--out", str(model_path)]) == 0
    )
    out = capsys.readouterr().out
    n = sum(TrialRecord.load(p).steps for p in paths)
    assert f"{n} samples, 9 features" in out and "one-step RMSE" in out
    model = LinearModel.load(model_path)
    want = fit_group_model(paths, TASK, StudyConfig())
    np.testing.assert_allclose(model.A, want.A)
    np.testing.assert_allclose(model.B, want.B)
    assert model.extra["participants"] == ["P01"] and model.extra["trials"] == 3


def test_fit_phase_filter_and_errors(tmp_path, capsys):
    paths = write_trials(tmp_path, 2)
    assert (
        main(["fit", str(paths[0]), "--phase", "training", "--out", str(tmp_path / "m.npz")]) == 2
    )
    assert "no trials" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "nowhere"), "--out", str(tmp_path / "m.npz")]) == 2


@pytest.mark.parametrize(
    "command, words",
    [
        (
            "play",
            [
                "--paradigm",
                "--model",
                "--gate",
                "--controller",
                "--headless",
                "--frames",
                "--screenshot",
                "--input-script",
                "--pace",
                "--seed",
                "R restarts",
                "Esc quits",
            ],
        ),
        (
            "session",
            [
                "participant",
                "3 successes in a row",
                "15 minutes",
                "10 recorded",
                "Individual",
                "Latin",
                "pause screen",
                "resumes",
                "--general",
                "--expert",
            ],
        ),
        ("fit", ["DATA", "--basis", "--out", "linearised"]),
    ],
)
def test_help(command, words, capsys):
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args([command, "--help"])
    assert exit_.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for w in words:
        assert w in text, w
