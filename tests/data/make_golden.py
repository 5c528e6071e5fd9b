"""Regenerate the golden results that ``tests/study/test_golden.py`` compares against.

Usage, from the repository root::

    python tests/data/make_golden.py            # all three
    python tests/data/make_golden.py study mpc  # some of them

Run it only when a change of behaviour is intended, and say so in the commit: the point of
these files is that a refactor which changes what the code computes shows in the tests. The
script imports the packages of the tree it sits in (its repository root goes first on
``sys.path``), so ``python <other checkout>/tests/data/make_golden.py`` records that checkout.

Files written next to this script:

``golden_study.json``, ``golden_study_trials.csv``
    A small synthetic study on the lunar lander (the configuration is in the JSON) and its
    ``trials.csv``, compared cell for cell (real numbers to 1e-12 relative).
``golden_edmd.npz``
    Fixed episodes of a damped, driven pendulum (``episode<k>_X`` (T+1, 2), ``episode<k>_U``
    (T, 1)), and for each basis spec in ``specs`` the EDMD fit's linearisation at the data
    mean, ``<i>_A``, ``<i>_B``, ``<i>_c``; compared to 1e-10 relative and absolute.
``golden_mpc.json``
    Two fixed MPC problems on a planar double integrator under gravity (``"box"``: the input
    box only, the condensed form; ``"state-bounds"``: soft state bounds, the sparse form), with
    the reference plan of each, solved here by cvxpy + Clarabel at tight tolerances from the
    problem written out independently of ``mpc_koopman`` (terminal weight from SciPy's DARE;
    hard state bounds, which the exact soft penalty reproduces), and for every installed back
    end the first input, the planned inputs ``u_plan`` (N, nu), the status, the form and
    ``error``, the largest deviation of its plan from the reference. Floats are written with
    ``repr``, which reads back exactly.
"""

import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

# ---- the study -------------------------------------------------------------------------------

STUDY = {
    "config": {"participants": 2, "trials": 2, "observed": 2, "general": 1, "max_training": 3,
               "seed": 3, "controller": "lqr"},
    "scenario": "lunar_lander",
}


def study_csv(out, spec=STUDY):
    """Run the study of ``spec`` in the folder ``out``; return its ``trials.csv`` bytes."""
    from importlib import import_module

    from mpc_koopman.study import StudyConfig, run

    task = import_module(f"scenarios.{spec['scenario']}").make_task()
    run(StudyConfig(**spec["config"]), task, out, progress=False)
    return (Path(out) / "trials.csv").read_bytes()


def make_study():
    with tempfile.TemporaryDirectory() as tmp:
        data = study_csv(tmp)
    (HERE / "golden_study.json").write_text(json.dumps(STUDY, indent=2) + "\n")
    (HERE / "golden_study_trials.csv").write_bytes(data)


# ---- EDMD ------------------------------------------------------------------------------------

EDMD_SPECS = ("linear", "poly:degree=2", "poly:degree=3",
              "rbf:kind=gauss,n_centers=15,seed=1,width=1.5", "rbf:kind=thinplate,n_centers=10")


def pendulum_episodes(n_episodes=4, T=50, dt=0.05, seed=2024):
    """Episodes (X (T+1, 2), U (T, 1)) of theta'' = -sin(theta) - 0.2 theta' + u (Euler)."""
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(n_episodes):
        X, U = np.zeros((T + 1, 2)), rng.uniform(-1.0, 1.0, (T, 1))
        X[0] = rng.uniform([-1.5, -1.0], [1.5, 1.0])
        for t in range(T):
            th, om = X[t]
            X[t + 1] = th + dt * om, om + dt * (-np.sin(th) - 0.2 * om + U[t, 0])
        episodes.append((X, U))
    return episodes


def edmd_models(episodes, specs):
    """{spec: (A, B, c)} of EDMD(spec) fitted on ``episodes``, linearised at the data mean."""
    from mpc_koopman import EDMD

    out = {}
    for spec in specs:
        m = EDMD(spec, dt=0.05).fit(episodes).linearize()
        out[spec] = (m.A, m.B, m.c)
    return out


def read_edmd(path=HERE / "golden_edmd.npz"):
    """(episodes, {spec: (A, B, c)}) from the golden file."""
    with np.load(path, allow_pickle=False) as f:
        n = int(f["n_episodes"])
        episodes = [(f[f"episode{k}_X"], f[f"episode{k}_U"]) for k in range(n)]
        specs = [str(s) for s in f["specs"]]
        models = {s: (f[f"{i}_A"], f[f"{i}_B"], f[f"{i}_c"]) for i, s in enumerate(specs)}
    return episodes, models


def make_edmd():
    episodes = pendulum_episodes()
    arrays = {"n_episodes": np.array(len(episodes)), "specs": np.array(EDMD_SPECS)}
    for k, (X, U) in enumerate(episodes):
        arrays[f"episode{k}_X"], arrays[f"episode{k}_U"] = X, U
    for i, (A, B, c) in enumerate(edmd_models(episodes, EDMD_SPECS).values()):
        arrays[f"{i}_A"], arrays[f"{i}_B"], arrays[f"{i}_c"] = A, B, c
    np.savez(HERE / "golden_edmd.npz", **arrays)


