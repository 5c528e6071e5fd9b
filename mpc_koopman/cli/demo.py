"""``mpc-koopman demo``: the paper's study on the defaults, end to end."""

import argparse

from mpc_koopman.cli.options import DEFAULTS, out_folder
from mpc_koopman.cli.study import add_study_options, run

HELP = """\
The main job on the embedded defaults: synthetic pilots fly the pymunk lunar lander, their
demonstrations train Koopman (EDMD) models, and the paper's study (16 participants, 10
trials per paradigm, seed 0) compares User control with Individual, General and Expert
shared control under the half-plane gate and the LQR. Prints the summary and where the
report is; the options of `mpc-koopman study` change any of it."""


def register(sub):
    p = sub.add_parser(
        "demo",
        help="the paper's study on the defaults (start here)",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_study_options(p, participants=DEFAULTS.participants, trials=DEFAULTS.trials,
                      seed=DEFAULTS.seed)
    p.add_argument(
        "--out",
        type=out_folder,
        default="mpc-koopman-demo",
        help="output folder (default %(default)s)",
    )
    p.set_defaults(func=run)
