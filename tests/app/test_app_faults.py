"""Bad input refused where it enters the participant program: device readings, constructor
arguments, the screenshot path, input scripts and configs (a real pygame display under
``SDL_VIDEODRIVER=dummy``, no mocks). The corpora of bad files are written here, byte for
byte; each must give one ArgumentError line that starts with the file's path and names the
field. Counted in the closing table.
"""

import json
import math
import re

import numpy as np
import pygame
import pytest

from mpc_koopman.app.inputs import InputConfig, Joysticks, UserInput
from mpc_koopman.app.loop import App, Stop, fly
from mpc_koopman.app.script import Recorder, Script
from mpc_koopman.app.session import Session
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.session.models import pilot_model
from mpc_koopman.study import StudyConfig, TrialRecord, trial_path
from mpc_koopman.study.analysis import load_trials, trial_rows
from mpc_koopman.study.trial import record, shared_control
from scenarios.lunar_lander import make_task
from tests import tally

SUITE = "app: devices, arguments and the files it reads"

TASK = make_task()


# -- the participant program: devices ---------------------------------------------------------
@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def joyaxis(axis, value, instance=0):
    return pygame.event.Event(
        pygame.JOYAXISMOTION, instance_id=instance, joy=instance, axis=axis, value=value
    )


def test_a_non_finite_stick_reading_is_read_as_zero_and_flagged():
    pygame.display.init()
    sticks = Joysticks(InputConfig.load(None, 2))  # axes 4 (main) and 0 (side) bound
    sticks.handle(joyaxis(4, -1.0))
    sticks.handle(joyaxis(2, math.nan))  # an unbound axis: no input, no flag
    assert not sticks.nonfinite
    for bad in (math.nan, math.inf, -math.inf):
        sticks.handle(joyaxis(0, bad))
        np.testing.assert_array_equal(sticks.value(), [1.0, 0.0])
        assert sticks.nonfinite
    sticks.handle(joyaxis(0, 0.5))  # a number again: flag gone
    assert not sticks.nonfinite and sticks.value()[1] > 0
    sticks.handle(joyaxis(4, math.nan, instance=9))
    assert sticks.nonfinite
    sticks.handle(pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=9))
    assert not sticks.nonfinite  # unplugged: nothing to flag


@pytest.mark.parametrize("paradigm", ["user", "shared"])
def test_nan_axis_events_fly_a_whole_trial_that_is_written_and_flagged(paradigm, tmp_path, cache):
    """NaN JOYAXISMOTION events through pygame's queue, in a real App: the trial is flown,
    written with finite inputs, flagged, and the report's analysis reads the folder."""
    pygame.init()
    env = TASK.make_env(render_mode="rgb_array")
    app = App(
        env,
        UserInput(InputConfig.load(None, 2), 50.0),
        TASK.input_names,
        pace=None,
        frames=60,
        script=Script(
            {
                "per_trial": [
                    {"frame": 10, "type": "joyaxis", "axis": 4, "value": -0.9},
                    {"frame": 20, "type": "joyaxis", "axis": 0, "value": 0.0},
                ]
            }
        ),
    )
    shared, extra = None, {"gate": "user-only", "controller": None, "model": None}
    if paradigm == "shared":
        shared, extra = shared_control(pilot_model(TASK), TASK, StudyConfig())
    pygame.event.clear()
    for axis in (4, 0):  # both bound axes report NaN
        pygame.event.post(joyaxis(axis, float("nan")))
    try:
        with pytest.raises(Stop) as stop:
            fly(app, shared, seed=5, dt=TASK.dt, header="test", max_steps=env.max_steps)
    finally:
        app.close()
    arrays = stop.value.partial
    # Axis 4 reads a number again at frame 10, axis 0 at frame 20: 20 steps flagged.
    assert arrays["device_nonfinite_steps"] == 20
    path = trial_path(tmp_path, "P01", "paradigm", "user", 0)
    rec = record(
        arrays,
        participant="P01",
        paradigm="user",
        phase="paradigm",
        trial=0,
        seed=5,
        dt=TASK.dt,
        extra=dict(extra, pace_hz=50.0),
    ).save(path)
    rec = TrialRecord.load(path)
    assert rec.steps == 60 and rec.extra["device_nonfinite_steps"] == 20
    assert np.isfinite(rec.U_user).all() and np.isfinite(rec.U_applied).all()
    np.testing.assert_array_equal(rec.U_user[:10], 0.0)  # NaN read as 0
    assert (rec.U_user[10:, 0] > 0).all() and (rec.U_user[:, 1] == 0).all()
    if paradigm == "shared":
        assert np.isfinite(rec.U_opt).all()
    records, bad = load_trials(tmp_path)
    assert bad == [] and len(records) == 1
    (row,) = trial_rows(records, TASK)
    nan_ok = () if paradigm == "shared" else ("agreement", "agreement_raw")  # no u*: NaN
    assert all(
        math.isfinite(v) for k, v in row.items() if isinstance(v, float) and k not in nan_ok
    ), row


