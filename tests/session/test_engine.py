"""The session engine without pygame: a scripted participant flies the study's protocol and
free play headless, writes the files the window program writes for the same inputs, and
resumes after an interruption."""

import json
import subprocess
import sys

import numpy as np
import pytest

from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.session import (
    Done,
    Pause,
    PlaySession,
    Result,
    StudySession,
    Trial,
    run_scripted,
)
from mpc_koopman.session.models import pilot_model
from mpc_koopman.study import StudyConfig, TrialRecord
from scenarios.lunar_lander import make_task

TASK = make_task()
# The window test's participant (tests/app/test_session.py): keys pressed in every trial.
KEYS = {
    "per_trial": [
        {"frame": 0, "type": "keydown", "key": "up"},
        {"frame": 18, "type": "keyup", "key": "up"},
        {"frame": 5, "type": "keydown", "key": "right"},
        {"frame": 25, "type": "keyup", "key": "right"},
        {"frame": 30, "type": "keydown", "key": "up"},
        {"frame": 50, "type": "keyup", "key": "up"},
    ]
}
SMALL = {"trials": 2, "observed": 2, "streak": 2}
SMALL_SESSION = {"training_minutes": 0.05, "max_steps": 60, "pause_frames": 2,
                 "result_frames": 3}


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def files(out):
    return sorted(p.relative_to(out) for p in (out / "trials").rglob("*.npz"))


def same_trial(a, b):
    ra, rb = TrialRecord.load(a), TrialRecord.load(b)
    assert ra.meta() == rb.meta()
    for k in ("X", "U_user", "U_opt", "U_applied"):
        np.testing.assert_array_equal(getattr(ra, k), getattr(rb, k))


def replay(folder):
    """A scripted user that gives, in each trial, the inputs the window program recorded in
    the same trial (its file under ``folder``)."""
    recorded = {}

    def user(trial):
        key = (trial.header, trial.seed)
        if key not in recorded:
            (rec,) = [r for r in map(TrialRecord.load, (folder / "trials").rglob("*.npz"))
                      if r.seed == trial.seed]
            recorded[key] = rec.U_user
        return recorded[key][trial.t]

    return user


