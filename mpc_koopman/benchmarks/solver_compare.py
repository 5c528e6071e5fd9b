"""Every available QP back end in closed loop on the same MPC problems, and the baselines.

Problems (all inputs in [-1, 1]):

``lander``
    The lander's linear model learned by EDMD from the heuristic pilot's demonstrations
    (``mpc-koopman solvers compare`` passes it in; a fixed lander-like model with gravity in
    ``c`` otherwise), regulated to the goal from an offset start, input box only: the
    condensed form. Another scenario's model takes its place under the scenario's name, with
    the start, state box and weights its Task declares (``extra["solver_compare"]``, the
    fields of :data:`LANDER`).
``lander-bounds``
    The same with soft state bounds: the condensed form with state rows on a back end that
    holds its matrices dense, the sparse form on the others (``form="auto"``).
``random``
    Random stabilisable 6-state, 2-input systems, input box only.

:func:`bounded_times` is the state-bounded case of ``mpc-koopman bench mpc``: the learned
model from random states in a soft state box, every back end in every form, cold and warm.

For each problem and horizon the reference (the cvxpy formulation on ``cvxpy-clarabel`` at
a tolerance of 1e-10, so that its own error at Clarabel's default tolerance (docs/mpc.md)
does not mask the others') drives the closed loop; every back end is then called on the
same sequence of states, so its first input can be compared with the reference's and its
warm start sees a realistic sequence. :func:`compare` runs it all for ``mpc-koopman
solvers compare`` and writes ``solvers.md`` (:func:`markdown_table`), ``solvers.json`` and
``solvers.png`` (:func:`plot_times`). The measured tables: docs/mpc.md.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from mpc_koopman.control.lqr import check_stabilizable, lqr
from mpc_koopman.control.mpc import MPC
from mpc_koopman.control.mpc.condensed import prediction_matrices
from mpc_koopman.core.errors import ArgumentError, NumericalError
from mpc_koopman.core.io import save_figure, write_text_atomic
from mpc_koopman.core.validation import as_array, as_vector
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.rollout.demonstrations import pilot_model

__all__ = ["lander_like", "problems", "run_comparison", "baseline_times", "bounded_times",
           "best_median_us", "LANDER_BOX", "compare", "markdown_table", "fastest",
           "plot_times"]

REFERENCE = "cvxpy-clarabel"
REFERENCE_OPTIONS = {"tol": 1e-10}
#: The reference's settings in the state-bounded case (tighter than :data:`REFERENCE_OPTIONS`:
#: at 1e-10 its first inputs there are too far from the exact ones; docs/mpc.md).
BOUNDED_REFERENCE_OPTIONS = {"tol": 1e-12}
Q = np.diag([10.0, 10, 5, 1, 1, 1])
R = 0.1 * np.eye(2)
#: The scenario problem of the lander: its name, the start and the soft state box as offsets
#: from the goal (nx,), and the weights Q (nx, nx) and R (nu, nu).
LANDER: dict[str, Any] = {
    "name": "lander",
    "start": [1.5, 2.0, 0.3, 0.0, 0.0, 0.0],
    "lower": [-2, -0.5, -0.4, -1, -1, -1.0],
    "upper": [2, 2.5, 0.4, 1, 1, 1.0],
    "Q": Q,
    "R": R,
}


#: The lander's soft state box of the state-bounded case (absolute, lower and upper, (6,)):
#: inside the screen with a margin, from 1.5 m below the goal to the top, |theta| <= 0.4 rad,
#: |vx| <= 3 m/s, |vy| <= 2 m/s, |omega| <= 1.5 rad/s.
LANDER_BOX = ((0.5, 4.5, -0.4, -3.0, -2.0, -1.5), (19.5, 13.3, 0.4, 3.0, 2.0, 1.5))

#: One problem of :func:`problems`: name, model, MPC keyword arguments, initial state (nx,),
#: reference (nx,), Q (nx, nx), R (nu, nu).
_Problem = tuple[str, LinearModel, dict[str, Any], np.ndarray, np.ndarray, np.ndarray, np.ndarray]
_Item = TypeVar("_Item")


def lander_like(dt: float = 0.02, c: ArrayLike | None = None) -> LinearModel:
    """A fixed linear lander-like model: x = [x, y, theta, vx, vy, omega], u = [main, rot].

    ``c`` (6,) defaults to gravity: -0.2 m/s per step on vy at dt = 0.02 s (hovering needs
    u_main = 0.2 / 0.35).
    """
    A = np.eye(6)
    A[0, 3] = A[1, 4] = A[2, 5] = dt
    A[3, 2] = -0.06
    B = np.zeros((6, 2))
    B[4, 0], B[5, 1], B[3, 1] = 0.35, 0.3, 0.05
    if c is None:
        c = np.zeros(6)
        c[4] = -10.0 * dt
    return LinearModel(A=A, B=B, c=c, dt=dt)


def _random_model(rng: np.random.Generator) -> LinearModel:
    while True:
        A = np.eye(6) + 0.05 * rng.standard_normal((6, 6))
        B = 0.2 * rng.standard_normal((6, 2))
        try:
            check_stabilizable(A, B)
            return LinearModel(A=A, B=B, dt=0.05)
        except ValueError:
            continue


def problems(rng: np.random.Generator, n_random: int = 2, lander: LinearModel | None = None,
             x_goal: ArrayLike | None = None, scenario: Mapping[str, Any] | None = None
             ) -> list[_Problem]:
    """List of (name, model, MPC keyword arguments, initial state, reference, Q, R).

    ``lander`` (a LinearModel learned from the scenario, with its goal ``x_goal``) replaces
    the fixed lander-like model when given; the start and the state box are offsets from
    the goal either way. ``scenario`` (a dict with the fields of :data:`LANDER`, default
    that) names the scenario's problems and gives their start, box and weights.

    Raises
    ------
    ArgumentError
        ``lander`` without ``x_goal``.
    DimensionError
        A start, box or weight of another size than the model's.
    """
    if lander is None:
        lander, x_goal = lander_like(), np.zeros(6)
    elif x_goal is None:
        raise ArgumentError("a lander model needs its goal x_goal")
    spec = LANDER if scenario is None else scenario
    nx, nu = lander.A.shape[0], lander.B.shape[1]
    x_goal = as_vector(x_goal, "x_goal", nx)
    x0 = x_goal + as_vector(spec["start"], "start", nx)
    bounds = dict(x_min=x_goal + as_vector(spec["lower"], "lower", nx),
                  x_max=x_goal + as_vector(spec["upper"], "upper", nx))
    Qs, Rs = as_array(spec["Q"], "Q", shape=(nx, nx)), as_array(spec["R"], "R", shape=(nu, nu))
    name = spec["name"]
    out: list[_Problem] = [(name, lander, {}, x0, x_goal, Qs, Rs),
           (f"{name}-bounds", lander, bounds, x0, x_goal, Qs, Rs)]
    for k in range(n_random):
        out.append((f"random{k}", _random_model(rng), {}, rng.standard_normal(6), np.zeros(6),
                    Q, R))
    return out


def _trajectory(model, kwargs, x0, x_ref, horizon, steps, Q, R):
    ref = MPC(model, Q, R, horizon, -1.0, 1.0, solver=REFERENCE,
              solver_options=REFERENCE_OPTIONS, **kwargs)
    xs, us, x = [], [], x0
    for _ in range(steps):
        u = ref.control(x, x_ref)
        xs.append(x)
        us.append(u)
        x = model.step(x, u)
    return np.array(xs), np.array(us)


def run_comparison(names: Sequence[str], horizons: Sequence[int], steps: int,
                   rng: np.random.Generator, progress: Any = None,
                   lander: LinearModel | None = None, x_goal: ArrayLike | None = None,
                   scenario: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """Time every back end of ``names`` on every problem and horizon (:func:`problems`, with
    ``lander``, ``x_goal`` and ``scenario``).

    Returns
    -------
    list of dict
        One row per (problem, horizon, back end): ``median_us``, ``p95_us``,
        ``median_iter``, ``max_du`` (largest |u0 - u0_ref|), ``failures`` (fallback calls).
    """
    rows = []
    for pname, model, kwargs, x0, x_ref, Q, R in problems(rng, lander=lander, x_goal=x_goal,
                                                           scenario=scenario):
        for N in horizons:
            xs, us = _trajectory(model, kwargs, x0, x_ref, N, steps, Q, R)
            for name in names:
                mpc = MPC(model, Q, R, N, -1.0, 1.0, solver=name, **kwargs)
                times, iters, dev = [], [], 0.0
                for x, u_ref in zip(xs, us, strict=True):
                    u = mpc.control(x, x_ref)
                    times.append(mpc.solve_time)
                    iters.append(mpc.iterations)
                    dev = max(dev, float(np.abs(u - u_ref).max()))
                t = np.array(times) * 1e6
                rows.append(dict(problem=pname, horizon=N, solver=name, form=mpc.form,
                                 median_us=float(np.median(t)), p95_us=float(np.percentile(t, 95)),
                                 median_iter=float(np.median(iters)), max_du=dev,
                                 failures=int(sum(mpc.fallback_counts.values()))))
                if progress is not None:
                    progress.update(1)
    return rows


def best_median_us(call: Callable[[_Item], object], items: Sequence[_Item], rounds: int
                   ) -> float:
    """Microseconds per ``call(item)``: the median over ``items`` (the first 20 left out, a
    warm-up), the best of ``rounds`` passes; more than 20 items, or there is no median."""
    if len(items) <= 20:
        raise ArgumentError(f"best_median_us needs more than 20 items (the first 20 warm "
                            f"up), got {len(items)}")
    best = np.inf
    for _ in range(rounds):
        times = []
        for item in items:
            t0 = time.perf_counter()
            call(item)
            times.append(time.perf_counter() - t0)
        best = min(best, float(np.median(times[20:])))
    return best * 1e6


def baseline_times(names: Sequence[str], n_states: int = 150, horizon: int = 30, seed: int = 5,
                   rounds: int = 3) -> dict[str, Any]:
    """The issue's speed ratios, measured in this process on the 6-state, 2-input model.

    Medians over the same states (near [1.5, 2, 0.3, 0, 0, 0], inputs saturating), the best
    of ``rounds`` passes (a busy machine slows some passes, never speeds one up), of: a plain
    ``qpsolvers.solve_qp(H, F x, lb, ub, solver="daqp")`` on a precomputed condensed QP, a
    CVXPY-DPP re-solve (OSQP), and ``MPC.control`` for every back end in ``names``.

    Returns
    -------
    dict
        ``qpsolvers_daqp_us``, ``cvxpy_dpp_us``, ``per_solver_us`` (name -> us), ``fastest``,
        ``ratio_vs_qpsolvers`` (fastest / qpsolvers+DAQP, want <= 1) and
        ``speedup_vs_dpp`` (CVXPY-DPP / fastest, want >= 20).
    """
    import cvxpy as cp
    import qpsolvers

    rng = np.random.default_rng(seed)
    model = LinearModel(A=lander_like().A, B=lander_like().B, dt=0.02)
    A, B, N, nx, nu = model.A, model.B, horizon, 6, 2
    P = lqr(A, B, Q, R)[1]
    xs = [np.array([1.5, 2.0, 0.3, 0, 0, 0]) + 0.2 * rng.standard_normal(nx)
          for _ in range(n_states)]

    def median(f):
        return best_median_us(f, xs, rounds)

    Sx, Su, _ = prediction_matrices(A, B, N)
    Qb = scipy.linalg.block_diag(*([Q] * (N - 1) + [P]))
    H = Su.T @ Qb @ Su + np.kron(np.eye(N), R)
    F = Su.T @ Qb @ Sx
    lb, ub = -np.ones(N * nu), np.ones(N * nu)
    t_qps = median(lambda x: qpsolvers.solve_qp(H, F @ x, lb=lb, ub=ub, solver="daqp"))

    X, U, x0 = cp.Variable((nx, N + 1)), cp.Variable((nu, N)), cp.Parameter(nx)
    cost = sum(cp.quad_form(X[:, t], Q) + cp.quad_form(U[:, t], R) for t in range(N))
    cons = [X[:, 0] == x0, X[:, 1:] == A @ X[:, :N] + B @ U, cp.abs(U) <= 1]
    prob = cp.Problem(cp.Minimize(cost + cp.quad_form(X[:, N], P)), cons)

    def dpp(x):
        x0.value = x
        prob.solve(solver=cp.OSQP, warm_start=True)

    t_dpp = median(dpp)
    per: dict[str, float] = {}
    for name in names:
        mpc = MPC(model, Q, R, N, -1.0, 1.0, solver=name)
        per[name] = median(lambda x, m=mpc: m.control(x, np.zeros(nx)))
    fastest = min(per, key=per.__getitem__)
    return dict(qpsolvers_daqp_us=t_qps, cvxpy_dpp_us=t_dpp, per_solver_us=per,
                fastest=fastest, fastest_us=per[fastest],
                ratio_vs_qpsolvers=per[fastest] / t_qps, speedup_vs_dpp=t_dpp / per[fastest])


def bounded_times(model: LinearModel, box: tuple[ArrayLike, ArrayLike], x_ref: ArrayLike,
                  Q: ArrayLike, R: ArrayLike, names: Sequence[str], n_states: int = 60,
                  steps: int = 5, horizon: int = 30, seed: int = 0, progress: Any = None,
                  rounds: int = 3) -> dict[str, Any]:
    """The state-bounded case: ``n_states`` states drawn uniformly in the soft state ``box``
    ((lower, upper), each (nx,)), from each a closed loop of ``steps`` calls towards
    ``x_ref`` on ``model`` (inputs in [-1, 1], weights Q, R), driven by the reference (the
    cvxpy form on Clarabel at 1e-12); every back end of ``names`` in each of its forms is
    called on the same states, the first call from each state cold (the controller reset,
    not timed), the later ones warm; each row the best of up to ``rounds`` passes.

    Returns
    -------
    dict
        ``states``, ``calls``; ``active_states`` (states whose reference plan at the first
        call has a bounded state at a bound or beyond it), ``active_calls``; ``rows``, one
        per (back end, form): ``solver``, ``form``, ``auto`` (the form ``"auto"`` picks),
        ``cold_median_us``, ``cold_p95_us``, ``warm_median_us``, ``warm_p95_us`` (per
        ``control()``), ``max_du`` (largest |u0 - u0_ref|), ``failures`` (fallback calls).

    Raises
    ------
    NumericalError
        The reference falls back at a state (it has no plan to tell the active bounds).
    """
    lower, upper = (np.asarray(b, dtype=float) for b in box)
    starts = np.random.default_rng(seed).uniform(lower, upper, (n_states, len(lower)))
    kw: dict[str, Any] = dict(x_min=lower, x_max=upper)
    ref = MPC(model, Q, R, horizon, -1.0, 1.0, solver=REFERENCE,
              solver_options=BOUNDED_REFERENCE_OPTIONS, **kw)
    loops, active = [], []
    for x in starts:
        ref.reset()
        loop = []
        for _ in range(steps):
            u = ref.control(x, x_ref)
            plan = ref.x_plan
            if plan is None:
                raise NumericalError(f"the reference {REFERENCE} fell back ({ref.status}) at "
                                     f"x = {x}: the state-bounded case needs its plans")
            X = plan[1:]
            at = np.isclose(X, lower, atol=1e-6) | np.isclose(X, upper, atol=1e-6)
            active.append(bool(at.any() or ref.max_slack > 1e-9))
            loop.append((x, u))
            x = model.step(x, u)
        loops.append(loop)
    rows = []
    for name in names:
        auto = MPC(model, Q, R, 2, -1.0, 1.0, solver=name, **kw).form
        for form in _forms(name):
            rows.append(_bounded_row(model, Q, R, horizon, kw, name, form, loops, x_ref, rounds)
                        | {"auto": form == auto})
            if progress is not None:
                progress.update(1)
    return dict(states=n_states, calls=n_states * steps,
                active_states=int(sum(active[::steps])), active_calls=int(sum(active)),
                rows=rows)


def _forms(name):
    """The forms a back end runs: the condensed and the sparse QP, and the cvxpy form."""
    return ("condensed", "sparse") + (("cvxpy",) if name.startswith("cvxpy-") else ())


def _bounded_row(model, Q, R, horizon, kw, name, form, loops, x_ref, rounds=3, budget=1.0):
    """One row of :func:`bounded_times`: back end ``name`` in ``form`` on the ``loops``,
    passed over ``rounds`` times while the passes so far took less than ``budget`` seconds;
    each time statistic the best of the passes (the calls, and so the answers and the
    failures, are the same in each: a busy machine slows a pass, never speeds one up)."""
    mpc = MPC(model, Q, R, horizon, -1.0, 1.0, solver=name, form=form, **kw)
    row, spent = dict(solver=name, form=form), 0.0
    for _ in range(rounds):
        t0 = time.perf_counter()
        cold, warm, dev, failures = [], [], 0.0, 0
        for loop in loops:
            mpc.reset()
            for k, (x, u_ref) in enumerate(loop):
                u = mpc.control(x, x_ref)
                (warm if k else cold).append(mpc.solve_time * 1e6)
                dev = max(dev, float(np.abs(u - u_ref).max()))
            failures += sum(mpc.fallback_counts.values())
        row.update(max_du=dev, failures=failures)
        for key, t in (("cold", cold), ("warm", warm)):
            for stat, value in (("median", np.median(t) if t else np.nan),
                                ("p95", np.percentile(t, 95) if t else np.nan)):
                field = f"{key}_{stat}_us"
                row[field] = float(min(row[field], value) if field in row else value)
        spent += time.perf_counter() - t0
        if spent > budget:
            break
    return row


def compare(task: Any, names: list[str], horizons: list[int], steps: int, out: str | Path, *,
            seed: int = 0, quick: bool = False, progress: Any = None) -> str:
    """Compare the back ends ``names`` in closed loop and write the results under ``out``.

    The scenario's problem is ``task``'s model learned from its heuristic pilot's
    demonstrations (:func:`~mpc_koopman.rollout.demonstrations.pilot_model`), regulated to
    its goal, beside the random problems (:func:`problems`).

    Parameters
    ----------
    task : Task
    names : list of str
        Back ends (:func:`solvers.available` names).
    horizons : list of int
        Horizons, steps (>= 1).
    steps : int
        Closed-loop steps per problem (>= 1).
    out : path
        Folder of ``solvers.md``, ``solvers.json`` (rows, speed ratios) and ``solvers.png``;
        made if missing.
    seed : int
        Seed of the demonstrations and the random problems.
    quick : bool
        Horizons up to 30 and at most 40 steps, a short baseline.
    progress : tqdm-like, optional
        ``update(1)`` per (problem, horizon, back end) run; its ``total`` is set here.

    Returns
    -------
    str
        The Markdown table written to ``solvers.md``.
    """
    if quick:
        horizons, steps = [h for h in horizons if h <= 30] or horizons[:1], min(steps, 40)
    lander = pilot_model(task, seed=seed)  # the scenario's model, learned from data
    if progress is not None:
        progress.total = len(problems(np.random.default_rng(seed))) * len(horizons) * len(names)
    rows = run_comparison(names, horizons, steps, np.random.default_rng(seed), progress,
                          lander=lander, x_goal=task.x_goal,
                          scenario=task.extra.get("solver_compare"))
    ratios = baseline_times(names, n_states=60 if quick else 150, rounds=1 if quick else 3)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "solvers.json", json.dumps(
        dict(horizons=horizons, steps=steps, rows=rows, speed=ratios), indent=2))
    table = markdown_table(rows, ratios)
    write_text_atomic(out / "solvers.md", table)
    plot_times(rows, out / "solvers.png")
    return table


def markdown_table(rows: list[dict[str, Any]], ratios: dict[str, Any]) -> str:
    """``solvers.md``: every row of :func:`run_comparison`, the speed ratios of
    :func:`baseline_times` and the fastest back end per problem and horizon."""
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
    fastest_md = "\n## Fastest per problem (median)\n\n| problem | " + " | ".join(
        f"N = {n}" for n in sorted({r["horizon"] for r in rows})) + " |\n"
    horizons = sorted({r["horizon"] for r in rows})
    fastest_md += "|---|" + "---|" * len(horizons) + "\n"
    for prob in sorted({r["problem"] for r in rows}):
        best = dict(fastest([r for r in rows if r["problem"] == prob]))
        fastest_md += f"| {prob} | " + " | ".join(best.get(n, "-") for n in horizons) + " |\n"
    return "# QP back ends in closed loop\n\n" + head + body + speed + fastest_md


def fastest(rows: list[dict[str, Any]]) -> list[tuple[int, str]]:
    """``[(horizon, back end)]``: the fastest median per horizon of one problem's rows."""
    best: dict[int, dict[str, Any]] = {}
    for r in rows:
        if r["horizon"] not in best or r["median_us"] < best[r["horizon"]]["median_us"]:
            best[r["horizon"]] = r
    return [(n, best[n]["solver"]) for n in sorted(best)]


