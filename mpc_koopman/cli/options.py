"""Options shared by several sub-commands."""

import argparse

from .._validation import check_name
from ..errors import ArgumentError


def safe_name(value):
    """argparse ``type`` of an option that becomes part of a path (``--participant``): a name
    that cannot leave ``--out`` (see :func:`~mpc_koopman._validation.check_name`)."""
    try:
        return check_name(value, "name")
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("name ")) from None


def add_control_options(p):
    """The gate, the controller and the scenario (``study``, ``demo``, ``play``, ``session``)."""
    g = p.add_argument_group("shared control")
    g.add_argument(
        "--gate", default="half-plane", help="gate spec (default %(default)s: the paper's)"
    )
    g.add_argument(
        "--actuator-aware",
        action="store_true",
        help="gate on what the actuators do (a value in an engine's dead zone counts as 0) "
        "instead of the raw input signs the paper compared",
    )
    g.add_argument(
        "--controller",
        choices=["lqr", "mpc"],
        default="lqr",
        help="optimal controller (default %(default)s)",
    )
    g.add_argument("--solver", default="daqp", help="QP back end of the MPC (default %(default)s)")
    g.add_argument(
        "--horizon", type=int, default=30, help="MPC horizon in steps (default %(default)s)"
    )
    g.add_argument("--scenario", default="lunar_lander", help="scenario package under scenarios/")


def control_kwargs(args):
    """The StudyConfig fields that :func:`add_control_options` set."""
    return {
        "gate": args.gate,
        "actuator_aware": args.actuator_aware,
        "controller": args.controller,
        "solver": args.solver,
        "horizon": args.horizon,
        "scenario": args.scenario,
    }
