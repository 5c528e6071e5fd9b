"""``mpc-koopman solvers compare``: every available QP back end on the same MPC problems.

Writes ``solvers.md`` (a table), ``solvers.json`` (rows and the speed ratios) and
``solvers.png`` (median time per step against horizon) under ``--out``.
"""

import argparse
import sys

from mpc_koopman.cli.options import add_scenario_option, integer, out_folder
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_unique


def horizon_list(text):
    """argparse ``type``: comma-separated horizons, each an integer in [1, 1000]."""
    one = integer(1, 1000)
    texts = text.split(",")
    try:
        horizons = [one(h) for h in texts]
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc} (comma-separated horizons)") from None
    try:  # (a horizon twice: its rows twice)
        check_unique(texts, "horizons", key=one)
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return horizons


def register(sub):
    p = sub.add_parser("solvers", help="QP back ends: list them, compare them",
                       description=__doc__)
    action = p.add_subparsers(dest="action", metavar="ACTION")
    action.add_parser("list", help="the installed back ends").set_defaults(func=_list)
    c = action.add_parser("compare", help="closed-loop comparison of every back end")
    c.add_argument("--horizons", type=horizon_list, default="10,30,50",
                   help="comma-separated (default 10,30,50)")
    c.add_argument("--steps", type=integer(1, 100_000), default=300,
                   help="closed-loop steps per problem (default %(default)s)")
    c.add_argument("--out", type=out_folder, default="solvers-out",
                   help="output folder (default %(default)s)")
    c.add_argument("--quick", action="store_true", help="horizons 10,30 and 40 steps")
    c.add_argument("--solvers", help="comma-separated subset of the back ends")
    c.add_argument("--seed", type=integer(0), default=0, help="seed (default %(default)s)")
    add_scenario_option(c, "scenario whose learned model is the 'lander' problem")
    c.set_defaults(func=compare)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def _list(args):
    import solvers

    print("\n".join(solvers.available()))
    return 0


def compare(args):
    from tqdm import tqdm

    import solvers
    from mpc_koopman.benchmarks.solver_compare import compare as compare_solvers
    from mpc_koopman.cli import load_scenario

    names = solvers.available()
    if args.solvers is not None:
        wanted = args.solvers.split(",")
        check_unique(wanted, "--solvers")
        unknown = sorted(set(wanted) - set(names))
        if unknown:
            raise ArgumentError(f"--solvers: unknown back ends {unknown}; installed: "
                                + ", ".join(names))
        names = wanted
    task = load_scenario(args.scenario, args.task_file, args.demos)
    with tqdm(desc="solvers", unit="run", file=sys.stderr) as bar:
        table = compare_solvers(task, names, args.horizons, args.steps, args.out,
                                seed=args.seed, quick=args.quick, progress=bar)
    print(table)
    print(f"wrote {args.out}/solvers.md, solvers.json, solvers.png", file=sys.stderr)
    return 0
