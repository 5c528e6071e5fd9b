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

And Korda and Mezic's Van der Pol set-up (their ``VanDerPol.m``): 1,000 random trajectories
of 200 steps, 100 thin-plate RBFs with centres uniform in [-1, 1]^2 plus the state, the
relative error of 3 s open-loop predictions under their square wave (sign flips every 0.3
s) from their x0 = (0.5, 0.5) and from 200 random starts, over 10 draws of the centres,
against the linear basis (:func:`van_der_pol_errors`).

Writes ``bench-models.json`` (with ``--out``), ``models.png`` and a table. ``--quick``: fewer
trials, sizes and starts.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mpc_koopman.benchmarks import van_der_pol
from mpc_koopman.control.factory import make_controller
from mpc_koopman.control.protocol import Controller
from mpc_koopman.core.io import save_figure
from mpc_koopman.core.task import Task
from mpc_koopman.models.basis import RBF
from mpc_koopman.models.fit import fit_model, linearized
from mpc_koopman.models.lifted import LiftedModel, fit_lifted
from mpc_koopman.pilots import Pilot, make_population
from mpc_koopman.rollout import fly
from mpc_koopman.rollout.demonstrations import pilot_demonstrations
from mpc_koopman.shared.controller import SharedController
from mpc_koopman.shared.gates import Autonomy, HalfPlane
from mpc_koopman.shared.gates import get as get_gate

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


# ``predict(x0, U) -> X``: a model's open-loop prediction, X (T+1, nx) from x0 under U (T, nu).
_Predict = Callable[[np.ndarray, np.ndarray], np.ndarray]
_Episodes = Sequence[tuple[np.ndarray, np.ndarray]]


def _fit(kind: str, spec: str, episodes: _Episodes, task: Task) -> tuple[_Predict, Controller]:
    """``(predict(x0, U) -> X, controller)`` of one model fitted on ``episodes``."""
    if kind == "lifted":
        model = fit_model(episodes, "lifted", basis=spec, task=task)
        return model.rollout, make_controller(model, task, horizon=30, solver="daqp")
    koopman = fit_model(episodes, "ltv", basis=spec, task=task)  # its rollout predicts
    return koopman.rollout, make_controller(linearized(koopman, task.x_goal), task, "lqr")


def _error(predict: _Predict, held_out: _Episodes) -> float:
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


def _success(
    controller: Controller, task: Task, gate: str, pilot: Pilot, starts: Sequence[int]
) -> float:
    """Fraction of ``starts`` (seeds) flown to success under ``gate`` by ``pilot``."""
    shared = SharedController(controller, get_gate(gate), task.x_goal)
    env = task.make_env()
    max_steps = int(getattr(env.unwrapped, "max_steps", 1000))
    wins = 0
    try:
        for seed in starts:
            controller.reset()
            wins += fly(env, pilot, shared, seed=seed, practice=0,
                        max_steps=max_steps)["outcome"] == "success"
    finally:
        env.close()
    return wins / len(starts)


def _scenario(
    task: Task, sizes: Sequence[int], n_starts: int, progress: Callable[[str], None]
) -> list[dict[str, Any]]:
    data = pilot_demonstrations(task, n_episodes=max(sizes), seed=0, noise=0.2)
    held_out = pilot_demonstrations(task, n_episodes=10, seed=10_000, noise=0.2)
    pilot = make_population(0, n=16).individuals[7].pilot(task.pilot)  # a mid-skill person
    starts = list(range(20_000, 20_000 + n_starts))
    rows: list[dict[str, Any]] = []
    for name, (kind, spec) in MODELS.items():
        for n in sizes:
            predict, ctrl = _fit(kind, spec, data[:n], task)
            rows.append({
                "model": name, "trials": n,
                "prediction_error": _error(predict, held_out),
                "autonomy": _success(ctrl, task, Autonomy.name, pilot, starts),
                "shared": _success(ctrl, task, HalfPlane.name, pilot, starts),
            })
            progress(f"{task.name} {name} n={n}: error {rows[-1]['prediction_error']:.3g}")
    return rows


