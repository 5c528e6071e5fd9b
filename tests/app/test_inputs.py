"""The participant program's inputs, driven by real pygame events through the real program."""

import json

import numpy as np
import pygame
import pytest

from mpc_koopman.app.inputs import InputConfig, Joysticks, Keyboard, UserInput
from mpc_koopman.app.loop import App, Stop, fly
from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.shared.gates import get as get_gate
from mpc_koopman.study import TrialRecord
from scenarios.lunar_lander import make_task

TASK = make_task()
STEP = 1.0 / (0.4 * 50)  # key ramp per frame: full input in 0.4 s at 50 frames/s


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def play(tmp_path, script, *args):
    path = tmp_path / "script.json"
    path.write_text(json.dumps(script))
    out = tmp_path / "out"
    assert main(["play", "--headless", "--out", str(out), "--input-script", str(path), *args]) == 0
    return [TrialRecord.load(p) for p in sorted((out / "trials").rglob("*.npz"))]


def key(frame, kind, name):
    return {"frame": frame, "type": kind, "key": name}


def test_keys_ramp_and_release(tmp_path):
    script = {
        "per_trial": [
            key(0, "keydown", "up"),
            key(10, "keyup", "up"),
            key(5, "keydown", "d"),
            key(8, "keydown", "left"),
        ]
    }
    (rec,) = play(tmp_path, script, "--paradigm", "user", "--frames", "20")
    main_in, side = rec.U_user[:, 0], rec.U_user[:, 1]
    np.testing.assert_allclose(main_in[:10], STEP * np.arange(1, 11))
    assert np.all(main_in[10:] == 0.0)  # released: off at once
    np.testing.assert_allclose(side[5:8], STEP * np.arange(1, 4))
    assert np.all(side[8:] == 0.0)  # right and left held: they cancel
    np.testing.assert_array_equal(rec.U_applied, rec.U_user)  # User Control passes all
    assert np.isnan(rec.U_opt).all() and rec.paradigm == "user"
    assert rec.outcome == "aborted"  # cut by --frames


def test_joystick_axes_gating_and_outcome(tmp_path):
    # Right stick pushed up (axis 4 reads -1), left stick 80 % to the left.
    script = {
        "per_trial": [
            {"frame": 0, "type": "joyaxis", "axis": 4, "value": -1.0},
            {"frame": 0, "type": "joyaxis", "axis": 0, "value": -0.8},
            {"frame": 40, "type": "joyaxis", "axis": 4, "value": 0.02},
        ]
    }
    (rec,) = play(tmp_path, script, "--paradigm", "shared", "--frames", "400")
    u_side = -(0.8 - 0.05) / 0.95  # dead zone 0.05, rescaled
    np.testing.assert_allclose(rec.U_user[:40], np.tile([1.0, u_side], (40, 1)))
    assert np.all(rec.U_user[40:, 0] == 0.0)  # inside the stick's dead zone
    gate = get_gate("half-plane")  # the default: raw signs, as the paper compared them
    assert np.isfinite(rec.U_opt).all()
    want = np.array([gate(u, o) for u, o in zip(rec.U_user, rec.U_opt)])
    np.testing.assert_array_equal(rec.U_applied, want)
    assert (rec.U_applied != rec.U_user).any()  # the gate blocked some of it
    # The outcome and states are those of the environment under the applied inputs.
    env = TASK.make_env()
    x, _ = env.reset(seed=rec.seed)
    for t, u in enumerate(rec.U_applied):
        x, _, term, trunc, info = env.step(u)
        np.testing.assert_allclose(x, rec.X[t + 1])
    assert term or trunc
    assert rec.outcome == info["outcome"] != "aborted"


def test_posted_events_in_process(tmp_path):
    """Events posted straight to pygame's queue reach a trial flown by the loop."""
    pygame.init()
    env = TASK.make_env(render_mode="rgb_array")
    app = App(
        env, UserInput(InputConfig.load(None, 2), 50.0), ["main", "side"], pace=None, frames=6
    )
    pygame.event.post(
        pygame.event.Event(pygame.KEYDOWN, key=pygame.K_w, mod=0, scancode=0, unicode="w")
    )
    pygame.event.post(
        pygame.event.Event(pygame.JOYAXISMOTION, instance_id=3, joy=3, axis=0, value=1.0)
    )
    with pytest.raises(Stop) as stop:
        fly(app, None, seed=1, dt=TASK.dt, header="test", max_steps=100)
    app.close()
    part = stop.value.partial
    assert stop.value.reason == "frames" and part["outcome"] == "aborted"
    np.testing.assert_allclose(part["U_user"][:, 0], STEP * np.arange(1, 7))
    np.testing.assert_allclose(part["U_user"][:, 1], 1.0)