def plot_times(rows: list[dict[str, Any]], path: str | Path) -> None:
    """``solvers.png``: median time per step (whisker to p95) against the horizon, one panel
    per problem, one line per back end."""
    import matplotlib  # (a heavy optional dependency, only for the figure)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names_of_problems = sorted({r["problem"] for r in rows})
    names = list(dict.fromkeys(r["solver"] for r in rows))
    # every back end its own colour (tab20 holds 20) and, by family, its own marker and line:
    # qpsolvers' back ends dashed, cvxpy's dotted, the reference (cvxpy-clarabel) in black
    colours = plt.get_cmap("tab20").colors  # type: ignore[attr-defined]  # a ListedColormap
    style = {}
    for i, name in enumerate(names):
        line = ":" if name.startswith("cvxpy") else "--" if name.startswith("qpsolvers:") else "-"
        style[name] = dict(color="black" if name == REFERENCE else colours[i % 20],
                           marker="osD^v<>ph*XP"[i % 12], linestyle=line)
    fig, axes = plt.subplots(1, len(names_of_problems), figsize=(4.6 * len(names_of_problems),
                                                                 4.2), sharey=True, squeeze=False)
    for ax, prob in zip(axes[0], names_of_problems, strict=True):
        sub = [r for r in rows if r["problem"] == prob]
        for name in names:
            pts = sorted((r["horizon"], r["median_us"], r["p95_us"]) for r in sub
                         if r["solver"] == name)
            if not pts:
                continue
            N, med, p95 = (np.array(v) for v in zip(*pts, strict=True))
            label = name + (" (reference)" if name == REFERENCE else "")
            ax.errorbar(N, med, yerr=[np.zeros_like(med), p95 - med], capsize=2, lw=1.2,
                        ms=4, label=label, **style[name])
        ax.set(title=prob, xlabel="horizon N", yscale="log")
        ax.text(0.02, 0.02, "fastest: " + ", ".join(f"N={n}: {s}" for n, s in fastest(sub)),
                transform=ax.transAxes, fontsize=6, va="bottom")
    axes[0][0].set_ylabel("time per step (us): median, whisker to p95")
    axes[0][-1].legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
