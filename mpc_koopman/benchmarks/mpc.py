"""``mpc-koopman bench mpc``: MPC time per ``control()`` against qpsolvers+DAQP, CVXPY-DPP and
the bare numpy floor, with and without state bounds.

Input box only (6 states, 2 inputs, horizon 30): targets: fastest back end <= plain
qpsolvers+DAQP on the condensed QP, >= 20x faster than a CVXPY-DPP re-solve, within 3x of
the bare numpy floor (the arithmetic of a clipped-LQR shared-control step: gain, clip, sign
test; :func:`layer_times` says where the rest goes), one ``SharedController.step``
(clipped LQR, half-plane gate) within 2x of that floor, and the lifted MPC's time per step
within 1.5x from 10 to 200 basis functions (:mod:`.lifted`). Along the seed-0 study's trials
(:func:`study_times`): DAQP and boxqp (the box-QP back end's fused path) beside the floor
timed call by call, median <= 2x and p99 <= 5x the floor. State bounds (the scenario's
model learned from its pilot's demonstrations, soft state box, horizon 30,
:func:`.solver_compare.bounded_times`): every back end in every form from random states in
the box, cold and warm; target: the fastest warm median <= 150 us. ``--state-bounds``: the
state-bounded MPC alone on daqp and rowqp (:data:`BOUNDED_SOLVERS`) in the same run, along
the study's trials (:func:`bounded_along`) and from the random states. ``--quick`` uses
fewer states and back ends. The measured figures are in docs/mpc.md and
docs/performance.md.
"""

import time

import numpy as np

import solvers
from mpc_koopman.benchmarks.solver_compare import (
    LANDER,
    LANDER_BOX,
    Q,
    R,
    baseline_times,
    best_median_us,
    bounded_times,
    lander_like,
)
from mpc_koopman.control.lqr import LQRController
from mpc_koopman.control.mpc import MPC
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import as_vector
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.rollout.demonstrations import pilot_model
from mpc_koopman.shared.controller import SharedController
from mpc_koopman.shared.gates import HalfPlane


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


def layer_times(n_states=150, rounds=5):
    """Median microseconds per call of the input-box step on ``daqp`` (the states of
    :func:`.solver_compare.baseline_times`), through each layer in turn, best of ``rounds``:
    ``daqp.Model`` itself on the condensed QP (``update(f=q)``, ``solve()``), the back end
    (``update(q=q)``, ``solve()``), the formulation (``update(x)``, ``solve()``: the shortcut
    tried, the vectors formed) and ``MPC.control``; between the first two, the step's
    arithmetic alone on ``daqp.Model`` (the shortcut's test, the vectors, the solve, u_0:
    the least any layering could cost); and DAQP's median iterations."""
    import daqp

    rng = np.random.default_rng(5)
    model = LinearModel(A=lander_like().A, B=lander_like().B, dt=0.02)
    xs = [np.array([1.5, 2.0, 0.3, 0, 0, 0]) + 0.2 * rng.standard_normal(6)
          for _ in range(n_states)]
    x_ref = np.zeros(6)

    def fresh():
        mpc = MPC(model, Q, R, 30, -1.0, 1.0, solver="daqp")
        return mpc, mpc.formulation

    mpc, form = fresh()
    qs, iterations = [], []
    for x in xs:
        form.update(x)
        qs.append(form.vectors()["q"].copy())
        mpc.control(x, x_ref)
        iterations.append(mpc.iterations)

    def daqp_model():
        m = daqp.Model()
        m.setup(form.H, qs[0], np.zeros((0, form.n)), form.ub.copy(), form.lb.copy(),
                np.zeros(form.n, dtype=np.int32))
        return m

    raw, bare = daqp_model(), daqp_model()
    minus_Kc, kd, F, gd, u_ss, nu = -form.Kc, form.kd, form.F, form.gd, form.u_ss, 2
    lb, ub = form.lb.copy(), form.ub.copy()
    box0 = list(zip(lb[:nu].tolist(), ub[:nu].tolist()))
    q_buffer = np.empty(form.n)

    def arithmetic(x):
        """The step's arithmetic alone on ``daqp.Model``: no check, no layer."""
        e0 = x - x_ref
        v = np.dot(minus_Kc, e0)
        v -= kd
        if all(lo <= a <= hi for a, (lo, hi) in zip(v[:nu].tolist(), box0)):
            if (v >= lb).all() and (v <= ub).all():
                return u_ss + v[:nu]
        np.dot(F, e0, out=q_buffer)
        np.add(q_buffer, gd, out=q_buffer)
        bare.update(f=q_buffer)
        return u_ss + bare.solve()[0][:nu]

    checked, _ = fresh()
    for x in xs:  # (the arithmetic is the step's: the same answers)
        if not np.allclose(arithmetic(x), checked.control(x, x_ref), rtol=0.0, atol=1e-8):
            raise AssertionError(f"layer_times: the bare arithmetic answers otherwise at {x}")
    backend = fresh()[1].backend
    mpc, form = fresh()
    calls = {"daqp.Model": (lambda q: (raw.update(f=q), raw.solve()), qs),
             "arithmetic": (arithmetic, xs),
             "back end": (lambda q: (backend.update(q=q), backend.solve()), qs),
             "formulation": (lambda x: (form.update(x), form.solve()), xs),
             "MPC.control": (lambda x: mpc.control(x, x_ref), xs)}
    out = {name: best_median_us(call, items, rounds) for name, (call, items) in calls.items()}
    return out, float(np.median(iterations))


