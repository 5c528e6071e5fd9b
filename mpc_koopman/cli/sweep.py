"""``mpc-koopman sweep``: the study over a grid of pilot deficits or populations, gates and
controllers."""

import argparse

from mpc_koopman.cli import load_scenario
from mpc_koopman.cli.options import (
    DEFAULTS,
    MAX_HORIZON,
    add_scenario_option,
    integer,
    out_folder,
    population,
    real,
    scenario_kwargs,
)
from mpc_koopman.cli.study import MAX_PEOPLE, MAX_TRIALS, add_pilot_option, executor_for
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_unique
from mpc_koopman.shared.gates import get as get_gate

HELP = """\
Run the study at every point of a grid of pilot deficits (trait values fixed for every
participant) or of populations, for each gate and controller, with several seeds: each cell
is a whole study under --out/cells. Writes sweep.csv (a row per cell and paradigm),
effects.csv (shared control against User Control per grid point, with bootstrap confidence
intervals), effect maps and sweep.md, which says which deficits each gate rescues. Rerunning
the same command resumes; no finished cell is flown again.

Example:
  mpc-koopman sweep --grid burst_rate=0,0.03,0.07 --grid delay=1,3 \\
      --gate half-plane --gate replace --participants 8 --trials 5 --seeds 2 --out DIR"""


def grid_axis(text):
    """argparse ``type`` of ``--grid TRAIT=V1,V2,...``: ``(trait, [values])``."""
    from mpc_koopman.pilots import Traits
    from mpc_koopman.pilots.traits import check_trait

    name, sep, values = text.partition("=")
    known = [*Traits.__dataclass_fields__, "observed"]
    if not sep or name not in known:
        raise argparse.ArgumentTypeError(
            f"expected TRAIT=V1,V2,... with a trait of {sorted(known)}, got {text!r}")
    parse = int if name in ("delay", "observed") else float
    texts = values.split(",")
    try:
        parsed = [parse(v) for v in texts]
    except ValueError:
        kind = "integers" if parse is int else "numbers"
        raise argparse.ArgumentTypeError(f"{name}: expected {kind}, got {values!r}") from None
    try:  # (0 and -0.0 are one value: the same cells twice)
        check_unique(texts, name, key=parse)
        for value in parsed if name != "observed" else ():
            check_trait(name, value)
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return name, parsed


def register(sub):
    p = sub.add_parser(
        "sweep",
        help="the study over a grid of deficits or populations, gates and controllers",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--grid", type=grid_axis, action="append", default=[], metavar="TRAIT=V,..",
                   help="a grid axis over a trait's values, or over observed=N1,N2 (the "
                   "Individual models' data); one or two axes")
    p.add_argument("--population", type=population, action="append", default=[],
                   metavar="NAME|FILE", help="a population; two or more: sweep over them "
                   "(default calibrated)")
    add_pilot_option(p, multiple=True)
    p.add_argument("--gate", action="append", default=[], metavar="SPEC",
                   help="a gate spec (repeat for several; default half-plane)")
    p.add_argument("--controller", action="append", default=[], choices=["lqr", "mpc"],
                   help="a controller (repeat for both; default lqr)")
    p.add_argument("--solver", default=DEFAULTS.solver,
                   help="QP back end of the MPC (default %(default)s)")
    p.add_argument("--horizon", type=integer(1, MAX_HORIZON), default=DEFAULTS.horizon,
                   help="MPC horizon in steps (default %(default)s)")
    p.add_argument("--basis", default=DEFAULTS.basis, help="EDMD basis spec (default %(default)s)")
    add_scenario_option(p)
    p.add_argument("--participants", type=integer(1, MAX_PEOPLE), default=DEFAULTS.participants,
                   help="individuals per study (default %(default)s)")
    p.add_argument("--trials", type=integer(1, MAX_TRIALS), default=DEFAULTS.trials,
                   help="trials per paradigm (default %(default)s)")
    p.add_argument("--observed", type=integer(1, MAX_TRIALS),
                   help="observed trials for the Individual model (default: --trials)")
    p.add_argument("--seeds", type=integer(1, 1000), default=1,
                   help="studies per cell, seeds --seed, --seed + 1, ... (default %(default)s)")
    p.add_argument("--seed", type=integer(0), default=DEFAULTS.seed,
                   help="first seed (default %(default)s)")
    p.add_argument("--workers", type=integer(1, 256), default=1,
                   help="worker processes, one cell each (default 1: in this process)")
    p.add_argument("--scheduler", help="address of a Dask scheduler to run the cells on")
    p.add_argument("--connect-timeout", type=real(0, 3600, low_inclusive=False), default=10.0,
                   metavar="S", help="seconds to wait for the --scheduler (default %(default)s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--out", type=out_folder, required=True,
                   help="output folder (resumes if it holds this sweep)")
    p.set_defaults(func=run)


def spec_from(args):
    from mpc_koopman.study import StudyConfig
    from mpc_koopman.study.sweep import SweepSpec

    grid = dict(args.grid)
    if len(grid) != len(args.grid):
        raise ArgumentError("--grid: each trait at most once")
    # gate names are read case-insensitively (core.registry): two gates are the same when
    # their canonical specs are (HALF-PLANE is half-plane, a default parameter spelt out too)
    check_unique(args.gate, "--gate", key=lambda spec: getattr(get_gate(spec), "spec", spec))
    check_unique(args.controller, "--controller")
    check_unique(args.population, "--population")
    populations = args.population or [DEFAULTS.population]
    if len(populations) > 1:
        grid["population"] = populations
    if not grid:
        raise ArgumentError("a sweep needs a --grid or two or more --population")
    base = StudyConfig(participants=args.participants, trials=args.trials,
                       observed=args.observed or args.trials, seed=args.seed,
                       solver=args.solver, horizon=args.horizon, basis=args.basis,
                       **scenario_kwargs(args), population=populations[0],
                       pilot=args.pilot[0] if len(args.pilot) == 1 else "")
    return SweepSpec(grid, tuple(args.gate or [DEFAULTS.gate]),
                     tuple(args.controller or [DEFAULTS.controller]), args.seeds, base,
                     pilots=tuple(args.pilot) if len(args.pilot) > 1 else ())


def run(args):
    from mpc_koopman.study.sweep import run_sweep
    from mpc_koopman.study.sweep_report import write_sweep

    spec = spec_from(args)
    task = load_scenario(spec.base.scenario, args.task_file, args.demos)
    spec.base.check_task(task)
    with executor_for(args) as executor:
        todo, means = run_sweep(spec, task, args.out, executor=executor,
                                progress=not args.no_progress)
    print(write_sweep(spec, todo, means, args.out))
    return 0
