"""``mpc-koopman demo``: a small study on the defaults, end to end, in a few minutes."""

import argparse
from pathlib import Path

from .study import add_study_options, run

HELP = """\
The main job on the embedded defaults: synthetic pilots fly the pymunk lunar lander, their
demonstrations train Koopman (EDMD) models, and a smaller version of the paper's study
(8 participants, 5 trials per paradigm) compares User control with Individual, General and
Expert shared control under the half-plane gate. Prints the summary and where the report is."""


def register(sub):
    p = sub.add_parser(
        "demo",
        help="a small study on the defaults (start here)",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_study_options(p, participants=8, trials=5, seed=1)
    p.add_argument(
        "--out",
        type=Path,
        default=Path("mpc-koopman-demo"),
        help="output folder (default %(default)s)",
    )
    p.set_defaults(func=run)