def test_record_adds_the_flag_only_when_needed():
    arrays = {
        "X": np.zeros((2, 6)),
        "U_user": np.zeros((1, 2)),
        "U_opt": np.full((1, 2), np.nan),
        "U_applied": np.zeros((1, 2)),
        "outcome": "aborted",
    }
    extra = {"gate": "user-only"}
    kw = {
        "participant": "P01",
        "paradigm": "user",
        "phase": "paradigm",
        "trial": 0,
        "seed": 1,
        "dt": 0.02,
    }
    assert record(dict(arrays, device_nonfinite_steps=0), extra=extra, **kw).extra == extra
    assert record(arrays, extra=extra, **kw).extra == extra
    flagged = record(dict(arrays, device_nonfinite_steps=3), extra=extra, **kw)
    assert flagged.extra == {"gate": "user-only", "device_nonfinite_steps": 3}
    assert extra == {"gate": "user-only"}  # the caller's dict is left alone


def test_the_recorder_writes_a_nan_reading_as_the_zero_read(tmp_path):
    rec = Recorder()
    rec.add(3, joyaxis(4, float("nan")))
    rec.add(4, joyaxis(4, 0.25))
    rec.save(tmp_path / "s.json")
    script = Script.load(tmp_path / "s.json")
    assert [e.value for e in script.events[3] + script.events[4]] == [0.0, 0.25]


# -- the participant program: constructor arguments and the screenshot ------------------------
@pytest.fixture
def app():
    pygame.init()
    a = App(
        TASK.make_env(render_mode="rgb_array"),
        UserInput(InputConfig.load(None, 2), 50.0),
        TASK.input_names,
        pace=None,
    )
    a.show()
    yield a
    a.close()


def test_screenshot_refuses_a_folder_and_names_the_path(app, tmp_path):
    with pytest.raises(
        ArgumentError,
        match=rf"^{re.escape(str(tmp_path))}: is a folder; .* "
        r"ending in \.png$",
    ):
        app.screenshot(tmp_path)
    folder = tmp_path / "shots.png"
    folder.mkdir()
    with pytest.raises(ArgumentError, match=rf"^{re.escape(str(folder))}: is a folder"):
        app.screenshot(folder)
    with pytest.raises(ArgumentError, match=r"shot\.bmp: the screenshot is a PNG file"):
        app.screenshot(tmp_path / "shot.bmp")
    (tmp_path / "file").write_text("x")
    inside_a_file = tmp_path / "file" / "shot.png"
    with pytest.raises(
        ArgumentError, match=rf"^{re.escape(str(inside_a_file))}: cannot write the screenshot"
    ):
        app.screenshot(inside_a_file)
    app.screenshot(tmp_path / "new" / "Shot.PNG")
    assert pygame.image.load(str(tmp_path / "new" / "Shot.PNG")).get_size()[0] == 600


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"pace": 0.0}, "pace"),
        ({"pace": 1e-300}, "`pace == 1e-300`, must be >= 1.0"),
        ({"pace": -5.0}, "pace"),
        ({"pace": math.nan}, "pace"),
        ({"pace": math.inf}, "pace"),
        ({"pace": "50"}, "pace must be a real number"),
        ({"frames": -1}, "frames"),
        ({"frames": 1.5}, "frames must be an integer"),
        ({"frames": True}, "frames"),
    ],
)
def test_bad_app_arguments(kwargs, match):
    pygame.init()
    env = TASK.make_env(render_mode="rgb_array")
    with pytest.raises(ArgumentError, match=match):
        App(env, UserInput(InputConfig.load(None, 2), 50.0), TASK.input_names, **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"training_minutes": -1.0}, "training_minutes"),
        ({"training_minutes": math.nan}, "training_minutes"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_steps": 2.5}, "max_steps"),
        ({"pace": 0.0}, "pace"),
        ({"pause_frames": -1}, "pause_frames"),
        ({"result_frames": 1.5}, "result_frames"),
    ],
)
def test_bad_session_arguments(kwargs, match, tmp_path):
    with pytest.raises(ArgumentError, match=match):
        Session(None, TASK, StudyConfig(), "P01", tmp_path, {}, **kwargs)


