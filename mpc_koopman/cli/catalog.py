"""``mpc-koopman scenarios``: the systems ``--scenario`` takes (this module is ``catalog``:
a module named ``scenarios`` here would hide the package of that name)."""

import scenarios

HELP = """\
List the scenarios --scenario takes by name: the toolkit's own and those of installed
packages (entry points in the group mpc_koopman.scenarios). Besides these, gym:ID flies any
registered Gymnasium environment with a Box action space on a task file (--task FILE; some
IDs have one shipped), and module:factory the environment (or Task) a callable of yours
makes (docs/any-system.md)."""


def register(sub):
    import argparse

    p = sub.add_parser("scenarios", help="list the scenarios --scenario takes",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.set_defaults(func=run)


def run(args):
    from scenarios.gym import TASKS

    for name in scenarios.names():
        print(f"{name:24s} {scenarios.entry(name).summary}")
    shipped = sorted(f"gym:{p.stem}" for p in TASKS.glob("*.toml"))
    print(f"{'gym:ID':24s} any Gymnasium environment with a Box action space, on --task FILE "
          f"(shipped: {', '.join(shipped)})")
    print(f"{'module:factory':24s} your callable returning a gymnasium.Env (with --task FILE) "
          "or a Task")
    return 0