def study_states(task, participants=2, trials=2):
    """The seed-0 study's states under MPC shared control and its General model: a study of
    ``participants`` x ``trials`` (the lander's defaults otherwise; MPC on DAQP, N = 30) flown
    in a temporary folder; returns (list of (T, nx) states, one per shared-control trial, in
    the study's order; the General LinearModel)."""
    import tempfile

    from mpc_koopman.study import StudyConfig, run_study

    config = StudyConfig(participants=participants, trials=trials, observed=trials,
                         controller="mpc", solver="daqp", seed=0)
    with tempfile.TemporaryDirectory() as out:
        ran = run_study(config, task, out, progress=False)
        trials_x = [r.X[:-1] for r in ran["records"]
                    if r.phase == "paradigm" and r.paradigm != "user"]
        model = LinearModel.load(ran["models"]["general"])
    return trials_x, model


def study_times(task, solvers_=("daqp", "boxqp"), rounds=3, quick=False):
    """Microseconds per ``MPC.control`` on each back end of ``solvers_`` (condensed form)
    along the seed-0 study's trials (:func:`study_states`; each controller reset at each
    trial's start, so the warm starts are a study's) and per bare floor step at the same
    states (the clipped LQR's gain, clip and sign test against a fixed user input, as
    :func:`step_overhead`'s), all timed call by call in turn, each state's best of
    ``rounds`` passes (so that a busy machine's pauses, which hit single calls, are left out
    of all alike): ``floor_median_us``, ``states``, ``active_share`` (the share of calls on
    which a bound was active: the unconstrained plan left the box, by the first back end)
    and per back end ``{solver: {median_us, p99_us, max_us, median_ratio, p99_ratio,
    p99_later_ratio, iterations}}`` (ratios to the floor's median; ``p99_later_ratio``: the
    p99 of every call but a trial's first, at which the reference changes from the one of
    construction; the median iterations of the active calls)."""
    trials, model = study_states(task, *((1, 1) if quick else (2, 2)))
    goal = np.asarray(task.x_goal, dtype=float)
    mpcs = [MPC(model, task.Q, task.R, 30, task.u_min, task.u_max, solver=name,
                form="condensed") for name in solvers_]
    lqr = LQRController(model, task.Q, task.R, task.u_min, task.u_max)
    K, lo, hi, u_user = lqr.K, lqr.u_min, lqr.u_max, np.array([0.5, -0.2])
    best = [[np.full(len(X), np.inf) for X in trials] for _ in mpcs]
    floor = [np.full(len(X), np.inf) for X in trials]
    active, iterations = [], [[] for _ in mpcs]
    clock = time.perf_counter
    for r in range(rounds):
        for j, (X, f) in enumerate(zip(trials, floor)):
            for mpc in mpcs:
                mpc.reset()
            for i, x in enumerate(X):
                t0 = clock()
                u = np.clip(-K @ (x - goal), lo, hi)
                np.where(np.sign(u_user) == np.sign(u), u_user, 0.0)
                f[i] = min(f[i], clock() - t0)
                for k, mpc in enumerate(mpcs):
                    t0 = clock()
                    mpc.control(x, goal)
                    t = clock() - t0
                    best[k][j][i] = min(best[k][j][i], t)
                    if r == 0 and mpc.iterations > 0:
                        iterations[k].append(mpc.iterations)
                if r == 0:
                    active.append(mpcs[0].iterations > 0)
    floor_us = float(np.median(np.concatenate(floor))) * 1e6
    out = dict(floor_median_us=floor_us, states=int(sum(len(X) for X in trials)),
               active_share=float(np.mean(active)))
    for name, times, its in zip(solvers_, best, iterations):
        us = np.concatenate(times) * 1e6
        median, p99 = float(np.median(us)), float(np.percentile(us, 99))
        later = float(np.percentile(np.concatenate([t[1:] for t in times]) * 1e6, 99))
        out[name] = dict(median_us=median, p99_us=p99, max_us=float(us.max()),
                         median_ratio=median / floor_us, p99_ratio=p99 / floor_us,
                         p99_later_ratio=later / floor_us,
                         iterations=float(np.median(its)) if its else 0.0)
    return out