@pytest.mark.parametrize(
    "nu, match",
    [(0, "nu"), (2.5, "nu must be an integer"), (5, "no default bindings for 5 inputs")],
)
def test_bad_input_counts(nu, match):
    with pytest.raises(ArgumentError, match=match):
        InputConfig.load(None, nu)


# -- the corpora of bad files ------------------------------------------------------------------
def _j(obj):
    return json.dumps(obj).encode()


def _ev(**fields):
    return _j({"per_trial": [dict({"frame": 0, "type": "keydown", "key": "up"}, **fields)]})


def _axis(**fields):
    return _j(
        {"events": [dict({"frame": 1, "type": "joyaxis", "axis": 0, "value": 0.5}, **fields)]}
    )


#: (id, content, regex of the message after "<path>: ").
BAD_SCRIPTS = [
    ("list", b"[]", "the top level must be an object .*got list"),
    ("string", b'"events"', "the top level must be an object .*got str"),
    ("null", b"null", "the top level must be an object .*got NoneType"),
    ("unknown-key", _j({"events": [], "setup": 1}), "unknown field 'setup'"),
    ("events-table", _j({"events": {"frame": 1, "type": "quit"}}), "events must be a list"),
    ("events-string", _j({"events": "quit"}), "events must be a list, got str"),
    ("events-number", _j({"per_trial": 5}), "per_trial must be a list, got int"),
    ("entry-string", _j({"events": ["quit"]}), r"events\[0\] must be an object"),
    ("entry-null", _j({"events": [None]}), r"events\[0\] must be an object"),
    ("entry-list", _j({"events": [[0, "quit"]]}), r"events\[0\] must be an object"),
    ("no-type", _j({"events": [{"frame": 1}]}), r"events\[0\] .*needs the field 'type'"),
    ("no-frame", _j({"events": [{"type": "quit"}]}), r"events\[0\] .*needs the field 'frame'"),
    ("type-unknown", _j({"events": [{"frame": 1, "type": "jump"}]}), r"events\[0\]\.type"),
    ("type-list", _j({"events": [{"frame": 1, "type": ["quit"]}]}), r"events\[0\]\.type"),
    ("type-number", _j({"events": [{"frame": 1, "type": 3}]}), r"events\[0\]\.type"),
    ("frame-true", _ev(frame=True), r"per_trial\[0\]\.frame must be an integer >= 0, got True"),
    ("frame-1e30", _ev(frame=1e30), r"per_trial\[0\]\.frame .*got 1e\+30"),
    ("frame-1.0", _ev(frame=1.0), r"per_trial\[0\]\.frame"),
    ("frame-negative", _ev(frame=-1), r"per_trial\[0\]\.frame"),
    ("frame-string", _ev(frame="0"), r"per_trial\[0\]\.frame"),
    ("frame-null", _ev(frame=None), r"per_trial\[0\]\.frame"),
    ("frame-nan", b'{"events": [{"frame": NaN, "type": "quit"}]}', r"events\[0\]\.frame"),
    ("frame-infinity", b'{"events": [{"frame": Infinity, "type": "quit"}]}', "frame"),
    (
        "frame-huge-digits",
        b'{"events": [{"frame": 1' + b"0" * 5000 + b', "type": "quit"}]}',
        r"not a valid input script \(JSON: Exceeds the limit",
    ),
    ("unknown-field", _ev(repeat=3), r"per_trial\[0\] is a bad keydown event: unknown field"),
    (
        "field-of-another-type",
        _j({"events": [{"frame": 1, "type": "quit", "key": "up"}]}),
        r"events\[0\] is a bad quit event: unknown field 'key'",
    ),
    ("key-5", _ev(key=5), r"per_trial\[0\]\.key must be a key name \(a string\), got 5"),
    ("key-unknown", _ev(key="warp"), r"per_trial\[0\]\.key is not a pygame key name: 'warp'"),
    ("key-empty", _ev(key=""), r"per_trial\[0\]\.key is not a pygame key name"),
    ("key-nul", _ev(key="u\u0000p"), r"per_trial\[0\]\.key is not a pygame key name"),
    ("key-list", _ev(key=["up"]), r"per_trial\[0\]\.key must be a key name"),
    (
        "key-missing",
        _j({"events": [{"frame": 1, "type": "keyup"}]}),
        r"events\[0\] is a bad keyup event: it needs the field 'key'",
    ),
    (
        "axis-missing",
        _j({"events": [{"frame": 1, "type": "joyaxis", "value": 0.5}]}),
        "needs the field 'axis'",
    ),
    (
        "value-missing",
        _j({"events": [{"frame": 1, "type": "joyaxis", "axis": 0}]}),
        "needs the field 'value'",
    ),
    (
        "value-nan",
        b'{"events": [{"frame": 1, "type": "joyaxis", "axis": 0, "value": NaN}]}',
        r"events\[0\]\.value must be a number in \[-1, 1\], got nan",
    ),
    (
        "value-inf",
        b'{"events": [{"frame": 1, "type": "joyaxis", "axis": 0, "value": -Infinity}]}',
        r"events\[0\]\.value .*got -inf",
    ),
    ("value-x", _axis(value="x"), r"events\[0\]\.value .*got 'x'"),
    ("value-2", _axis(value=2.0), r"events\[0\]\.value .*got 2\.0"),
    ("value-true", _axis(value=True), r"events\[0\]\.value .*got True"),
    ("value-null", _axis(value=None), r"events\[0\]\.value .*got None"),
    ("value-list", _axis(value=[0.5]), r"events\[0\]\.value"),
    ("axis-negative", _axis(axis=-1), r"events\[0\]\.axis must be an integer >= 0"),
    ("axis-0.5", _axis(axis=0.5), r"events\[0\]\.axis"),
    ("axis-string", _axis(axis="0"), r"events\[0\]\.axis"),
    ("axis-true", _axis(axis=True), r"events\[0\]\.axis"),
    ("instance-string", _axis(instance_id="pad"), r"events\[0\]\.instance_id"),
    ("instance-negative", _axis(instance_id=-2), r"events\[0\]\.instance_id"),
    (
        "long-string-shortened",
        _ev(key="x" * 100_000),
        r"is not a pygame key name: 'x+\.\.\.x+' \(such as",
    ),
    ("binary", bytes(range(256)) * 4, r"the input script is not UTF-8 text \(byte 0x80"),
    (
        "latin-1",
        '{"events": [{"frame": 1, "type": "keydown", "key": "é"}]}'.encode("latin-1"),
        "is not UTF-8 text",
    ),
    ("utf-16", '{"events": []}'.encode("utf-16"), r"is not UTF-8 text \(byte 0xff at offset 0\)"),
    ("nul-bytes", b"\x00" * 64, r"not a valid input script \(JSON: "),
    ("empty", b"", r"not a valid input script \(JSON: Expecting value"),
    ("whitespace", b"  \n\t ", r"not a valid input script \(JSON: "),
    ("truncated", b'{"events": [{"frame": 1, "ty', r"not a valid input script \(JSON: "),
    ("trailing-comma", b'{"events": [],}', r"not a valid input script \(JSON: "),
    ("bom", b'\xef\xbb\xbf{"events": []}', "not a valid input script .*BOM"),
    ("toml-in-json", b'[[events]]\nframe = 1\ntype = "quit"\n', "not a valid input script"),
    ("nested-arrays", b"[" * 100_000, "nested too deeply to be JSON"),
    ("nested-objects", b'{"a":' * 100_000, "nested too deeply to be JSON"),
]


