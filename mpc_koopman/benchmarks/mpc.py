"""``mpc-koopman bench mpc``: MPC time per ``control()`` against qpsolvers+DAQP and CVXPY-DPP.

6 states, 2 inputs, horizon 30, input box only; every ratio is measured in this process.
Targets: fastest back end <= plain qpsolvers+DAQP on the condensed QP, >= 20x faster than a
CVXPY-DPP re-solve, one ``SharedController.step`` (clipped LQR, half-plane gate) within
2x of its arithmetic written bare in numpy (gain, clip, sign test), and the lifted MPC's
time per step within 1.5x from 10 to 200 basis functions (:mod:`.lifted`). ``--quick`` uses
fewer states and back ends. The measured figures are in docs/mpc.md.
"""

import time

import numpy as np

import solvers

from ..gating import HalfPlane
from ..linear_model import LinearModel
from ..lqr import LQRController
from ..shared import SharedController
from .solver_compare import baseline_times


def step_overhead(rounds=5, calls=20000):
    """Best seconds per call of ``SharedController.step`` and of its bare arithmetic, on a
    random stable 6-state, 2-input model, the rounds alternating: ``(step, bare)``."""
    rng = np.random.default_rng(0)
    A = np.eye(6) + 0.01 * rng.standard_normal((6, 6))
    B = 0.05 * rng.standard_normal((6, 2))
    lqr = LQRController(LinearModel(A, B, dt=0.02), np.eye(6), np.eye(2), -1.0, 1.0)
    x_ref, x, u_user = np.zeros(6), np.full(6, 0.3), np.array([0.5, -0.2])
    shared, K, lo, hi = SharedController(lqr, HalfPlane(), x_ref), lqr.K, lqr.u_min, lqr.u_max

    def bare():
        u = np.clip(-K @ (x - x_ref), lo, hi)
        return np.where(np.sign(u_user) == np.sign(u), u_user, 0.0)

    def step():
        return shared.step(x, u_user)

    best = {bare: np.inf, step: np.inf}
    for _ in range(rounds):
        for f in best:
            t0 = time.perf_counter()
            for _ in range(calls):
                f()
            best[f] = min(best[f], (time.perf_counter() - t0) / calls)
    return best[step], best[bare]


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
    from .lifted import lifted_times

    times, spread = lifted_times(sizes=(10, 200), calls=60 if getattr(args, "quick", False)
                                 else 200)
    res.update(lifted_us={str(n): t * 1e6 for n, t in times.items()}, lifted_spread=spread)
    print("lifted MPC (Van der Pol, N = 30, daqp), median per control(): "
          + ", ".join(f"{n} RBFs {t * 1e6:.0f} us" for n, t in times.items())
          + f": {spread:.2f}x from the fewest to the most (want <= 1.5)")
    step, bare = step_overhead(calls=5000 if getattr(args, "quick", False) else 20000)
    res.update(step_us=step * 1e6, bare_us=bare * 1e6, step_ratio=step / bare)
    print(f"SharedController.step {res['step_us']:.1f} us, the same arithmetic bare in numpy "
          f"{res['bare_us']:.1f} us: {res['step_ratio']:.2f}x (want <= 2)")
    res["pass"] = (res["ratio_vs_qpsolvers"] <= 1.0 and res["speedup_vs_dpp"] >= 20
                   and res["step_ratio"] <= 2.0 and spread <= 1.5)
    return res
