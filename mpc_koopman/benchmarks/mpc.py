"""``mpc-koopman bench mpc``: MPC time per ``control()`` against qpsolvers+DAQP and CVXPY-DPP.

6 states, 2 inputs, horizon 30, input box only; every ratio is measured in this process.
Targets of the issue: fastest back end <= plain qpsolvers+DAQP on the condensed QP, and
>= 20x faster than a CVXPY-DPP re-solve. ``--quick`` uses fewer states and back ends.
The measured figures are in docs/mpc.md.
"""

import solvers

from .solver_compare import baseline_times


def run(args):
    names = solvers.available()
    if getattr(args, "quick", False):
        names = [n for n in names if not n.startswith("qpsolvers:")]
    res = baseline_times(names, n_states=60 if getattr(args, "quick", False) else 150)
    for name, t in sorted(res["per_solver_us"].items(), key=lambda kv: kv[1]):
        print(f"  {name:20s} {t:9.1f} us")
    print(f"  {'qpsolvers+daqp':20s} {res['qpsolvers_daqp_us']:9.1f} us  (baseline)")
    print(f"  {'cvxpy-dpp (osqp)':20s} {res['cvxpy_dpp_us']:9.1f} us  (baseline)")
    print(f"fastest {res['fastest']}: {res['ratio_vs_qpsolvers']:.2f}x qpsolvers+DAQP "
          f"(want <= 1), {res['speedup_vs_dpp']:.0f}x faster than CVXPY-DPP (want >= 20)")
    res["pass"] = res["ratio_vs_qpsolvers"] <= 1.0 and res["speedup_vs_dpp"] >= 20
    return res