def _binding(**fields):
    return _j({"inputs": [dict({"axis": 4}, **fields), {}]})


#: (id, file name, content, regex of the message after "<path>: "), for two inputs.
BAD_CONFIGS = [
    ("list", "c.json", b"[]", "the top level must be an object .*got list"),
    ("number", "c.json", b"1", "the top level must be an object .*got int"),
    (
        "unknown-key",
        "c.json",
        _j({"inputs": [{}, {}], "deadzone": 0.1}),
        "unknown field 'deadzone'",
    ),
    ("no-inputs", "c.json", _j({"dead_zone": 0.1}), "needs the field 'inputs'"),
    ("inputs-table", "c.json", _j({"inputs": {"axis": 1}}), "inputs must be a list, got dict"),
    ("inputs-string", "c.json", _j({"inputs": "ab"}), "inputs must be a list, got str"),
    ("inputs-count", "c.json", _j({"inputs": [{}]}), "inputs must list 2 bindings, got 1"),
    ("binding-number", "c.json", _j({"inputs": [1, 2]}), r"inputs\[0\] must be an object"),
    ("binding-unknown", "c.json", _binding(axes=0), r"inputs\[0\] is a bad binding: unknown"),
    ("axis-string", "c.json", _binding(axis="4"), r"inputs\[0\]\.axis must be an integer"),
    ("axis-negative", "c.json", _binding(axis=-1), r"inputs\[0\]\.axis"),
    ("axis-true", "c.json", _binding(axis=True), r"inputs\[0\]\.axis"),
    ("axis-1.5", "c.json", _binding(axis=1.5), r"inputs\[0\]\.axis"),
    ("invert-string", "c.json", _binding(invert="yes"), r"inputs\[0\]\.invert must be true"),
    ("invert-1", "c.json", _binding(invert=1), r"inputs\[0\]\.invert"),
    ("keys-string", "c.json", _binding(keys_pos="up"), r"inputs\[0\]\.keys_pos must be a list"),
    ("keys-number", "c.json", _binding(keys_neg=[5]), r"inputs\[0\]\.keys_neg\[0\] must be a key"),
    (
        "keys-unknown",
        "c.json",
        _binding(keys_pos=["up", "warp"]),
        r"inputs\[0\]\.keys_pos\[1\] is not a pygame key name: 'warp'",
    ),
    (
        "dead-zone-1.5",
        "c.json",
        _j({"inputs": [{}, {}], "dead_zone": 1.5}),
        r"dead_zone must be a number in \[0, 1\), got 1\.5",
    ),
    ("dead-zone-1", "c.json", _j({"inputs": [{}, {}], "dead_zone": 1}), "dead_zone"),
    ("dead-zone-negative", "c.json", _j({"inputs": [{}, {}], "dead_zone": -0.1}), "dead_zone"),
    ("dead-zone-string", "c.json", _j({"inputs": [{}, {}], "dead_zone": "0.1"}), "dead_zone"),
    ("dead-zone-nan", "c.json", b'{"inputs": [{}, {}], "dead_zone": NaN}', "dead_zone .*nan"),
    ("dead-zone-true", "c.json", _j({"inputs": [{}, {}], "dead_zone": True}), "dead_zone"),
    ("dead-zone-null", "c.json", _j({"inputs": [{}, {}], "dead_zone": None}), "dead_zone"),
    ("ramp-negative", "c.json", _j({"inputs": [{}, {}], "ramp_s": -1}), r"ramp_s .*\[0, 10\]"),
    ("ramp-huge", "c.json", _j({"inputs": [{}, {}], "ramp_s": 1e300}), "ramp_s"),
    ("ramp-infinity", "c.json", b'{"inputs": [{}, {}], "ramp_s": Infinity}', "ramp_s .*inf"),
    ("ramp-string", "c.json", _j({"inputs": [{}, {}], "ramp_s": "x"}), "ramp_s .*'x'"),
    ("binary", "c.json", bytes(range(255, -1, -1)), "the input config is not UTF-8 text"),
    ("truncated-json", "c.json", b'{"inputs": [{"axis": 4}, {', r"not a valid input config \(JSON"),
    ("nested-json", "c.json", b"[" * 100_000, "nested too deeply to be JSON"),
    ("toml-truncated", "c.toml", b"dead_zone = ", r"not a valid input config \(TOML: "),
    ("toml-garbage", "c.toml", b"[[inputs]\naxis = 4\n", r"not a valid input config \(TOML: "),
    ("toml-inputs-number", "c.toml", b"inputs = 5\n", "inputs must be a list, got int"),
    ("toml-inputs-table", "c.toml", b"[inputs]\naxis = 4\n", "inputs must be a list, got dict"),
    (
        "toml-axis-string",
        "c.toml",
        b'[[inputs]]\naxis = "x"\n[[inputs]]\n',
        r"inputs\[0\]\.axis must be an integer >= 0, got 'x'",
    ),
    ("toml-nan", "c.toml", b"dead_zone = nan\n[[inputs]]\n[[inputs]]\n", "dead_zone .*nan"),
    ("toml-inf", "c.toml", b"ramp_s = inf\n[[inputs]]\n[[inputs]]\n", "ramp_s .*inf"),
    ("toml-date", "c.toml", b"ramp_s = 1979-05-27\n[[inputs]]\n[[inputs]]\n", "ramp_s"),
    ("toml-upper-suffix", "C.TOML", b"dead_zone = 2.0\n[[inputs]]\n[[inputs]]\n", "dead_zone"),
    ("toml-binary", "c.toml", b"\xff\xfe\x00\x01", "the input config is not UTF-8 text"),
    ("toml-nested", "c.toml", b"a = " + b"[" * 100_000, "nested too deeply to be TOML"),
    ("json-as-toml", "c.toml", _j({"inputs": [{}, {}]}), r"not a valid input config \(TOML"),
]


