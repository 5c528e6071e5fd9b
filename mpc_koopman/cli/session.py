"""``mpc-koopman session``: the study's protocol with one participant at the controls."""

import argparse
import sys
from pathlib import Path

from mpc_koopman.cli import load_scenario
from mpc_koopman.cli.options import add_control_options, integer, out_folder, real, safe_name
from mpc_koopman.cli.play import (
    add_app_options,
    finish,
    frame_rate,
    make_app,
    start_pygame,
    study_config,
)

HELP = """\
Run the seed paper's protocol with one participant (a person at the keyboard or gamepad):

  1. Training: trials until 3 successes in a row, or 15 minutes of flying.
  2. 10 recorded (observed) trials flown without assistance; the participant's Individual
     model is fitted on them (saved as --out/models/ID.npz).
  3. The four paradigms, 10 trials each: User Control (no assistance) and Individual,
     General and Expert Koopman shared control, in the counterbalanced order of the
     participant's row of a balanced Latin square: the row is the number in the ID minus one
     (P01 -> row 0, P02 -> row 1, ...; rows repeat every 4), as in the synthetic study.

A pause screen before each stage says what comes next (Space continues). The participant is
told whether a block is assisted, not which model assists. The General and Expert models come
from files (--general FILE --expert FILE; fit them with `mpc-koopman fit` from other
participants' and an expert's observed trials), or "pilot" for the model of the task's
heuristic pilot.

Every trial is written whole to --out/trials/ID/ as soon as it ends, in the synthetic study's
format, so `mpc-koopman report DIR` analyses people and synthetic pilots alike. Closing the
window, Esc or Ctrl-C loses no completed trial (only the one in flight); the same command
resumes the session where it stopped. The log, with the frame-time figures, is
--out/logs/ID.log."""


def register(sub):
    p = sub.add_parser(
        "session",
        help="run the study's protocol with one participant",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--participant",
        required=True,
        metavar="ID",
        type=safe_name,
        help="participant ID with a number, e.g. P03 (letters, digits, '_' or '-')",
    )
    p.add_argument(
        "--out",
        type=out_folder,
        required=True,
        help="study folder (resumes the participant's session)",
    )
    p.add_argument(
        "--general",
        required=True,
        type=model_spec,
        metavar="FILE",
        help='General model file, or "pilot"',
    )
    p.add_argument(
        "--expert",
        required=True,
        type=model_spec,
        metavar="FILE",
        help='Expert model file, or "pilot"',
    )
    p.add_argument(
        "--seed",
        type=integer(0),
        default=0,
        help="study seed of the trials' starts (default %(default)s)",
    )
    add_control_options(p)
    add_app_options(p)
    g = p.add_argument_group(
        "protocol (defaults: the paper's; smaller values pilot the protocol or test it)"
    )
    g.add_argument(
        "--trials",
        type=integer(1, 1000),
        default=10,
        help="trials per paradigm (default %(default)s)",
    )
    g.add_argument(
        "--observed",
        type=integer(1, 1000),
        default=10,
        help="recorded trials for the Individual model (default %(default)s)",
    )
    g.add_argument(
        "--streak",
        type=integer(1, 1000),
        default=3,
        help="successes in a row that end training (default %(default)s)",
    )
    g.add_argument(
        "--training-minutes",
        type=real(0, 24 * 60, low_inclusive=False),
        default=15.0,
        help="flying time that ends training (default %(default)s)",
    )
    g.add_argument(
        "--max-steps",
        type=integer(1, 1_000_000),
        help="longest trial in steps (default: the scenario's)",
    )
    g.add_argument(
        "--pause-frames",
        type=integer(0),
        metavar="N",
        help="pause screens continue after N frames instead of on Space",
    )
    g.add_argument(
        "--result-frames",
        type=integer(0),
        default=75,
        metavar="N",
        help="frames a trial's result stays up unless Space is pressed (default %(default)s)",
    )
    p.set_defaults(func=run)


def model_spec(text):
    """argparse ``type`` of ``--general``/``--expert``: "pilot" or an existing model file."""
    if text == "pilot":
        return text
    if not Path(text).is_file():
        raise argparse.ArgumentTypeError(
            f"no such model file: {text} (make one with `mpc-koopman fit`, or pass 'pilot')"
        )
    return Path(text)


def _model(spec, task, option):
    """The model of ``--general``/``--expert`` (``option``), checked against ``task`` before
    anything is flown."""
    from mpc_koopman.models.linear import LinearModel
    from mpc_koopman.session.models import check_model, pilot_model

    if spec == "pilot":
        return pilot_model(task)
    model = LinearModel.load(spec)
    check_model(model, task, f"{option} {spec}")
    return model


def run(args):
    start_pygame(args)
    from mpc_koopman.app.loop import Stop
    from mpc_koopman.app.session import drive
    from mpc_koopman.core.io import inside
    from mpc_koopman.session.engine import StudySession, participant_row

    participant_row(args.participant)  # fail before any window if the ID has no number
    task = load_scenario(args.scenario, args.task_file, args.demos)
    config = study_config(
        args, task, trials=args.trials, observed=args.observed, streak=args.streak
    )
    models = {
        "general": _model(args.general, task, "--general"),
        "expert": _model(args.expert, task, "--expert"),
    }
    kw = {} if args.max_steps is None else {"max_steps": args.max_steps}
    env = task.make_env(render_mode="rgb_array", **kw)
    app = None
    session = StudySession(
        task,
        config,
        args.participant,
        args.out,
        models,
        env=env,
        training_minutes=args.training_minutes,
        pause_frames=args.pause_frames,
        result_frames=args.result_frames,
        max_steps=int(getattr(env.unwrapped, "max_steps", 1000)),
        pace=frame_rate(args) or 1.0 / task.dt,
        log=lambda line: app.log(line),  # the window's log, from its first stage on
    )
    app = make_app(
        args,
        task,
        env,
        inside(args.out, "logs", f"{args.participant}.log"),
        f"mpc-koopman session {args.participant}",
    )
    summary, status = None, 0
    try:
        summary = drive(app, session)
    except Stop as stop:
        session.log(f"stopped ({stop.reason}); run the same command to resume")
        status = 3
    finally:
        line = finish(app, args)
    if summary is None:
        print(
            f"session stopped; completed trials are in {args.out / 'trials' / args.participant}; "
            "run the same command to resume",
            file=sys.stderr,
        )
    else:
        print(
            f"session {args.participant} complete: order {', '.join(summary['order'])}, "
            f"{summary['training']} training trials; analyse with `mpc-koopman report {args.out}`"
        )
    if line:
        print(line)
    return status
