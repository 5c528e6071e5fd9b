"""The ``mpc-koopman`` command line: one sub-command per module of this package.

Each module named in :data:`COMMANDS` defines ``register(subparsers)`` that adds its parser
and sets ``func`` (called with the parsed arguments, returns an exit code). This package is
the one place of ``mpc_koopman`` that may look a scenario up by name.
"""

import argparse
import importlib
import sys
import warnings

from ..errors import MPCKoopmanError

# Sub-command modules, in the order ``--help`` lists them.
COMMANDS = ["demo", "study", "report", "solvers", "bench", "play", "session", "fit"]


def build_parser():
    parser = argparse.ArgumentParser(
        prog="mpc-koopman",
        description="Learned-model shared control: fit Koopman models, control with LQR/MPC, "
        "gate a user's input, and run the lunar-lander study.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one plain line for a person at a terminal (no source line)."""
    print(f"mpc-koopman: warning: {message}", file=file or sys.stderr)


def main(argv=None):
    """Entry point of the console script; returns the process exit code."""
    warnings.showwarning = _show_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("\ninterrupted; completed work is on disk", file=sys.stderr)
        return 130
    except (MPCKoopmanError, FileNotFoundError) as exc:
        print(f"mpc-koopman {args.command}: error: {exc}", file=sys.stderr)
        return 1


def load_scenario(name):
    """Import ``scenarios.<name>`` and return its :class:`~mpc_koopman.task.Task`."""
    try:
        module = importlib.import_module(f"scenarios.{name}")
    except ModuleNotFoundError as exc:
        raise MPCKoopmanError(f"unknown scenario {name!r}: {exc}") from exc
    return module.make_task()