#: The back ends of the state-bounded benchmark: DAQP, and rowqp (DAQP warm, the Riccati
#: interior point and the exact polish otherwise: solvers/rowqp_backend.py).
BOUNDED_SOLVERS = ("daqp", "rowqp")


def bounded_along(task, rounds=3, quick=False, solvers_=BOUNDED_SOLVERS):
    """The state-bounded MPC (the form ``"auto"`` picks, the soft state box
    :data:`.solver_compare.LANDER_BOX`, N = 30) on each back end of ``solvers_`` along the
    seed-0 study's trials (:func:`study_states`), microseconds per ``control``, the back
    ends called in turn at each state: ``warm`` (every call but a trial's first, the
    controller reset at each trial's start) and ``cold`` (from every fifth state, the
    controller reset before it), each state's best of ``rounds`` passes; per back end
    ``{solver: {form, warm_median_us, warm_p95_us, warm_p99_us, cold_...,
    max_du, second_median_us, second_max_us, warm_p99_later_us, tail_iterations}}``
    (``max_du``: the largest |u0 - u0 of the first back end|; ``second_...``: each
    trial's second call, the first warm one, after a cold first call; ``warm_p99_later_us``:
    the warm p99 without those; ``tail_iterations``: the median solver iterations of the warm
    calls above the warm p99), and ``states``, ``active_share`` (the calls on which the
    first back end was called)."""
    trials, model = study_states(task, *((1, 1) if quick else (2, 2)))
    goal = np.asarray(task.x_goal, dtype=float)
    mpcs = [MPC(model, task.Q, task.R, 30, task.u_min, task.u_max, x_min=LANDER_BOX[0],
                x_max=LANDER_BOX[1], solver=name) for name in solvers_]
    warm = [[np.full(len(X), np.inf) for X in trials] for _ in mpcs]
    cold = [[np.full(len(X[::5]), np.inf) for X in trials] for _ in mpcs]
    its = [[np.zeros(len(X), dtype=int) for X in trials] for _ in mpcs]
    active, du = [], np.zeros(len(mpcs))
    clock = time.perf_counter
    for r in range(rounds):
        for j, X in enumerate(trials):
            for mpc in mpcs:
                mpc.reset()
            for i, x in enumerate(X):
                first = None
                for k, mpc in enumerate(mpcs):
                    t0 = clock()
                    u = mpc.control(x, goal)
                    warm[k][j][i] = min(warm[k][j][i], clock() - t0)
                    first = u if first is None else first
                    du[k] = max(du[k], float(np.abs(u - first).max()))
                    if r == 0:
                        its[k][j][i] = mpc.iterations
                if r == 0:
                    active.append(mpcs[0].iterations > 0)
            for i, x in enumerate(X[::5]):
                for k, mpc in enumerate(mpcs):
                    mpc.reset()
                    t0 = clock()
                    mpc.control(x, goal)
                    cold[k][j][i] = min(cold[k][j][i], clock() - t0)
    out = {"states": int(sum(len(X) for X in trials)), "active_share": float(np.mean(active))}
    for k, (name, mpc) in enumerate(zip(solvers_, mpcs)):
        row = {"form": mpc.form, "max_du": float(du[k])}
        for kind, times in (("warm", [w[1:] for w in warm[k]]), ("cold", cold[k])):
            us = np.concatenate(times) * 1e6
            row.update({f"{kind}_median_us": float(np.median(us)),
                        f"{kind}_p95_us": float(np.percentile(us, 95)),
                        f"{kind}_p99_us": float(np.percentile(us, 99))})
        row.update(_warm_tail(warm[k], its[k]))
        out[name] = row
    return out


