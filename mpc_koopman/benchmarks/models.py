"""``mpc-koopman bench models``: how much data each model needs.

Per scenario (the lunar lander, the cart-pole's swing-up) and model (EDMD on the joint state
with the linear, a polynomial and an RBF basis; the lifted predictor with RBFs), trained on
the first n of the heuristic pilot's demonstrations (n = 1, 2, 5, 10, 20, 50):

* the multi-step prediction error on 10 held-out demonstrations: the relative RMS error of
  50-step open-loop predictions driven by the recorded inputs (each state scaled by its
  spread; :func:`~mpc_koopman.study.model_quality.prediction_error`'s measure);
* the closed-loop success from 10 starts of the model's controller alone (the autonomy gate)
  and of shared control (the half-plane gate) with a synthetic pilot (a calibrated
  population's participant): the joint models through their linearisation at the goal and
  the clipped LQR, the lifted one through the lifted MPC (DAQP, N = 30).

And Korda and Mezic's Van der Pol set-up: 1,000 random trajectories of 200 steps, 100
thin-plate RBFs with centres uniform in [-1, 1]^2 plus the state, the relative error of 3 s
open-loop predictions from random starts under a square wave, against the linear basis.

Writes ``bench-models.json`` (with ``--out``), ``models.png`` and a table. ``--quick``: fewer
trials, sizes and starts.
"""

import numpy as np

from ..basis import RBF
from ..demonstrations import pilot_demonstrations
from ..edmd import EDMD
from ..gating import get as get_gate
from ..lifted import LiftedMPC, fit_lifted
from ..lqr import LQRController
from ..pilots import make_population
from ..rollout import fly
from ..shared import SharedController
from . import van_der_pol

__all__ = ["run", "SIZES", "MODELS", "SCENARIOS"]

SIZES = (1, 2, 5, 10, 20, 50)
SCENARIOS = ("lunar_lander", "cartpole_swingup")
#: name -> (kind, basis spec)
MODELS = {
    "linear": ("joint", "linear"),
    "poly2": ("joint", "poly:degree=2"),
    "rbf30": ("joint", "rbf:n_centers=30,kind=gauss,width=2.0"),
    "lifted-rbf30": ("lifted", "rbf:n_centers=30,kind=thinplate"),
}
HORIZON = 50


def _fit(kind, spec, episodes, task):
    """``(predict(x0, U) -> X, controller)`` of one model fitted on ``episodes``."""
    if kind == "lifted":
        model = fit_lifted(episodes, spec, dt=task.dt)
        ctrl = LiftedMPC(model, task.Q, task.R, 30, task.u_min, task.u_max, solver="daqp")
        return model.rollout, ctrl
    model = EDMD(spec, dt=task.dt).fit(episodes)
    goal = np.asarray(task.x_goal, dtype=float)
    linear = model.linearize(goal, model.z_mean[model.nx:])
    return model.rollout, LQRController(linear, task.Q, task.R, task.u_min, task.u_max)


def _error(predict, held_out):
    """Relative RMS error of the 50-step predictions over the windows of ``held_out``."""
    windows = [(X[s], U[s:s + HORIZON], X[s + 1:s + HORIZON + 1])
               for X, U in held_out for s in range(0, len(U) - HORIZON + 1, HORIZON)]
    truth = np.concatenate([w[2] for w in windows])
    scale = truth.std(axis=0)
    scale[scale == 0] = 1.0
    errors = []
    for x0, U, X in windows:
        try:
            pred = predict(x0, U)[1:]
        except ArithmeticError:  # a model that diverges: its error is infinite
            return float("inf")
        errors.append((((pred - X) / scale) ** 2).sum(axis=1))
    deviation = (((truth - truth.mean(axis=0)) / scale) ** 2).sum(axis=1).mean()
    value = float(np.sqrt(np.concatenate(errors).mean() / deviation))
    return value if np.isfinite(value) else float("inf")


def _success(controller, task, gate, pilot, starts):
    """Fraction of ``starts`` (seeds) flown to success under ``gate`` by ``pilot``."""
    shared = SharedController(controller, get_gate(gate), task.x_goal)
    env = task.make_env()
    max_steps = int(getattr(env.unwrapped, "max_steps", 1000))
    wins = 0
    try:
        for seed in starts:
            if hasattr(controller, "reset"):
                controller.reset()
            wins += fly(env, pilot, shared, seed=seed, practice=0,
                        max_steps=max_steps)["outcome"] == "success"
    finally:
        env.close()
    return wins / len(starts)


