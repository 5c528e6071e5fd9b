"""A scripted participant's session: the protocol's files, interrupted and resumed."""

import json

import numpy as np
import pytest

from mpc_koopman.cli import main
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.study import TrialRecord, paradigm_order
from mpc_koopman.study.analysis import load_trials, trial_rows
from scenarios.lunar_lander import make_task

# The participant: main engine on, a push right, a push left, the main engine again.
PARTICIPANT = {
    "per_trial": [
        {"frame": 0, "type": "keydown", "key": "up"},
        {"frame": 18, "type": "keyup", "key": "up"},
        {"frame": 5, "type": "keydown", "key": "right"},
        {"frame": 25, "type": "keyup", "key": "right"},
        {"frame": 28, "type": "keydown", "key": "left"},
        {"frame": 45, "type": "keyup", "key": "left"},
        {"frame": 30, "type": "keydown", "key": "up"},
        {"frame": 50, "type": "keyup", "key": "up"},
    ]
}
# Small protocol: training stops after 3 s of flying (three 60-step trials).
SMALL = [
    "--trials",
    "2",
    "--observed",
    "2",
    "--streak",
    "2",
    "--training-minutes",
    "0.05",
    "--max-steps",
    "60",
    "--pause-frames",
    "2",
    "--result-frames",
    "3",
]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def session(out, script, *extra):
    return main(
        [
            "session",
            "--participant",
            "P02",
            "--out",
            str(out),
            "--general",
            "pilot",
            "--expert",
            "pilot",
            "--headless",
            "--input-script",
            str(script),
            *SMALL,
            *extra,
        ]
    )


def files(out):
    return sorted(p.relative_to(out) for p in (out / "trials").rglob("*.npz"))


def same_trial(a, b):
    ra, rb = TrialRecord.load(a), TrialRecord.load(b)
    assert ra.meta() == rb.meta()
    for k in ("X", "U_user", "U_opt", "U_applied"):
        np.testing.assert_array_equal(getattr(ra, k), getattr(rb, k))


def test_interrupted_session_resumes_to_the_same_files(tmp_path):
    script = tmp_path / "participant.json"
    script.write_text(json.dumps(PARTICIPANT))
    whole = tmp_path / "whole"
    assert session(whole, script) == 0

    names = [str(p) for p in files(whole)]
    order = paradigm_order(1)  # P02: the Latin square's row 1
    assert names == sorted(
        [f"trials/P02/training-none-{k:03d}.npz" for k in range(3)]
        + [f"trials/P02/observation-none-{k:03d}.npz" for k in range(2)]
        + [f"trials/P02/paradigm-{p}-{k:03d}.npz" for p in order for k in range(2)]
    )
    recs = {str(p): TrialRecord.load(whole / p) for p in files(whole)}
    blocks = {r.paradigm: r.extra["position"] for r in recs.values() if r.phase == "paradigm"}
    assert [p for p, _ in sorted(blocks.items(), key=lambda kv: kv[1])] == order
    for r in recs.values():
        assert r.participant == "P02" and r.outcome != "aborted"
        assert r.U_user[0, 0] == pytest.approx(0.05)  # the script's key, ramping
        if r.paradigm in ("individual", "general", "expert"):
            assert np.isfinite(r.U_opt).all() and r.extra["gate"] == "half-plane"
        else:
            assert np.isnan(r.U_opt).all()
            np.testing.assert_array_equal(r.U_applied, r.U_user)
    assert LinearModel.load(whole / "models" / "P02.npz").A.shape == (6, 6)
    rows = trial_rows(load_trials(whole)[0], make_task())
    assert len(rows) == len(names)  # the report's analysis reads them

    # The same participant, the window closed mid-trial: every run of the same command
    # resumes and gets further, none writes a partial trial.
    cut = tmp_path / "cut"
    quitting = tmp_path / "quitting.json"
    quitting.write_text(json.dumps(dict(PARTICIPANT, events=[{"frame": 230, "type": "quit"}])))
    codes, seen = [], []
    while not codes or codes[-1] != 0:
        codes.append(session(cut, quitting))
        seen.append(len(files(cut)))
        assert len(codes) < 10
    assert codes[0] == 3 and len(codes) >= 3
    assert seen == sorted(seen) and len(set(seen)) == len(seen)
    assert files(cut) == files(whole)
    for p in files(whole):
        same_trial(whole / p, cut / p)
    np.testing.assert_array_equal(
        LinearModel.load(cut / "models" / "P02.npz").A,
        LinearModel.load(whole / "models" / "P02.npz").A,
    )
    log = (cut / "logs" / "P02.log").read_text()
    assert "stopped (quit)" in log and "session complete" in log
    assert "median" in log and "p99" in log


def test_frame_limit_stops_and_resumes(tmp_path):
    script = tmp_path / "participant.json"
    script.write_text(json.dumps(PARTICIPANT))
    out = tmp_path / "s"
    assert session(out, script, "--frames", "100") == 3
    done = files(out)
    assert len(done) == 1  # trial 0 done, trial 1 lost in flight
    assert session(out, script) == 0
    assert len(files(out)) == 13


def test_session_needs_a_numbered_id(tmp_path, capsys):
    assert (
        main(
            [
                "session",
                "--participant",
                "alice",
                "--out",
                str(tmp_path),
                "--general",
                "pilot",
                "--expert",
                "pilot",
                "--headless",
            ]
        )
        == 2
    )
    assert "must hold a number" in capsys.readouterr().err


def test_missing_model_file(tmp_path, capsys):
    assert (
        main(
            [
                "session",
                "--participant",
                "P1",
                "--out",
                str(tmp_path),
                "--general",
                str(tmp_path / "none.npz"),
                "--expert",
                "pilot",
                "--headless",
            ]
        )
        == 2
    )
    assert "mpc-koopman fit" in capsys.readouterr().err


def test_ctrl_c_keeps_completed_trials_and_resumes(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "participant.json"
    script.write_text(json.dumps(PARTICIPANT))
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    # paced, so Ctrl-C lands mid-session; training counts flying time at that pace
    paced = ["--pace", "600", "--training-minutes", "0.005"]
    assert session(whole, script, *paced) == 0
    args = [
        sys.executable,
        "-m",
        "mpc_koopman.cli",
        "session",
        "--participant",
        "P02",
        "--general",
        "pilot",
        "--expert",
        "pilot",
        "--headless",
        "--input-script",
        str(script),
        *SMALL,
        *paced,
        "--out",
        str(cut),
    ]
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (cut / "trials").exists() or len(files(cut)) < 4:
        assert proc.poll() is None and time.monotonic() < deadline, "session ended early"
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(60) == 130
    assert "interrupted" in proc.stderr.read().decode()
    kept = files(cut)
    assert 4 <= len(kept) < len(files(whole))
    for p in kept:  # every completed trial is on disk, whole
        same_trial(whole / p, cut / p)
    assert session(cut, script, *paced) == 0  # the same command finishes it
    assert files(cut) == files(whole)