def _refused(load, path, regex):
    with pytest.raises(ArgumentError) as err:
        load(path)
    message = str(err.value)
    assert message.startswith(f"{path}: "), message
    assert "\n" not in message and len(message) < 400, message
    assert re.search(regex, message[len(str(path)) + 2 :]), message
    tally.add(SUITE, refused=1)


@pytest.mark.parametrize("name, content, regex", BAD_SCRIPTS, ids=[c[0] for c in BAD_SCRIPTS])
def test_bad_input_scripts(name, content, regex, tmp_path):
    pygame.init()
    path = tmp_path / f"{name}.json"
    path.write_bytes(content)
    _refused(Script.load, path, regex)


@pytest.mark.parametrize("name, file, content, regex", BAD_CONFIGS, ids=[c[0] for c in BAD_CONFIGS])
def test_bad_input_configs(name, file, content, regex, tmp_path):
    pygame.init()
    path = tmp_path / file
    path.write_bytes(content)
    _refused(lambda p: InputConfig.load(p, 2), path, regex)


@pytest.mark.parametrize(
    "load", [Script.load, lambda p: InputConfig.load(p, 2)], ids=["script", "config"]
)
def test_unreadable_files(load, tmp_path):
    _refused(load, tmp_path / "missing.json", "cannot read the input .*: No such file")
    _refused(load, tmp_path, "cannot read the input .*: Is a directory")


def test_good_files_still_load(tmp_path):
    """The formats the module docstrings show, and what the Recorder writes, load."""
    pygame.init()
    path = tmp_path / "s.json"
    path.write_text(
        json.dumps(
            {
                "events": [{"frame": 120, "type": "quit"}],
                "per_trial": [
                    {"frame": 0, "type": "keydown", "key": "up"},
                    {"frame": 25, "type": "keyup", "key": "up"},
                    {"frame": 30, "type": "joyaxis", "axis": 0, "value": 0.8},
                    {"frame": 31, "type": "joyaxis", "axis": 1, "value": -1, "instance_id": 2},
                ],
            }
        )
    )
    script = Script.load(path)
    assert sorted(script.per_trial) == [0, 25, 30, 31] and script.per_trial[31][0].value == -1.0
    cfg = tmp_path / "pad.toml"
    cfg.write_text(
        "dead_zone = 0\nramp_s = 10\n[[inputs]]\naxis = 4\ninvert = true\n"
        'keys_pos = ["up"]\n[[inputs]]\nkeys_neg = ["left shift"]\n'
    )
    config = InputConfig.load(cfg, 2)
    assert (config.dead_zone, config.ramp_s, config.bindings[1].axis) == (0.0, 10.0, None)
