"""One call for all: the hub steps its live trials' systems together (one vector
environment, Trial.decide / Trial.land around it), and every trial flies exactly as it does
with a system of its own (Trial.step), to the bit, the same inputs arriving on the same
ticks."""

import json
import math

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.rollout import TrialRecord
from mpc_koopman.serve import SessionOptions
from mpc_koopman.session import Trial
from tests.serve.helpers import make_study, serve_hub

SESSION = SessionOptions(training_minutes=0.05, max_steps=120, result_frames=2)
TICKS = 400


def fly(root, batch):
    """Three participants through one hub, driven tick by tick with no network; returns the
    hub and their trial files (and aborted ones), by relative path."""
    _, rows = make_study(root, 8000, count=3, session=SESSION)
    hub = serve_hub(root, 8000, batch=batch)
    now = 1000.0
    lives, seq = [], {}
    for row in rows:
        lives.append(hub.connect(row["participant"], lambda text: None, now=now))
    for k in range(TICKS):
        now += 0.02
        for i, live in enumerate(lives):
            seq[i] = seq.get(i, 0) + 1
            kind = type(live.stage).__name__ if not isinstance(live.stage, str) else live.stage
            if kind == "consent":
                msg = {"type": "consent", "accept": True}
            elif kind in ("instructions", "Pause"):
                msg = {"type": "continue", "stage": live.stage_no}
            elif kind == "Trial":
                u = [0.55 + 0.4 * math.sin(k / 7 + i), 0.6 * math.sin(k / 5 + 2 * i)]
                msg = {"type": "input", "t": now * 1e3, "stage": live.stage_no,
                       "frame": live.stage.t, "u": u, "keys": [int(k % 40 < 9), 0]}
            else:
                continue
            live.receive(json.dumps({**msg, "seq": seq[i]}), now)
        hub.tick(now)
    for live in lives:
        live.close()  # (the trials in flight are kept as aborted)
    files = {p.relative_to(root): TrialRecord.load(p) for p in root.rglob("*.npz")
             if "models" not in p.parts}
    return hub, files


def test_the_hangar_flies_every_trial_as_its_own_system_does(tmp_path):
    together, a = fly(tmp_path / "batch", batch=1)
    alone, b = fly(tmp_path / "alone", batch=None)
    assert together.hangar is not None and together.hangar.vector is not None
    assert alone.hangar is None
    assert sorted(a) == sorted(b)
    phases = {r.phase for r in a.values()}
    assert {"training", "observation"} <= phases  # several trials each, resets in between
    assert any("aborted" in p.parts for p in a)
    for path in a:
        for k in ("X", "U_user", "U_opt", "U_applied"):
            np.testing.assert_array_equal(getattr(a[path], k), getattr(b[path], k),
                                          err_msg=str(path))
        assert a[path].outcome == b[path].outcome


def test_a_trial_refuses_halves_out_of_order():
    from tests.serve.helpers import TASK

    env = TASK.make_env()
    trial = Trial(env, None, seed=3, dt=TASK.dt, max_steps=50)
    with pytest.raises(ArgumentError, match="land"):
        trial.land(np.zeros(6), False, False, {})
    u = trial.decide(np.array([0.6, 0.1]))
    with pytest.raises(ArgumentError, match="decide"):
        trial.decide(u)
    obs, _, terminated, truncated, info = env.step(u)
    assert trial.land(obs, terminated, truncated, info).t == 1 == trial.t