def _warm_tail(times, iterations):
    """Where the warm p99 of :func:`bounded_along` comes from, given each trial's
    ``times`` (s) and solver ``iterations`` per call: each trial's second call (the first
    warm one, after the cold first) apart from the others, and the iterations of the calls
    above the p99."""
    warm_us = np.concatenate([t[1:] for t in times]) * 1e6
    warm_its = np.concatenate([i[1:] for i in iterations])
    second = np.array([t[1] for t in times if len(t) > 1]) * 1e6
    later = np.concatenate([t[2:] for t in times]) * 1e6
    above = warm_us > np.percentile(warm_us, 99)
    return {"second_median_us": float(np.median(second)) if len(second) else float("nan"),
            "second_max_us": float(second.max()) if len(second) else float("nan"),
            "warm_p99_later_us": float(np.percentile(later, 99)) if len(later) else float("nan"),
            "tail_iterations": float(np.median(warm_its[above])) if above.any() else 0.0}


def run_state_bounds(args):
    """``bench mpc --state-bounds``: the state-bounded MPC alone, on daqp and rowqp in the
    same run, along the study's trials (:func:`bounded_along`) and from random states in the
    box (:func:`bounded_case`, each back end in each form)."""
    quick = getattr(args, "quick", False)
    if args.task.name != "lunar_lander":
        raise ArgumentError(f"bench mpc --state-bounds flies the lander's study, not "
                            f"{args.task.name!r}")
    along = bounded_along(args.task, rounds=1 if quick else 3, quick=quick)
    print(f"state bounds along the seed-0 study's trials ({along['states']} states, the back "
          f"end called at {100 * along['active_share']:.0f} %), us per control(); goals: "
          "warm median <= 100, p99 <= 300, cold <= 400:")
    print(f"  {'back end':10s} {'form':9s} {'warm median':>12s} {'p95':>6s} {'p99':>6s}   "
          f"{'cold median':>12s} {'p95':>6s} {'p99':>6s}   {'max |du0|':>9s}")
    base = along[BOUNDED_SOLVERS[0]]
    for name in BOUNDED_SOLVERS:
        t = along[name]
        print(f"  {name:10s} {t['form']:9s} {t['warm_median_us']:12.0f} {t['warm_p95_us']:6.0f} "
              f"{t['warm_p99_us']:6.0f}   {t['cold_median_us']:12.0f} {t['cold_p95_us']:6.0f} "
              f"{t['cold_p99_us']:6.0f}   {t['max_du']:9.1e}")
    print("  where the warm p99 comes from: each trial's second call (its first warm one, after "
          "a cold first), and the rest:")
    for name in BOUNDED_SOLVERS:
        t = along[name]
        print(f"  {name:10s} second calls median {t['second_median_us']:.0f}, max "
              f"{t['second_max_us']:.0f}; warm p99 without them {t['warm_p99_later_us']:.0f}; "
              f"the calls above the p99 take {t['tail_iterations']:.0f} iterations (median)")
    for name in BOUNDED_SOLVERS[1:]:
        t = along[name]
        print(f"  {name} / {BOUNDED_SOLVERS[0]}: warm median "
              f"{t['warm_median_us'] / base['warm_median_us']:.2f}, p99 "
              f"{t['warm_p99_us'] / base['warm_p99_us']:.2f}; cold median "
              f"{t['cold_median_us'] / base['cold_median_us']:.2f}, p99 "
              f"{t['cold_p99_us'] / base['cold_p99_us']:.2f}")
    bounded = bounded_case(args.task, list(BOUNDED_SOLVERS), quick)
    _print_bounded(bounded)
    return {"along": along, "bounded": bounded}