#: Korda and Mezic's set-up (``VanDerPol.m``): trajectories, steps each, RBFs, test steps.
VDP_TRAJECTORIES, VDP_STEPS, VDP_RBFS, VDP_HORIZON = 1000, 200, 100, 300
#: Seeds of the RBF centres (uniform in [-1, 1]^2) over which the lifted error is spread.
VDP_CENTER_SEEDS = tuple(range(10))
#: Random test starts (uniform in [-1, 1]^2, seed 1), besides Korda and Mezic's x0.
VDP_STARTS = 1000


def _trajectory_errors(
    model: LiftedModel, starts: np.ndarray, U: np.ndarray, truth: np.ndarray
) -> np.ndarray:
    """Relative error ||X_pred - X|| / ||X|| (Frobenius over the 301 states, x0 included:
    Korda and Mezic's measure as a fraction) of each start's open-loop prediction."""
    Z = model.lift(starts)
    steps = [starts]
    for u in U:  # the predictions from every start at once: z+ = A z + B u + c
        Z = Z @ model.A.T + u @ model.B.T + model.c
        steps.append(Z[:, : model.nx])
    pred = np.stack(steps, axis=1)
    with np.errstate(over="ignore", invalid="ignore"):
        err = np.linalg.norm(pred - truth, axis=(1, 2)) / np.linalg.norm(truth, axis=(1, 2))
    return np.where(np.isfinite(err), err, np.inf)


def _summary(errors: np.ndarray) -> dict[str, float]:
    """Of per-start errors, the first at Korda and Mezic's x0, the rest random starts."""
    random = errors[1:]
    return {"km_x0": float(errors[0]), "random_mean": float(random.mean()),
            "random_median": float(np.median(random)), "random_std": float(random.std())}


def van_der_pol_errors(
    n_trajectories: int = VDP_TRAJECTORIES,
    n_starts: int = VDP_STARTS,
    center_seeds: Sequence[int] = VDP_CENTER_SEEDS,
    n_rbf: int = VDP_RBFS,
    data_seed: int = 0,
    start_seed: int = 1,
) -> dict[str, Any]:
    """Korda and Mezic's set-up: the relative error of 3 s open-loop predictions under their
    square wave, of the lifted predictor with ``n_rbf`` thin-plate RBFs (centres uniform in
    [-1, 1]^2, one draw per seed of ``center_seeds``) plus the state, and of the linear basis
    (the state alone: DMD with control), both fitted by plain least squares (no ridge) on
    ``n_trajectories`` random trajectories of 200 steps (seed ``data_seed``), tested from
    x0 = (0.5, 0.5) and from ``n_starts`` starts uniform in [-1, 1]^2 (seed ``start_seed``).

    Returns ``{"linear": summary, "lifted-tp100": summary + "seed_std", "km_x0_std",
    "per_seed", "setup": ...}``. A summary: ``km_x0``, the error from x0 = (0.5, 0.5) (their
    figure); ``random_mean``, ``random_median``, ``random_std``, over ``n_starts`` random
    starts. For the lifted model these are means over the centre seeds, ``seed_std`` and
    ``km_x0_std`` the standard deviations over them of ``random_mean`` and ``km_x0``, and
    ``random_std`` that over every start of every seed.
    """
    train = van_der_pol.episodes(n=n_trajectories, T=VDP_STEPS, seed=data_seed)
    U = van_der_pol.square_wave(VDP_HORIZON)
    random = np.random.default_rng(start_seed).uniform(-1.0, 1.0, (n_starts, 2))
    starts = np.vstack([van_der_pol.KM_X0, random])
    truth = van_der_pol.simulate(starts, np.broadcast_to(U, (len(starts), *U.shape)))
    out: dict[str, Any] = {"linear": _summary(_trajectory_errors(
        fit_lifted(train, "linear", dt=van_der_pol.DT), starts, U, truth))}
    per_seed: list[dict[str, Any]] = []
    every: list[np.ndarray] = []
    for seed in center_seeds:
        centers = np.random.default_rng(seed).uniform(-1.0, 1.0, (n_rbf, 2))
        model = fit_lifted(train, RBF(centers=centers), dt=van_der_pol.DT)
        errors = _trajectory_errors(model, starts, U, truth)
        per_seed.append({"seed": int(seed), **_summary(errors)})
        every.append(errors[1:])
    lifted: dict[str, Any] = {key: float(np.mean([s[key] for s in per_seed]))
              for key in ("km_x0", "random_mean", "random_median")}
    lifted["random_std"] = float(np.concatenate(every).std())
    lifted["seed_std"] = float(np.std([s["random_mean"] for s in per_seed]))
    lifted["km_x0_std"] = float(np.std([s["km_x0"] for s in per_seed]))
    lifted["per_seed"] = per_seed
    out["lifted-tp100"] = lifted
    out["setup"] = {"trajectories": n_trajectories, "steps": VDP_STEPS, "rbfs": n_rbf,
                    "horizon": VDP_HORIZON, "starts": n_starts,
                    "center_seeds": [int(s) for s in center_seeds], "data_seed": data_seed,
                    "start_seed": start_seed}
    return out


