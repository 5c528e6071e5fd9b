"""``python -m solvers.compare``: the closed-loop comparison of the QP back ends.

The comparison needs the MPC and the models, which live one layer up in ``mpc_koopman``;
this layer must not import that. The least bad way to honour both the layering and the
command the issue asks for: this module imports nothing of ``mpc_koopman`` at import time,
and only its ``__main__`` block hands the arguments to ``mpc-koopman solvers compare``
(the CLI is the project's composition root). Importing :mod:`solvers.compare` stays
harmless; the logic is :mod:`mpc_koopman.solver_compare`.
"""

import sys


def main(argv=None):
    """Run ``mpc-koopman solvers compare`` with ``argv`` (default: the command line)."""
    from importlib import import_module

    cli = import_module("mpc_koopman.cli")  # upward only here, at run time, by name
    return cli.main(["solvers", "compare", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