def test_the_engine_does_not_import_pygame():
    code = ("import sys, mpc_koopman.session, mpc_koopman.session.engine, "
            "mpc_koopman.session.play, mpc_koopman.session.trial; "
            "print('pygame' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert run.stdout.strip() == "False"


def test_a_trial_steps_to_its_end_and_refuses_more():
    trial = Trial(TASK.make_env(), None, seed=3, dt=TASK.dt, max_steps=5, header="t")
    frames = [trial.step(np.array([1.0, 0.0])) for _ in range(5)]
    assert [f.t for f in frames] == [1, 2, 3, 4, 5]
    assert frames[-1].done and frames[-1].outcome == "timeout" and trial.done
    assert all(f.u_opt is None and f.info is None for f in frames)
    arrays = trial.arrays()
    assert arrays["X"].shape == (6, 6) and arrays["outcome"] == "timeout"
    np.testing.assert_array_equal(arrays["X"][1:], [f.x for f in frames])
    with pytest.raises(ArgumentError, match="the trial has ended"):
        trial.step(np.zeros(2))


def test_a_trial_in_flight_cannot_be_left():
    engine = PlaySession(TASK, StudyConfig(), "unused", paradigm="user")
    trial = engine.start()
    assert isinstance(trial, Trial) and trial.restartable
    trial.step(np.zeros(2))
    with pytest.raises(ArgumentError, match="has not ended"):
        engine.advance()


def test_play_headless_writes_the_window_programs_file(tmp_path):
    # The window program (headless SDL) flies one shared-control trial to its end, then the
    # result screen is up until the script closes the window.
    script = tmp_path / "keys.json"
    script.write_text(json.dumps(dict(KEYS, events=[{"frame": 1500, "type": "quit"}])))
    window = tmp_path / "window"
    assert main(["play", "--headless", "--out", str(window), "--input-script", str(script)]) == 0
    (name,) = files(window)
    rec = TrialRecord.load(window / name)
    assert rec.outcome != "aborted" and np.isfinite(rec.U_opt).all()

    headless = tmp_path / "headless"
    engine = PlaySession(TASK, StudyConfig(), headless, paradigm="shared", pace=1.0 / TASK.dt)
    assert run_scripted(engine, replay(window), frames=rec.steps) is None
    assert engine.stage is None  # stopped
    assert files(headless) == [name]
    same_trial(window / name, headless / name)


def test_play_files_a_trial_cut_short_as_aborted(tmp_path):
    engine = PlaySession(TASK, StudyConfig(), tmp_path, paradigm="user")
    trial = engine.start()
    for _ in range(7):
        trial.step(np.array([1.0, 0.0]))
    second = engine.advance("restart")  # cut short: filed, the next trial at once
    assert isinstance(second, Trial) and second.t == 0
    second.step(np.zeros(2))
    engine.stop()  # the window closed: the trial in flight is filed too
    recs = [TrialRecord.load(tmp_path / p) for p in files(tmp_path)]
    assert [(r.trial, r.steps, r.outcome) for r in recs] == [(0, 7, "aborted"), (1, 1, "aborted")]
    assert recs[0].extra["source"] == "play" and recs[0].paradigm == "user"


def test_online_needs_shared_control(tmp_path):
    with pytest.raises(ArgumentError, match="--online learns the model of shared control"):
        PlaySession(TASK, StudyConfig(online=True), tmp_path, paradigm="user")


def study_session(out, **kw):
    model = pilot_model(TASK)
    return StudySession(TASK, StudyConfig(**SMALL), "P02", out,
                        {"general": model, "expert": model}, pace=1.0 / TASK.dt,
                        **{**SMALL_SESSION, **kw})


def test_the_protocol_headless_writes_the_window_programs_files_and_resumes(tmp_path):
    script = tmp_path / "keys.json"
    script.write_text(json.dumps(KEYS))
    window = tmp_path / "window"
    args = ["session", "--participant", "P02", "--out", str(window), "--general", "pilot",
            "--expert", "pilot", "--headless", "--input-script", str(script)]
    for k, v in {**SMALL, **SMALL_SESSION}.items():
        args += [f"--{k.replace('_', '-')}", str(v)]
    assert main(args) == 0
    user = replay(window)

    # The same participant's inputs through the engine alone, with its stages as they come.
    headless = tmp_path / "headless"
    engine = study_session(headless)
    stage, kinds = engine.start(), []
    while not isinstance(stage, Done):
        kinds.append(type(stage).__name__)
        if isinstance(stage, Trial):
            while not stage.done:
                stage.step(user(stage))
        stage = engine.advance("continue" if isinstance(stage, Pause | Result) else None)
    assert stage.summary["participant"] == "P02" and stage.summary["training"] == 3
    assert kinds[0] == "Pause" and kinds[1:3] == ["Trial", "Result"]
    assert kinds.count("Trial") == kinds.count("Result") == len(files(window)) == 13
    assert files(headless) == files(window)
    for p in files(window):
        same_trial(window / p, headless / p)

    # Stopped mid-trial again and again: each new engine on the folder resumes, loses only
    # the trial in flight, and ends with the same files.
    cut = tmp_path / "cut"
    runs, seen = [], []
    while not runs or runs[-1] is None:
        runs.append(run_scripted(study_session(cut), user, frames=150))
        seen.append(len(files(cut)))
        assert len(runs) < 12
    assert len(runs) >= 3 and seen == sorted(set(seen))  # each run got further
    assert files(cut) == files(window)
    for p in files(window):
        same_trial(window / p, cut / p)
    # Once done, a run finds every trial on disk: nothing is flown, no screen shown.
    again = study_session(cut)
    assert isinstance(again.start(), Pause) and not again.stage.starts  # the closing screen


@pytest.mark.parametrize("kwargs, match", [
    ({"training_minutes": -1.0}, "training_minutes"),
    ({"max_steps": 0}, "max_steps"),
    ({"pace": 0.0}, "pace"),
    ({"result_frames": 1.5}, "result_frames"),
])
def test_bad_session_arguments(kwargs, match, tmp_path):
    with pytest.raises(ArgumentError, match=match):
        StudySession(TASK, StudyConfig(), "P01", tmp_path, {}, **kwargs)


def test_bad_participant(tmp_path):
    with pytest.raises(ArgumentError, match="must hold a number"):
        StudySession(TASK, StudyConfig(), "alice", tmp_path, {})