def _scenario(task, sizes, n_starts, progress):
    data = pilot_demonstrations(task, n_episodes=max(sizes), seed=0, noise=0.2)
    held_out = pilot_demonstrations(task, n_episodes=10, seed=10_000, noise=0.2)
    pilot = make_population(0, n=16).individuals[7].pilot(task.pilot)  # a mid-skill person
    starts = list(range(20_000, 20_000 + n_starts))
    rows = []
    for name, (kind, spec) in MODELS.items():
        for n in sizes:
            predict, ctrl = _fit(kind, spec, data[:n], task)
            rows.append({
                "model": name, "trials": n,
                "prediction_error": _error(predict, held_out),
                "autonomy": _success(ctrl, task, "autonomy", pilot, starts),
                "shared": _success(ctrl, task, "half-plane", pilot, starts),
            })
            progress(f"{task.name} {name} n={n}: error {rows[-1]['prediction_error']:.3g}")
    return rows


def van_der_pol_errors(n_trajectories=1000, n_tests=20):
    """Korda and Mezic's set-up: ``{"linear": error, "lifted-tp100": error}``."""
    train = van_der_pol.episodes(n=n_trajectories, T=200, seed=0)
    centers = np.random.default_rng(5).uniform(-1.0, 1.0, (100, 2))
    out = {}
    for name, basis in (("linear", "linear"), ("lifted-tp100", RBF(centers=centers))):
        model = fit_lifted(train, basis, dt=van_der_pol.DT)
        U = van_der_pol.square_wave(300, period=30)
        errors = []
        for k in range(n_tests):
            X = van_der_pol.episodes(n=1, T=300, seed=100 + k, U=U[None])[0][0]
            errors.append(np.linalg.norm(model.rollout(X[0], U) - X) / np.linalg.norm(X))
        out[name] = float(np.mean(errors))
    return out


def _plot(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results["scenarios"])
    fig, axes = plt.subplots(2, len(names), figsize=(5.2 * len(names), 6.4), squeeze=False,
                             constrained_layout=True)
    styles = dict(zip(MODELS, ("o-", "s--", "^-.", "D:")))
    for j, scenario in enumerate(names):
        rows = results["scenarios"][scenario]
        for name in MODELS:
            mine = [r for r in rows if r["model"] == name]
            n = [r["trials"] for r in mine]
            err = [min(r["prediction_error"], 10.0) for r in mine]
            axes[0, j].plot(n, err, styles[name], label=name)
            axes[1, j].plot(n, [r["autonomy"] for r in mine], styles[name], label=f"{name}")
            axes[1, j].plot(n, [r["shared"] for r in mine], styles[name], alpha=0.4)
        axes[0, j].set(xscale="log", yscale="log", title=scenario, xlabel="training trials",
                       ylabel="50-step relative RMS error (capped at 10)")
        axes[1, j].set(xscale="log", ylim=(-0.05, 1.05), xlabel="training trials",
                       ylabel="success: autonomy (solid), shared (faint)")
        axes[0, j].legend(fontsize=8)
        for ax in axes[:, j]:
            ax.set_xticks(results["sizes"], [str(n) for n in results["sizes"]])
            ax.minorticks_off()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args):
    quick = getattr(args, "quick", False)
    sizes = (1, 2, 5) if quick else SIZES
    n_starts = 3 if quick else 10
    import sys

    def progress(line):
        print(line, file=sys.stderr)

    results = {"scenarios": {}, "sizes": list(sizes)}
    for name in SCENARIOS:
        results["scenarios"][name] = _scenario(args.load_scenario(name), sizes, n_starts,
                                               progress)
    results["van_der_pol"] = van_der_pol_errors(200 if quick else 1000, 5 if quick else 20)
    print(f"{'scenario':18s} {'model':14s} {'trials':>6s} {'error':>9s} {'autonomy':>9s} "
          f"{'shared':>7s}")
    for scenario, rows in results["scenarios"].items():
        for r in rows:
            print(f"{scenario:18s} {r['model']:14s} {r['trials']:6d} "
                  f"{r['prediction_error']:9.3g} {r['autonomy']:9.2f} {r['shared']:7.2f}")
    vdp = results["van_der_pol"]
    print(f"Van der Pol, 3 s predictions: lifted (100 thin-plate RBFs) {vdp['lifted-tp100']:.3f}"
          f", linear {vdp['linear']:.3f}")
    out = getattr(args, "out", None)
    if out:
        out.mkdir(parents=True, exist_ok=True)
        _plot(results, out / "models.png")
        print(f"wrote {out / 'models.png'}", file=sys.stderr)
    for rows in results["scenarios"].values():  # JSON has no infinity: a diverged model
        for r in rows:
            if not np.isfinite(r["prediction_error"]):
                r["prediction_error"] = None
    return results
