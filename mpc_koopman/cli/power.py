"""``mpc-koopman power``: the participants a study needs, by formula or by simulation."""

import argparse
import json
import sys

from mpc_koopman.cli.study import MAX_PEOPLE, add_study_options, config_from, executor_for
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_unique

HELP = """\
The power of the study at each N participants of --n: a pilot study of --participants
people (the population, gate, controller and model of the options; under --out/pool, and
resumed from there) gives each measure's effect, and the formula (statsmodels'
FTestAnovaPower, a one-way ANOVA of independent normal groups) its power curve. With
--simulate, --studies studies of N participants drawn from the pilot's people are each
analysed as a study is (one-way ANOVA + Holm, the finding judged as the report does; the
repeated-measures ANOVA of the participants' means), and the share that finds the effect is
the empirical power, beside the formula's: it says which N reaches 80 % for each finding, and
where the formula's assumptions do not hold. Writes power.json and power.png under --out.

Example:
  mpc-koopman power --simulate --population FILE --gate half-plane \\
      --n 16,32,64,128,256 --studies 200 --out DIR"""


def n_list(text):
    """argparse ``type`` of ``--n``: comma-separated participant counts, each in [2, 10^5],
    no one twice."""
    texts = text.split(",")
    try:
        values = [int(t) for t in texts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}"
                                         ) from None
    bad = [v for v in values if not 2 <= v <= 100_000]
    if bad:
        raise argparse.ArgumentTypeError(f"each N must be in [2, 100000], got {bad[0]}")
    try:
        check_unique(texts, "n", key=int)
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return sorted(values)


def register(sub):
    from mpc_koopman.cli.options import integer, out_folder
    from mpc_koopman.study.power_sim import MAX_STUDIES

    p = sub.add_parser("power", help="participants a study needs: the formula, or simulated "
                       "studies", description=HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_study_options(p, participants=32, trials=10, seed=0)
    p.add_argument("--simulate", action="store_true",
                   help="simulate --studies studies per N with the study's analysis, beside "
                   "the formula")
    p.add_argument("--n", type=n_list, default=[16, 32, 64, 128, 256], metavar="N1,N2,...",
                   help="participant counts (default 16,32,64,128,256)")
    p.add_argument("--studies", type=integer(1, MAX_STUDIES), default=200,
                   help="simulated studies per N (default %(default)s)")
    p.add_argument("--out", type=out_folder, required=True,
                   help="output folder: the pilot study under pool/, power.json, power.png")
    p.set_defaults(func=run)
    # (the pilot's size is --participants: its help says so)
    for action in p._actions:
        if action.dest == "participants":
            action.help = (f"participants of the pilot study the effects and the simulated "
                           f"studies draw from (default %(default)s, at most {MAX_PEOPLE})")


def run(args):
    from tqdm import tqdm

    from mpc_koopman.cli import load_scenario
    from mpc_koopman.study import run_study
    from mpc_koopman.study.analysis import trial_rows
    from mpc_koopman.study.power_sim import MEASURES, Pool, formula_power, plot_power, simulate

    config = config_from(args)
    task = load_scenario(config.scenario, args.task_file, args.demos)
    config.check_task(task)
    with executor_for(args) as executor:
        ran = run_study(config, task, args.out / "pool", executor=executor,
                        progress=not args.no_progress)
    pool = Pool(trial_rows(ran["records"], task, ran["population"]))
    if args.simulate:
        bar = tqdm(total=len(MEASURES), unit="measure", desc="simulating", leave=False,
                   disable=args.no_progress)
        with bar:
            result = simulate(pool, args.n, args.studies, seed=args.seed, progress=bar)
    else:
        result = {"n": args.n, "studies": 0, "pool": len(pool.people), "measures": {}}
        for m in MEASURES:
            f, k, units = pool.effect(m)
            result["measures"][m] = {"effect_f": f if f == f and f != float("inf") else None,
                                     "groups": k, "formula": formula_power(f, k, args.n, units)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "power.json").write_text(json.dumps(result, indent=1, allow_nan=False))
    if args.simulate:
        plot_power(result, args.out / "power.png")
    _print(result, args.simulate)
    print(f"\nwritten: {args.out / 'power.json'}"
          + (f", {args.out / 'power.png'}" if args.simulate else ""), file=sys.stdout)
    return 0


def _fmt(value):
    return "   -" if value is None else f"{value:4.2f}"


def _print(result, simulated):
    ns = result["n"]
    head = "".join(f"{n:>7d}" for n in ns)
    print(f"power per N (pilot pool of {result['pool']} participants"
          + (f", {result['studies']} simulated studies per N" if simulated else "") + ")")
    print(f"{'measure':12s} {'row':10s}{head}   N for 80 %")
    for m, c in result["measures"].items():
        f = c["effect_f"]
        f_text = "f = -" if f is None or f != f else f"f = {f:.2f}"
        rows = [("formula", c["formula"], c.get("n_80_formula"))]
        if simulated:
            rows += [("simulated", c["anova"], c["n_80"]),
                     ("+- se", c["se"], None),
                     ("within", c["within"], c["n_80_within"]),
                     ("finding", c["reproduced"], c["n_80_reproduced"])]
        for i, (name, values, n80) in enumerate(rows):
            label = m if i == 0 else ""
            need = "" if name == "+- se" else (f"{n80}" if n80 is not None else f"> {ns[-1]}")
            print(f"{label:12s} {name:10s}" + "".join(f"{_fmt(v):>7s}" for v in values)
                  + f"   {need}")
        print(f"{'':12s} ({f_text}; the formula's assumptions: "
              f"{c.get('assumptions', 'not checked') if simulated else 'not checked'})")