# ---- MPC -------------------------------------------------------------------------------------

DT, G, HORIZON = 0.1, 0.5, 15


def mpc_problems():
    """The fixed problems: {name: dict(model arrays, weights, bounds, x0, x_ref, u_ss)}."""
    A = np.eye(4)
    A[0, 2] = A[1, 3] = DT
    B = np.zeros((4, 2))
    B[2, 0] = B[3, 1] = DT
    base = {
        "A": A, "B": B, "c": np.array([0.0, 0.0, 0.0, -G * DT]),
        "Q": np.diag([1.0, 2.0, 0.5, 0.5]), "R": np.diag([1.0, 0.5]),
        "u_min": np.array([-1.0, -1.0]), "u_max": np.array([1.0, 1.0]),
        "x0": np.array([-2.0, 4.0, 0.5, -0.3]), "x_ref": np.array([1.0, 2.0, 0.0, 0.0]),
        "u_ss": np.array([0.0, G]),  # B u + c = 0
    }
    bounded = dict(base, x_min=np.array([-np.inf, -np.inf, -0.8, -0.6]),
                   x_max=np.array([np.inf, np.inf, 0.8, 0.6]))
    return {"box": base, "state-bounds": bounded}


def mpc_plan(problem, solver):
    """(first input, u_plan (N, nu), status, form) of ``MPC(..., solver=solver)``."""
    from mpc_koopman import MPC, LinearModel

    p = problem
    model = LinearModel(A=p["A"], B=p["B"], c=p["c"], dt=DT)
    mpc = MPC(model, p["Q"], p["R"], HORIZON, p["u_min"], p["u_max"], x_min=p.get("x_min"),
              x_max=p.get("x_max"), solver=solver)
    u = mpc.control(p["x0"], p["x_ref"])
    plan = mpc.u_plan
    return u, (None if plan is None else np.array(plan)), str(mpc.status), mpc.form


def reference_plan(p):
    """The plan of problem ``p`` written out in cvxpy, solved by Clarabel (tight)."""
    import cvxpy as cp
    import scipy.linalg

    P = scipy.linalg.solve_discrete_are(p["A"], p["B"], p["Q"], p["R"])
    x = cp.Variable((HORIZON + 1, 4))
    u = cp.Variable((HORIZON, 2))
    cost, cons = 0, [x[0] == p["x0"]]
    for t in range(HORIZON):
        cost += cp.quad_form(x[t] - p["x_ref"], p["Q"]) + cp.quad_form(u[t] - p["u_ss"], p["R"])
        cons += [x[t + 1] == p["A"] @ x[t] + p["B"] @ u[t] + p["c"],
                 u[t] >= p["u_min"], u[t] <= p["u_max"]]
        if "x_min" in p:
            rows = np.isfinite(p["x_min"])
            cons += [x[t + 1][rows] >= p["x_min"][rows], x[t + 1][rows] <= p["x_max"][rows]]
    cost += cp.quad_form(x[HORIZON] - p["x_ref"], P)
    problem = cp.Problem(cp.Minimize(cost), cons)
    problem.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert problem.status == "optimal", problem.status
    return u.value


def make_mpc(only=None):
    """The MPC golden file; with ``only`` (back-end names), those back ends' entries remade
    and every other entry kept as it is (a change of one back end's settings)."""
    import warnings

    import clarabel
    import cvxpy
    import scipy

    import solvers

    out = {"versions": {"numpy": np.__version__, "scipy": scipy.__version__,
                        "cvxpy": cvxpy.__version__, "clarabel": clarabel.__version__},
           "horizon": HORIZON, "problems": {}}
    kept = json.loads((HERE / "golden_mpc.json").read_text()) if only else None
    if kept:
        out["versions"], out["horizon"] = kept["versions"], kept["horizon"]
    for name, p in mpc_problems().items():
        ref = reference_plan(p)
        entry = kept["problems"][name] if kept else {"reference_u_plan": ref.tolist(),
                                                     "backends": {}}
        for solver in only or solvers.available():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                u, plan, status, form = mpc_plan(p, solver)
            entry["backends"][solver] = {
                "u": u.tolist(), "u_plan": None if plan is None else plan.tolist(),
                "status": status, "form": form,
                "error": None if plan is None else float(np.abs(plan - ref).max()),
            }
        out["problems"][name] = entry
    (HERE / "golden_mpc.json").write_text(json.dumps(out, indent=1) + "\n")


MAKERS = {"study": make_study, "edmd": make_edmd, "mpc": make_mpc}

if __name__ == "__main__":
    args = sys.argv[1:]
    if args[:1] == ["mpc"] and len(args) > 1:  # make_golden.py mpc NAME [NAME ...]
        make_mpc(only=args[1:])
        print(f"wrote the mpc golden entries of {', '.join(args[1:])} under {HERE}")
    else:
        for what in args or MAKERS:
            MAKERS[what]()
            print(f"wrote the {what} golden files under {HERE}")
