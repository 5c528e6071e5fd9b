"""``mpc-koopman solvers compare``: every available QP back end on the same MPC problems.

Writes ``solvers.md`` (a table), ``solvers.json`` (rows and the speed ratios) and
``solvers.png`` (median time per step against horizon) under ``--out``.
"""

import argparse
import json
import sys

import numpy as np

from mpc_koopman.cli.options import add_scenario_option, integer, out_folder


def horizon_list(text):
    """argparse ``type``: comma-separated horizons, each an integer in [1, 1000]."""
    one = integer(1, 1000)
    try:
        return [one(h) for h in text.split(",")]
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc} (comma-separated horizons)") from None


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
    from mpc_koopman.benchmarks.solver_compare import baseline_times, problems, run_comparison
    from mpc_koopman.core.errors import ArgumentError

    horizons, steps = args.horizons, args.steps
    if args.quick:
        horizons, steps = [h for h in horizons if h <= 30] or horizons[:1], min(steps, 40)
    names = solvers.available()
    if args.solvers is not None:
        wanted = args.solvers.split(",")
        unknown = sorted(set(wanted) - set(names))
        if unknown:
            raise ArgumentError(f"--solvers: unknown back ends {unknown}; installed: "
                                + ", ".join(names))
        names = wanted
    from mpc_koopman.cli import load_scenario
    from mpc_koopman.rollout.demonstrations import pilot_model

    task = load_scenario(args.scenario)
    lander = pilot_model(task, seed=args.seed)  # the scenario's model, learned from data
    n_problems = len(problems(np.random.default_rng(args.seed)))
    with tqdm(total=n_problems * len(horizons) * len(names), desc="solvers", unit="run",
              file=sys.stderr) as bar:
        rows = run_comparison(names, horizons, steps, np.random.default_rng(args.seed), bar,
                              lander=lander, x_goal=task.x_goal,
                              scenario=task.extra.get("solver_compare"))
    ratios = baseline_times(names, n_states=60 if args.quick else 150,
                            rounds=1 if args.quick else 3)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "solvers.json").write_text(json.dumps(
        dict(horizons=horizons, steps=steps, rows=rows, speed=ratios), indent=2))
    table = _markdown(rows, ratios)
    (args.out / "solvers.md").write_text(table)
    _plot(rows, args.out / "solvers.png")
    print(table)
    print(f"wrote {args.out}/solvers.md, solvers.json, solvers.png", file=sys.stderr)
    return 0


def _markdown(rows, ratios):
    head = ("| problem | N | back end | form | median us | p95 us | iters | max dev u0 | "
            "failures |\n|---|---|---|---|---|---|---|---|---|\n")
    body = "".join(
        f"| {r['problem']} | {r['horizon']} | {r['solver']} | {r['form']} | "
        f"{r['median_us']:.0f} | {r['p95_us']:.0f} | {r['median_iter']:.0f} | "
        f"{r['max_du']:.1e} | {r['failures']} |\n" for r in rows)
    speed = (
        f"\nSpeed (6 states, 2 inputs, N = 30, input box only, same process): fastest "
        f"{ratios['fastest']} {ratios['fastest_us']:.0f} us per control(); plain "
        f"qpsolvers+DAQP {ratios['qpsolvers_daqp_us']:.0f} us (ratio "
        f"{ratios['ratio_vs_qpsolvers']:.2f}, want <= 1); CVXPY-DPP "
        f"{ratios['cvxpy_dpp_us']:.0f} us ({ratios['speedup_vs_dpp']:.0f}x slower, want >= 20).\n")
    fastest = "\n## Fastest per problem (median)\n\n| problem | " + " | ".join(
        f"N = {n}" for n in sorted({r["horizon"] for r in rows})) + " |\n"
    horizons = sorted({r["horizon"] for r in rows})
    fastest += "|---|" + "---|" * len(horizons) + "\n"
    for prob in sorted({r["problem"] for r in rows}):
        best = dict(_fastest([r for r in rows if r["problem"] == prob]))
        fastest += f"| {prob} | " + " | ".join(best.get(n, "-") for n in horizons) + " |\n"
    return "# QP back ends in closed loop\n\n" + head + body + speed + fastest


def _fastest(rows):
    """``[(horizon, back end)]``: the fastest median per horizon of one problem's rows."""
    best = {}
    for r in rows:
        if r["horizon"] not in best or r["median_us"] < best[r["horizon"]]["median_us"]:
            best[r["horizon"]] = r
    return [(n, best[n]["solver"]) for n in sorted(best)]


def _plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    problems = sorted({r["problem"] for r in rows})
    names = list(dict.fromkeys(r["solver"] for r in rows))
    # every back end its own colour (tab20 holds 20) and, by family, its own marker and line:
    # qpsolvers' back ends dashed, cvxpy's dotted, the reference (cvxpy-clarabel) in black
    colours = plt.get_cmap("tab20").colors
    style = {}
    for i, name in enumerate(names):
        line = ":" if name.startswith("cvxpy") else "--" if name.startswith("qpsolvers:") else "-"
        style[name] = dict(color="black" if name == "cvxpy-clarabel" else colours[i % 20],
                           marker="osD^v<>ph*XP"[i % 12], linestyle=line)
    fig, axes = plt.subplots(1, len(problems), figsize=(4.6 * len(problems), 4.2), sharey=True,
                             squeeze=False)
    for ax, prob in zip(axes[0], problems, strict=True):
        sub = [r for r in rows if r["problem"] == prob]
        for name in names:
            pts = sorted((r["horizon"], r["median_us"], r["p95_us"]) for r in sub
                         if r["solver"] == name)
            if not pts:
                continue
            N, med, p95 = (np.array(v) for v in zip(*pts, strict=True))
            label = name + (" (reference)" if name == "cvxpy-clarabel" else "")
            ax.errorbar(N, med, yerr=[np.zeros_like(med), p95 - med], capsize=2, lw=1.2,
                        ms=4, label=label, **style[name])
        ax.set(title=prob, xlabel="horizon N", yscale="log")
        fastest = _fastest(sub)
        ax.text(0.02, 0.02, "fastest: " + ", ".join(f"N={n}: {s}" for n, s in fastest),
                transform=ax.transAxes, fontsize=6, va="bottom")
    axes[0][0].set_ylabel("time per step (us): median, whisker to p95")
    axes[0][-1].legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