def _print_van_der_pol(vdp: dict[str, Any]) -> None:
    setup, lifted, linear = vdp["setup"], vdp["lifted-tp100"], vdp["linear"]
    print(f"Van der Pol (Korda-Mezic), 3 s predictions under their square wave, "
          f"{setup['trajectories']} training trajectories:")
    print(f"  lifted ({setup['rbfs']} thin-plate RBFs, {len(setup['center_seeds'])} centre "
          f"seeds): {setup['starts']} random starts {lifted['random_mean']:.3f} "
          f"(+- {lifted['seed_std']:.3f} over seeds, +- {lifted['random_std']:.3f} over "
          f"starts; median {lifted['random_median']:.3f}), x0 = (0.5, 0.5) "
          f"{lifted['km_x0']:.3f} +- {lifted['km_x0_std']:.3f}")
    print(f"  linear (the state alone): random starts {linear['random_mean']:.3f} "
          f"(median {linear['random_median']:.3f}), x0 = (0.5, 0.5) {linear['km_x0']:.3f}")


def _plot(results: dict[str, Any], path: Path) -> None:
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
    save_figure(fig, path)
    plt.close(fig)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``bench models`` (see the module docstring): per scenario, model and training size the
    prediction error and the success alone and shared, and the Van der Pol errors; a figure
    when ``args.out`` is given."""
    quick = getattr(args, "quick", False)
    sizes = (1, 2, 5) if quick else SIZES
    n_starts = 3 if quick else 10
    import sys

    def progress(line: str) -> None:
        print(line, file=sys.stderr)

    results: dict[str, Any] = {"scenarios": {}, "sizes": list(sizes)}
    for name in SCENARIOS:
        results["scenarios"][name] = _scenario(args.load_scenario(name), sizes, n_starts,
                                               progress)
    results["van_der_pol"] = (van_der_pol_errors(200, 50, VDP_CENTER_SEEDS[:3]) if quick
                              else van_der_pol_errors())
    print(f"{'scenario':18s} {'model':14s} {'trials':>6s} {'error':>9s} {'autonomy':>9s} "
          f"{'shared':>7s}")
    for scenario, rows in results["scenarios"].items():
        for r in rows:
            print(f"{scenario:18s} {r['model']:14s} {r['trials']:6d} "
                  f"{r['prediction_error']:9.3g} {r['autonomy']:9.2f} {r['shared']:7.2f}")
    _print_van_der_pol(results["van_der_pol"])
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