def bounded_case(task, names, quick=False):
    """:func:`.solver_compare.bounded_times` on ``task``'s model learned from its pilot
    (:func:`~mpc_koopman.rollout.demonstrations.pilot_model`, seed 0), towards its goal: the lander
    in :data:`.solver_compare.LANDER_BOX` with the comparison's weights, another scenario in
    its ``solver_compare`` box about the goal. The qpsolvers back ends, which hand the whole
    problem over at every call, on a sixth of the states."""
    spec = task.extra.get("solver_compare", LANDER)
    goal = np.asarray(task.x_goal, dtype=float)
    if task.name == "lunar_lander":
        box = LANDER_BOX
    else:
        box = (goal + as_vector(spec["lower"], "lower", len(goal)),
               goal + as_vector(spec["upper"], "upper", len(goal)))
    model = pilot_model(task, seed=0)
    n_states, steps, rounds = (3, 2, 1) if quick else (60, 5, 3)
    direct = [n for n in names if not n.startswith("qpsolvers:")]
    wrapped = [n for n in names if n.startswith("qpsolvers:")]
    res = bounded_times(model, box, goal, spec["Q"], spec["R"], direct, n_states, steps,
                        rounds=rounds)
    if wrapped:
        few = bounded_times(model, box, goal, spec["Q"], spec["R"], wrapped,
                            max(1, n_states // 6), steps, rounds=rounds)
        res["rows"] += [r | {"states": few["states"]} for r in few["rows"]]
    res["box"] = [list(map(float, b)) for b in box]
    return res


def _print_bounded(res):
    print(f"state bounds: {res['states']} random states in the soft box, {res['calls']} calls "
          f"({res['calls'] // res['states']} per state); a bound active at the first call "
          f"from {res['active_states']} states, in {res['active_calls']} calls")
    print(f"  {'back end':20s} {'form':9s}   cold median / p95 us   warm median / p95 us"
          "   max |du0|")
    for r in sorted(res["rows"], key=lambda r: r["warm_median_us"]):
        mark = "*" if r["auto"] else " "
        few = f"  ({r['states']} states)" if "states" in r else ""
        print(f"  {r['solver']:20s} {r['form']:9s}{mark} {r['cold_median_us']:9.0f} / "
              f"{r['cold_p95_us']:7.0f}      {r['warm_median_us']:9.0f} / "
              f"{r['warm_p95_us']:7.0f}     {r['max_du']:.1e}{few}")
    print("  (* the form that form='auto' picks)")


def run(args):
    if getattr(args, "state_bounds", False):
        return run_state_bounds(args)
    quick = getattr(args, "quick", False)
    names = solvers.available()
    if quick:
        names = [n for n in names if not n.startswith("qpsolvers:")]
    res = baseline_times(names, n_states=40 if quick else 150, rounds=1 if quick else 3)
    step, bare = step_overhead(calls=5000 if quick else 20000)
    res.update(step_us=step * 1e6, bare_us=bare * 1e6, step_ratio=step / bare,
               floor_ratio=res["fastest_us"] / (bare * 1e6))
    for name, t in sorted(res["per_solver_us"].items(), key=lambda kv: kv[1]):
        print(f"  {name:20s} {t:9.1f} us")
    print(f"  {'qpsolvers+daqp':20s} {res['qpsolvers_daqp_us']:9.1f} us  (baseline)")
    print(f"  {'cvxpy-dpp (osqp)':20s} {res['cvxpy_dpp_us']:9.1f} us  (baseline)")
    print(f"  {'bare numpy floor':20s} {res['bare_us']:9.1f} us  (gain, clip, sign test)")
    print(f"fastest {res['fastest']}: {res['ratio_vs_qpsolvers']:.2f}x qpsolvers+DAQP "
          f"(want <= 1), {res['speedup_vs_dpp']:.0f}x faster than CVXPY-DPP (want >= 20), "
          f"{res['floor_ratio']:.1f}x the bare numpy floor (want <= 3)")
    layers, iterations = layer_times(n_states=40 if quick else 150, rounds=1 if quick else 5)
    res.update(layers_us=layers, daqp_iterations=iterations)
    print(f"the daqp step layer by layer (median us, x the floor; DAQP's median iterations "
          f"{iterations:.0f}): " + ", ".join(f"{name} {t:.1f} ({t / res['bare_us']:.1f}x)"
                                             for name, t in layers.items()))
    from mpc_koopman.benchmarks.lifted import lifted_times

    times, spread = lifted_times(sizes=(10, 200), calls=30 if quick else 200)
    res.update(lifted_us={str(n): t * 1e6 for n, t in times.items()}, lifted_spread=spread)
    print("lifted MPC (Van der Pol, N = 30, daqp), median per control(): "
          + ", ".join(f"{n} RBFs {t * 1e6:.0f} us" for n, t in times.items())
          + f": {spread:.2f}x from the fewest to the most (want <= 1.5)")
    print(f"SharedController.step {res['step_us']:.1f} us, the same arithmetic bare in numpy "
          f"{res['bare_us']:.1f} us: {res['step_ratio']:.2f}x (want <= 2)")
    along = study_times(args.task, rounds=1 if quick else 3, quick=quick)
    res["study_states"] = along
    print(f"along the seed-0 study's trials (lander, General model, N = 30, condensed, "
          f"{along['states']} states, a bound active at {100 * along['active_share']:.0f} % "
          f"of them; the floor timed call by call beside them, median "
          f"{along['floor_median_us']:.1f} us):")
    print(f"  {'back end':10s} {'median us':>10s} {'x floor':>8s} {'p99 us':>8s} "
          f"{'x floor':>8s} {'iterations':>11s}   (want <= 2x / <= 5x; p99 but each "
          "trial's first call, x floor)")
    for name in ("daqp", "boxqp"):
        t = along[name]
        print(f"  {name:10s} {t['median_us']:10.1f} {t['median_ratio']:8.1f} "
              f"{t['p99_us']:8.1f} {t['p99_ratio']:8.1f} {t['iterations']:11.0f}   "
              f"({t['p99_later_ratio']:.1f})")
    rows = [n for n in names if solvers.get(n).takes_rows]  # (boxqp: the input box alone)
    bounded = bounded_case(args.task, rows, quick)
    _print_bounded(bounded)
    best = min(bounded["rows"], key=lambda r: r["warm_median_us"])
    bounded.update(fastest=f"{best['solver']} ({best['form']})",
                   fastest_warm_us=best["warm_median_us"])
    print(f"state bounds: fastest {bounded['fastest']}: warm median "
          f"{best['warm_median_us']:.0f} us (want <= 150), p95 {best['warm_p95_us']:.0f} us; "
          f"cold median {best['cold_median_us']:.0f} us")
    res["bounded"] = bounded
    res["pass"] = (res["ratio_vs_qpsolvers"] <= 1.0 and res["speedup_vs_dpp"] >= 20
                   and res["floor_ratio"] <= 3.0 and res["step_ratio"] <= 2.0
                   and spread <= 1.5 and best["warm_median_us"] <= 150)
    return res