def test_hot_unplug_drops_the_stick():
    sticks = Joysticks(InputConfig.load(None, 2))
    pygame.display.init()
    pygame.event.clear()
    pygame.event.post(
        pygame.event.Event(pygame.JOYAXISMOTION, instance_id=7, joy=7, axis=4, value=-0.5)
    )
    pygame.event.post(
        pygame.event.Event(pygame.JOYAXISMOTION, instance_id=8, joy=8, axis=0, value=0.5)
    )
    for ev in pygame.event.get():
        sticks.handle(ev)
    np.testing.assert_allclose(sticks.value(), [0.45 / 0.95, 0.45 / 0.95])
    sticks.handle(pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=7))
    np.testing.assert_allclose(sticks.value(), [0.0, 0.45 / 0.95])


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_config_remaps(tmp_path, suffix):
    path = tmp_path / f"pad{suffix}"
    if suffix == ".json":
        path.write_text(
            json.dumps(
                {
                    "dead_zone": 0.1,
                    "ramp_s": 0,
                    "inputs": [
                        {"axis": 1, "invert": True, "keys_pos": ["space"]},
                        {"axis": 2, "keys_pos": ["e"], "keys_neg": ["q"]},
                    ],
                }
            )
        )
    else:
        path.write_text(
            "dead_zone = 0.1\nramp_s = 0\n[[inputs]]\naxis = 1\ninvert = true\n"
            'keys_pos = ["space"]\n[[inputs]]\naxis = 2\nkeys_pos = ["e"]\n'
            'keys_neg = ["q"]\n'
        )
    config = InputConfig.load(path, 2)
    user = UserInput(config, 50.0)
    for ev in (
        pygame.event.Event(pygame.JOYAXISMOTION, instance_id=0, axis=1, value=-0.55),
        pygame.event.Event(pygame.KEYDOWN, key=pygame.K_q),
    ):
        user.handle(ev)
    np.testing.assert_allclose(user.read(), [0.5, -1.0])  # ramp_s 0: full at once


def test_config_errors(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"inputs": [{"axis": 0}]}))
    with pytest.raises(ArgumentError, match="must list 2 bindings"):
        InputConfig.load(bad, 2)
    bad.write_text(json.dumps({"dead_zone": 1.5, "inputs": [{}, {}]}))
    with pytest.raises(ArgumentError, match="dead_zone"):
        InputConfig.load(bad, 2)
    bad.write_text(json.dumps({"inputs": [{"axes": 0}, {}]}))
    with pytest.raises(ArgumentError, match="bad binding"):
        InputConfig.load(bad, 2)


def test_keyboard_reset_forgets_held_keys():
    kb = Keyboard(InputConfig.load(None, 2), 50.0)
    kb.handle(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_UP))
    assert kb.update()[0] == pytest.approx(STEP)
    kb.reset()
    assert kb.update()[0] == 0.0


def test_escape_quits_and_keeps_the_trial(tmp_path):
    (rec,) = play(tmp_path, {"events": [key(12, "keydown", "escape")]}, "--paradigm", "user")
    assert rec.outcome == "aborted" and rec.steps == 12


def test_r_restarts(tmp_path):
    script = {"events": [key(7, "keydown", "r"), {"frame": 20, "type": "quit"}]}
    first, second = play(tmp_path, script, "--paradigm", "user")
    assert (first.trial, first.outcome, first.steps) == (0, "aborted", 7)
    assert (second.trial, second.outcome, second.steps) == (1, "aborted", 13)
    assert first.seed != second.seed


def test_script_errors(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"events": [{"frame": 1, "type": "jump"}]}))
    assert main(["play", "--headless", "--out", str(tmp_path), "--input-script", str(path)]) == 2


def test_recorded_script_replays_the_same_trial(tmp_path):
    first = tmp_path / "first"
    first.mkdir()
    script = {
        "per_trial": [
            key(0, "keydown", "up"),
            key(15, "keyup", "up"),
            key(3, "keydown", "a"),
            key(30, "keyup", "a"),
        ]
    }
    recorded = tmp_path / "recorded.json"
    (rec,) = play(
        first, script, "--paradigm", "shared", "--frames", "60", "--record-script", str(recorded)
    )
    assert np.abs(rec.U_user).max() > 0.5  # the keys moved the inputs
    assert json.loads(recorded.read_text())  # and the events went to the file
    again = tmp_path / "again"
    again.mkdir()
    (rep,) = play(again, json.loads(recorded.read_text()), "--paradigm", "shared", "--frames", "60")
    np.testing.assert_array_equal(rep.U_user, rec.U_user)
    np.testing.assert_array_equal(rep.X, rec.X)
