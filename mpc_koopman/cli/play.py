"""``mpc-koopman play``: fly the lander by keyboard or joystick, alone or under shared control."""

import argparse
import os

from mpc_koopman.cli import load_scenario
from mpc_koopman.cli.options import (
    add_control_options,
    add_model_options,
    control_kwargs,
    in_file,
    integer,
    model_kwargs,
    out_file,
    out_folder,
    png_file,
    real,
    safe_name,
)

HELP = """\
Fly the task's system in a window: keyboard (the lander: Up/W main engine, Left/Right or
A/D side engines; the cart-pole: Left/Right or A/D push the cart; a held key ramps up over
0.4 s) or any joystick/gamepad (the lander: right stick up main engine, left stick sideways
side engines; the cart-pole: left stick sideways; --input-config remaps). The panel under
the scene shows, per input, your input (white), the optimal input u* (gray) and the one
sent, coloured by the gate's own decision (green: passed yours, amber: replaced it with u*,
blue: blended the two, violet: limited it, red: blocked it, cyan: a safety filter's input,
pink: changed otherwise). --scale 2 draws the window twice as large. R restarts, Esc quits.
Every trial is written under --out in the study's trial format (cut-short trials as
"aborted"); the frame-time figures (median, p99, max, frames over the budget, by stage) are
printed at exit and go to --out/logs/play.log. Without --model the model is learned from
the task's heuristic pilot and cached ($MPC_KOOPMAN_CACHE, default ~/.cache/mpc-koopman);
--form lifted/ltv fly the nonlinear models (with --controller mpc), and --online learns
each trial you fly (the controller is rebuilt after every trial; the log says how well the
model had predicted it)."""


def add_app_options(p):
    """Options of the window, the inputs and the loop, shared by ``play`` and ``session``."""
    g = p.add_argument_group("window, input and loop")
    g.add_argument(
        "--pace",
        type=real(1, 1000),
        metavar="HZ",
        help="frames (= physics steps) per second; default 50 (real time) with a "
        "window, unpaced with --headless; the paper flew at 10",
    )
    g.add_argument(
        "--input-config",
        type=in_file,
        metavar="FILE",
        help="JSON/TOML file remapping keys and joystick axes (see mpc_koopman.app.inputs)",
    )
    g.add_argument(
        "--input-script",
        type=in_file,
        metavar="FILE",
        help="replay input events from FILE through the event queue (see mpc_koopman.app.script)",
    )
    g.add_argument(
        "--record-script",
        type=out_file,
        metavar="FILE",
        help="write this run's input events to FILE, for --input-script",
    )
    g.add_argument(
        "--scale",
        type=real(1, 4),
        default=1.0,
        metavar="X",
        help="window size over the default (scene and panel drawn X times larger, the "
        "physics unchanged), 1 to 4 (default %(default)s)",
    )
    g.add_argument("--headless", action="store_true", help="no window (SDL dummy video driver)")
    g.add_argument("--frames", type=integer(1), metavar="N", help="stop after N frames")
    g.add_argument("--screenshot", type=png_file, metavar="FILE", help="save the last frame as PNG")


def register(sub):
    p = sub.add_parser(
        "play",
        help="fly by keyboard or joystick, alone or under shared control",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--paradigm",
        choices=["user", "shared"],
        default="shared",
        help="user: your input unchanged; shared: gated against u* (default)",
    )
    p.add_argument(
        "--model",
        type=in_file,
        metavar="FILE",
        help="LinearModel file (mpc-koopman fit); default: the pilot's",
    )
    p.add_argument(
        "--out",
        type=out_folder,
        default="mpc-koopman-play",
        help="output folder (default %(default)s)",
    )
    p.add_argument(
        "--participant",
        default="play",
        type=safe_name,
        help="participant ID in the trial files: letters, digits, '_' or '-' (default %(default)s)",
    )
    p.add_argument(
        "--record-as",
        choices=["user", "individual", "general", "expert"],
        help="paradigm the trials are filed under (default: user, or expert for shared "
        "control with the pilot's model, general with --model)",
    )
    p.add_argument(
        "--seed",
        type=integer(0),
        default=0,
        help="seed of the trials' starts (default %(default)s)",
    )
    add_control_options(p)
    add_model_options(p)
    add_app_options(p)
    p.set_defaults(func=run)


def start_pygame(args):
    """Environment settings that must precede pygame's import and display start."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")  # no sound: no audio device probed
    if args.headless:
        os.environ["SDL_VIDEODRIVER"] = "dummy"
        os.environ["SDL_AUDIODRIVER"] = "dummy"


def frame_rate(args):
    """The frames per second of the options: ``--pace``, else 50 with a window and unpaced
    (None) with ``--headless``."""
    return args.pace if args.pace is not None else (None if args.headless else 50.0)


def make_app(args, task, env, log, caption):
    """The App of a run from the shared options."""
    import pygame

    from mpc_koopman.app.inputs import InputConfig, UserInput
    from mpc_koopman.app.loop import App
    from mpc_koopman.app.script import Recorder, Script

    pygame.init()  # key names resolve only after it
    pace = frame_rate(args)
    config = InputConfig.load(args.input_config, task.nu, task.extra.get("bindings"))
    user = UserInput(config, pace or 1.0 / task.dt)
    script = Script.load(args.input_script) if args.input_script else None
    recorder = Recorder() if args.record_script else None
    return App(
        env,
        user,
        task.input_names or [f"u{i}" for i in range(task.nu)],
        pace=pace,
        frames=args.frames,
        script=script,
        recorder=recorder,
        log=log,
        caption=caption,
        scale=args.scale,
    )


def finish(app, args):
    """Screenshot, recorded script and the frame-time line; returns that line."""
    if args.screenshot:
        app.screenshot(args.screenshot)
    if app.recorder is not None:
        app.recorder.save(args.record_script)
    line = app.timing_line()
    if line:
        app.log(line)
    app.close()
    return line


def study_config(args, task, **kw):
    """The StudyConfig of the options, checked against ``task`` before any window opens."""
    from mpc_koopman.study import StudyConfig

    config = StudyConfig(**control_kwargs(args), seed=args.seed, **kw)
    config.check_task(task, synthetic=False)  # (a person flies)
    return config


def run(args):
    start_pygame(args)
    from mpc_koopman.app.loop import Stop
    from mpc_koopman.app.session import drive
    from mpc_koopman.core.io import inside
    from mpc_koopman.session.play import PlaySession

    task = load_scenario(args.scenario, args.task_file, args.demos)
    config = study_config(args, task, **model_kwargs(args))
    env = task.make_env(render_mode="rgb_array")
    app = None
    engine = PlaySession(  # the model is learnt before the window opens
        task,
        config,
        args.out,
        paradigm=args.paradigm,
        model_file=args.model,
        participant=args.participant,
        record_as=args.record_as,
        env=env,
        pace=frame_rate(args) or 1.0 / task.dt,
        log=lambda line: app.log(line),  # the window's log, from its first stage on
    )
    app = make_app(args, task, env, inside(args.out, "logs", "play.log"), "mpc-koopman play")
    try:
        drive(app, engine)
    except Stop:
        pass
    finally:
        line = finish(app, args)
    print(f"{len(engine.written)} trial(s) under {args.out / 'trials' / args.participant}")
    if line:
        print(line)
    return 0
