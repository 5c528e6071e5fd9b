"""``mpc-koopman fit``: learn a LinearModel from recorded trials."""

import argparse

from mpc_koopman.cli import load_scenario
from mpc_koopman.cli.options import add_scenario_option, in_path, out_file, real

HELP = """\
Learn a model from trial files (a person's, a group's or synthetic pilots'): EDMD on the
joint state [x, u] of the recorded states and applied inputs, consecutive pairs inside each
trial only, linearised at the task's goal with the data's mean input, as the study fits its
models. DATA are trial files or folders searched for them (e.g. a session's
trials/P03 folder for that participant's model; several people's folders for a General
model). Use --phase observation to take only the observed trials, as the protocol does.
Prints the number of samples and features and the one-step prediction error."""


def register(sub):
    p = sub.add_parser(
        "fit",
        help="learn a linear model from trial files",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "data", nargs="+", type=in_path, metavar="DATA", help="trial files or folders of them"
    )
    p.add_argument(
        "--basis",
        default="linear",
        help="EDMD basis spec (default %(default)s: the paper's [1, x, u])",
    )
    p.add_argument("--ridge", type=real(0), default=0.0, help="EDMD ridge (default %(default)s)")
    p.add_argument(
        "--phase",
        choices=["training", "observation", "paradigm"],
        action="append",
        help="use only trials of this phase (repeatable; default all)",
    )
    p.add_argument("--out", type=out_file, required=True, help="model file to write (.npz)")
    add_scenario_option(p, "scenario whose task gives the goal")
    p.set_defaults(func=run)


def trial_files(data):
    """The trial files named by ``data`` (files, or folders searched recursively), sorted."""
    files = []
    for d in data:
        if d.is_dir():
            files += sorted(d.rglob("*.npz"))
        elif d.exists():
            files.append(d)
        else:
            raise FileNotFoundError(f"no such file or folder: {d}")
    return files


def run(args):
    import numpy as np

    from mpc_koopman.core.errors import ArgumentError
    from mpc_koopman.models.basis import get as get_basis
    from mpc_koopman.models.edmd import EDMD
    from mpc_koopman.study import TrialRecord

    task = load_scenario(args.scenario)
    get_basis(args.basis).check_dimension(task.nx + task.nu)  # before any file is read
    records = [TrialRecord.load(f) for f in trial_files(args.data)]
    if args.phase:
        records = [r for r in records if r.phase in args.phase]
    records = [r for r in records if r.steps > 0]
    if not records:
        raise ArgumentError("no trials with data to fit in " + ", ".join(map(str, args.data)))
    episodes = [(r.X, r.U_applied) for r in records]
    km = EDMD(args.basis, ridge=args.ridge, dt=task.dt).fit(episodes)
    model = km.linearize(np.asarray(task.x_goal, dtype=float), km.z_mean[km.nx :])
    X1 = np.vstack([X[1:] for X, _ in episodes])
    pred = km.predict(np.vstack([X[:-1] for X, _ in episodes]), np.vstack([U for _, U in episodes]))
    rmse = np.sqrt(np.mean((pred - X1) ** 2, axis=0))
    participants = sorted({r.participant for r in records})
    model.extra = {
        "trials": len(records),
        "participants": participants,
        "phases": sorted({r.phase for r in records}),
    }
    model.save(args.out)
    names = task.state_names or [f"x{i}" for i in range(km.nx)]
    print(
        f"fitted {len(records)} trials of {len(participants)} participant(s): "
        f"{km.n_samples} samples, {km.basis.n_features} features ({args.basis})"
    )
    print("one-step RMSE: " + ", ".join(f"{n} {e:.3g}" for n, e in zip(names, rmse)))
    print(f"model: {args.out}")
    return 0
