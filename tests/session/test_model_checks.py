"""Every model of a session or of play is checked against the scenario (nx, nu, dt) at start,
by one check (:func:`mpc_koopman.session.models.check_model`): a cart-pole model on the
lander is refused before any window, training or trial, not when its block starts (issue 23,
class 11)."""

import numpy as np
import pytest

from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.session import PlaySession, StudySession
from mpc_koopman.session.models import check_model, pilot_model, play_model
from mpc_koopman.study import StudyConfig
from scenarios.lunar_lander import make_task
from tests.cases import Cases

TASK = make_task()
CASES = Cases("session: models against the scenario")
_report_cases = CASES.fixture()


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def model_file(path, nx, nu, dt):
    LinearModel(np.eye(nx), np.zeros((nx, nu)), dt=dt).save(path)
    return path


def cartpole_model(tmp_path):  # the cart-pole's sizes: nx 4, nu 1
    return model_file(tmp_path / "cartpole.npz", 4, 1, TASK.dt)


def slow_model(tmp_path):  # the lander's sizes at another step
    return model_file(tmp_path / "slow.npz", TASK.nx, TASK.nu, 5 * TASK.dt)


def session_args(tmp_path, general, expert="pilot"):
    return ["session", "--participant", "P01", "--out", str(tmp_path / "out"), "--general",
            str(general), "--expert", str(expert), "--headless", "--frames", "5"]


@pytest.mark.parametrize("make, err, words", [
    (cartpole_model, DimensionError, "nx=4, nu=1; scenario 'lunar_lander' has nx=6, nu=2"),
    (slow_model, ArgumentError, "dt=0.1 s; scenario 'lunar_lander' steps dt=0.02 s"),
])
def test_the_one_check_refuses_a_model_of_another_size_or_step(tmp_path, make, err, words):
    model = LinearModel.load(make(tmp_path))
    CASES.refused(lambda: check_model(model, TASK, "the model"), err, words)


@pytest.mark.parametrize("make, words", [(cartpole_model, "nx=4"), (slow_model, "dt=0.1")])
@pytest.mark.parametrize("option", ["--general", "--expert"])
def test_session_refuses_a_wrong_model_before_flying(tmp_path, capsys, make, words, option):
    path = make(tmp_path)
    argv = session_args(tmp_path, path if option == "--general" else "pilot",
                        path if option == "--expert" else "pilot")
    kind, code = CASES.run(lambda: main(argv))
    assert kind == "accepted" and code == 2
    err = capsys.readouterr().err
    assert f"{option} {path}" in err and words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out" / "trials").exists()  # nothing flown, not even training


def test_the_engine_checks_every_model_given_to_it(tmp_path):
    wrong = LinearModel.load(cartpole_model(tmp_path))
    right = pilot_model(TASK, n_episodes=2)
    for models in ({"general": wrong, "expert": right}, {"general": right, "expert": wrong}):
        group = "general" if models["general"] is wrong else "expert"
        CASES.refused(lambda m=models: StudySession(TASK, StudyConfig(), "P01", tmp_path, m),
                      DimensionError, f"the {group} model has nx=4")
    CASES.refused(lambda: StudySession(TASK, StudyConfig(), "P01", tmp_path,
                                       {"general": right}), ArgumentError, "'expert'")


@pytest.mark.parametrize("make, err", [(cartpole_model, DimensionError),
                                        (slow_model, ArgumentError)])
def test_play_uses_the_same_check(tmp_path, make, err):
    path = make(tmp_path)
    CASES.refused(lambda: play_model(TASK, StudyConfig(), path), err, f"--model {path}")
    CASES.refused(lambda: PlaySession(TASK, StudyConfig(), tmp_path / "out", model_file=path),
                  err, f"--model {path}")
    assert not (tmp_path / "out").exists()
