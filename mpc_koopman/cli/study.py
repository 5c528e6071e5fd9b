"""``mpc-koopman study``: the paper's four-paradigm study with synthetic participants."""

import argparse
import contextlib
import os
import sys

from mpc_koopman.cli import load_scenario
from mpc_koopman.cli.options import (
    DEFAULTS,
    add_control_options,
    add_model_options,
    control_kwargs,
    integer,
    model_kwargs,
    out_folder,
    population,
    real,
)
from mpc_koopman.core.errors import ArgumentError, UnknownNameError
from mpc_koopman.study.protocol import MAX_CV_FOLDS

HELP = """\
Run the seed paper's study with synthetic pilots: every participant trains until 3 successes
in a row, flies observed trials that train their Individual model, then flies the four
paradigms (User, Individual, General, Expert Koopman) in a counterbalanced order. Writes one
file per trial, trials.csv, results.json, figures and report.md under --out. Rerunning the
same command resumes: trials already on disk are not flown again."""


#: Largest study the options take: people, and trials per block or stage.
MAX_PEOPLE, MAX_TRIALS = 1000, 1000


def add_study_options(p, *, participants, trials, seed):
    """The options shared by ``study`` and ``demo``."""
    from mpc_koopman.pilots import population_names

    p.add_argument(
        "--participants",
        type=integer(1, MAX_PEOPLE),
        default=participants,
        help="individuals (default %(default)s)",
    )
    p.add_argument(
        "--trials",
        type=integer(1, MAX_TRIALS),
        default=trials,
        help="trials per paradigm (default %(default)s)",
    )
    p.add_argument(
        "--observed",
        type=integer(1, MAX_TRIALS),
        help="observed trials for the Individual model (default: --trials)",
    )
    p.add_argument("--seed", type=integer(0), default=seed, help="study seed (default %(default)s)")
    p.add_argument(
        "--general",
        type=integer(1, MAX_PEOPLE),
        default=DEFAULTS.general,
        help="novices whose data make the General model (default %(default)s)",
    )
    p.add_argument(
        "--max-training",
        type=integer(1, MAX_TRIALS),
        default=DEFAULTS.max_training,
        help="cap on training trials (default %(default)s)",
    )
    p.add_argument(
        "--within-subject",
        action="store_true",
        help="add the within-subject analysis (repeated-measures ANOVA of the participants' "
        "means, a mixed model of success) to the report",
    )
    p.add_argument(
        "--population",
        type=population,
        default=DEFAULTS.population,
        metavar="NAME|FILE",
        help=f"pilot population, one of {', '.join(population_names())} (default "
        "%(default)s), or a TOML file in their format (docs/pilots.md)",
    )
    add_pilot_option(p)
    add_control_options(p)
    add_model_options(p)
    p.add_argument(
        "--cv",
        type=integer(0, MAX_CV_FOLDS),
        default=DEFAULTS.cv,
        metavar="K",
        help="model selection per fit: each model the study fits takes --basis or the linear "
        "basis, whichever predicts its own data better 30 steps ahead in K-fold "
        "cross-validation (for a nonlinear basis on too little data; with --form ltv, --basis "
        "shrunk toward the linear model by the weight that predicts best, the Expert's and "
        "the General model scored on pilots they were not fitted on), K in [2, "
        f"{MAX_CV_FOLDS}] (default %(default)s: --basis always)",
    )
    p.add_argument(
        "--workers",
        type=integer(1, 256),
        default=1,
        help="worker processes (default 1: in this process)",
    )
    p.add_argument("--scheduler", help="address of a Dask scheduler to run the trials on")
    p.add_argument(
        "--connect-timeout",
        type=real(0, 3600, low_inclusive=False),
        default=10.0,
        metavar="S",
        help="seconds to wait for the --scheduler (default %(default)s)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def pilot_family(text):
    """argparse ``type`` of ``--pilot``: a base-pilot family spec, refused in one line when
    its name or an option is bad."""
    from mpc_koopman.pilots import families

    try:
        families.get(text)
    except (ArgumentError, UnknownNameError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None  # (UnknownNameError: unquoted)
    return text


def add_pilot_option(p, multiple=False):
    """``--pilot SPEC``: the base pilot the traits degrade (docs/pilots.md)."""
    from mpc_koopman.pilots import families

    p.add_argument(
        "--pilot",
        type=pilot_family,
        action="append" if multiple else "store",
        default=[] if multiple else None,  # (argparse would parse a string default)
        metavar="SPEC",
        help=f"base-pilot family, one of {', '.join(families.names())} with options as "
        "crossover:wc=2.5 (default: the population file's, else heuristic)"
        + ("; two or more: a pilot axis, the answer compared across them" if multiple else ""),
    )


def register(sub):
    p = sub.add_parser(
        "study",
        help="the four-paradigm study with synthetic pilots",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_study_options(p, participants=DEFAULTS.participants, trials=DEFAULTS.trials,
                      seed=DEFAULTS.seed)
    p.add_argument(
        "--out", type=out_folder, required=True, help="output folder (resumes if it holds a study)"
    )
    p.set_defaults(func=run)


def config_from(args):
    from mpc_koopman.study import StudyConfig

    return StudyConfig(
        participants=args.participants,
        trials=args.trials,
        observed=args.observed or args.trials,
        max_training=args.max_training,
        general=args.general,
        seed=args.seed,
        population=args.population,
        pilot=args.pilot or DEFAULTS.pilot,
        cv=getattr(args, "cv", DEFAULTS.cv),
        **model_kwargs(args),
        **control_kwargs(args),
    )


@contextlib.contextmanager
def executor_for(args):
    """None (in this process), a process pool, or a Dask cluster's executor; closed (pending
    work cancelled) on the way out, so Ctrl-C stops the workers too."""
    if args.scheduler:
        from dask.distributed import Client

        try:
            client = Client(args.scheduler, timeout=args.connect_timeout)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise ArgumentError(
                f"--scheduler {args.scheduler}: no Dask scheduler answered within "
                f"{args.connect_timeout:g} s ({exc})"
            ) from None
        with client:
            yield client.get_executor()  # closing the client cancels its pending futures
    elif args.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        from mpc_koopman.study.workers import init_worker

        pool = ProcessPoolExecutor(args.workers, initializer=init_worker, initargs=(os.getpid(),))
        try:
            yield pool
        finally:
            pool.shutdown(cancel_futures=True)
    else:
        yield None


def run(args):
    from mpc_koopman.study import run as run_study
    from mpc_koopman.study import summary_table

    config = config_from(args)
    task = load_scenario(config.scenario, args.task_file, args.demos)
    config.check_task(task)
    with executor_for(args) as executor:
        results = run_study(
            config, task, args.out, executor=executor, progress=not args.no_progress,
            within=args.within_subject,
        )
    print(summary_table(results))
    print()
    for f in results["findings"]:
        verdict = "reproduced" if f["reproduced"] else "not reproduced"
        print(f"{verdict:15s} {f['measure']}: {f['detail']}")
    print(f"\nreport: {args.out / 'report.md'}", file=sys.stdout)
    return 0
