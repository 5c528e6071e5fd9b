"""``mpc-koopman bench swingup``: the cart-pole swing-up from learned data, per controller:
success, time to upright and stay, effort and time per step, over seeded hanging starts.

Controllers (``CONTROLLERS``):

* ``reference``: the task's ``extra["reference"]``, for the cart-pole energy shaping through
  the analytic model plus an LQR catch (``scenarios.cartpole.reference``), for comparison
  only;
* ``pilot``: the task's heuristic pilot without noise (Astrom-Furuta energy pumping, the
  demonstrator);
* ``ltv-mpc``: the nonlinear MPC (real-time iteration, N = 30, DAQP) on EDMD learned from
  ``demos`` noisy demonstrations of the pilot (input noise 0.2, the task's ``ltv_basis``),
  with the task's swing-up observables as its cost (``make_controller``);
* ``lqr``: today's learned controller: the clipped LQR of the linear EDMD model (the
  paper's basis, the same demonstrations) linearised at upright.

Each flies ``starts`` episodes of the swing-up environment from ``reset(seed=s)``, s = 0..,
(hanging, each entry +-0.05), up to the task's 1000 steps. Time to upright and stay: the
first step from which the success test holds to the episode's success (the time the pole is
up and stays; the success itself comes 2 s later, when the test has held 100 steps); effort:
the mean over episodes of sum u^2 dt; step time: the median and p99 of the controller's calls.
Goals (issue 25): the ``ltv-mpc`` succeeds from >= 90 % of the starts, its mean time to
upright within 2x the reference's. BLAS runs one thread. With ``--out`` the figure
``swingup.png``: the angle from upright against time from the seed-0 start, per controller,
and the success rates.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from mpc_koopman.benchmarks.ltv import HORIZON
from mpc_koopman.control.factory import make_controller
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.task import Task
from mpc_koopman.models.fit import fit_model
from mpc_koopman.rollout.demonstrations import pilot_demonstrations

__all__ = ["CONTROLLERS", "fly_starts", "swingup_table", "run"]

CONTROLLERS = ("reference", "pilot", "ltv-mpc", "lqr")


class _Policy:
    """A state feedback ``policy(x) -> u`` as a controller (``control(x, x_ref)``)."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def control(self, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        return np.asarray(self.policy(x), dtype=float)

    def reset(self) -> None:
        pass


def fly_starts(task: Task, controller: Any, starts: int) -> dict[str, Any]:
    """Fly ``controller`` from the hanging starts of seeds 0..starts-1: per episode the
    outcome, the time to upright and stay (s, NaN without success), the effort (sum u^2 dt)
    and, of all calls, the times per call (s); the seed-0 episode's angles."""
    env = task.make_env()
    outcomes, upright, effort, calls = [], [], [], []
    theta0 = None
    for seed in range(starts):
        if hasattr(controller, "reset"):
            controller.reset()
        x, _ = env.reset(seed=seed)
        X, e, info = [x], 0.0, {}
        while True:
            t0 = time.perf_counter()
            u = controller.control(x, task.x_goal)
            calls.append(time.perf_counter() - t0)
            x, _, terminated, truncated, info = env.step(u)
            X.append(x)
            e += float(u @ u) * task.dt
            if terminated or truncated:
                break
        holds = np.array([task.success(s) for s in X])
        ok = info.get("outcome") == "success"
        first = len(holds) - int(np.argmin(holds[::-1])) if ok else -1  # the last miss + 1
        outcomes.append(info.get("outcome"))
        upright.append(first * task.dt if ok else np.nan)
        effort.append(e)
        if seed == 0:
            theta = np.array(X)[:, 2]
            theta0 = np.arctan2(np.sin(theta), np.cos(theta))  # from upright, in (-pi, pi]
    env.close()
    return {"outcomes": outcomes, "upright_s": upright, "effort": effort, "calls": calls,
            "theta0": theta0}


def swingup_table(runs: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per controller: ``success`` (fraction), ``upright_s`` (mean over successes),
    ``upright_max_s``, ``effort`` (mean), ``step_median_us``, ``step_p99_us``."""
    rows = {}
    for name, r in runs.items():
        up = np.array(r["upright_s"], dtype=float)
        calls = 1e6 * np.asarray(r["calls"])
        rows[name] = {
            "success": float(np.mean([o == "success" for o in r["outcomes"]])),
            "upright_s": float(np.nanmean(up)) if np.isfinite(up).any() else float("nan"),
            "upright_max_s": float(np.nanmax(up)) if np.isfinite(up).any() else float("nan"),
            "effort": float(np.mean(r["effort"])),
            "step_median_us": float(np.median(calls)),
            "step_p99_us": float(np.percentile(calls, 99)),
        }
    return rows


def _controllers(task: Task, demos: int, seed: int) -> dict[str, Any]:
    episodes = pilot_demonstrations(task, demos, seed, noise=0.2)
    koopman = fit_model(episodes, "ltv", basis=task.extra.get("ltv_basis", "poly:degree=2"),
                        ridge=1e-6, task=task)
    linear = fit_model(episodes, "joint", basis="linear", task=task)
    if "reference" not in task.extra:
        raise ArgumentError(f"scenario {task.name!r} has no reference controller "
                            "(Task.extra['reference'])")
    return {"reference": _Policy(task.extra["reference"]),
            "pilot": _Policy(task.pilot),
            "ltv-mpc": make_controller(koopman, task, horizon=HORIZON, solver="daqp"),
            "lqr": make_controller(linear, task, "lqr")}


def _figure(runs: dict[str, dict[str, Any]], table: dict[str, dict[str, float]], dt: float,
            path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.6), gridspec_kw={"width_ratios": [3, 1]})
    for name, r in runs.items():
        th = r["theta0"]
        ax.plot(np.arange(len(th)) * dt, np.abs(th), label=name, lw=1.2)
    ax.set_xlabel("time, s")
    ax.set_ylabel("|angle from upright|, rad")
    ax.set_title("seed-0 hanging start")
    ax.legend(fontsize=8)
    names = list(table)
    bx.bar(names, [table[n]["success"] for n in names], color="tab:blue")
    bx.set_ylim(0, 1)
    bx.set_title("success")
    bx.tick_params(axis="x", labelrotation=45, labelsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: Any) -> dict[str, Any]:
    quick = getattr(args, "quick", False)
    task = args.load_scenario("cartpole_swingup")
    starts, demos = (3, 10) if quick else (50, 20)
    with threadpool_limits(1):
        controllers = _controllers(task, demos, seed=1000)
        runs = {name: fly_starts(task, ctrl, starts) for name, ctrl in controllers.items()}
    table = swingup_table(runs)
    ref = table["reference"]["upright_s"]
    print(f"cart-pole swing-up: {starts} hanging starts (seeds 0-{starts - 1}); the learned "
          f"controllers from {demos} noisy demonstrations of the pilot")
    print(f"  {'controller':10s} {'success':>8s} {'upright s (max)':>16s} {'x ref':>6s} "
          f"{'effort':>7s} {'step median / p99 us':>22s}")
    for name, r in table.items():
        print(f"  {name:10s} {r['success']:8.2f} {r['upright_s']:9.2f} ({r['upright_max_s']:4.2f}) "
              f"{r['upright_s'] / ref:6.2f} {r['effort']:7.2f} {r['step_median_us']:12.0f} / "
              f"{r['step_p99_us']:7.0f}")
    mpc = table["ltv-mpc"]
    ok = mpc["success"] >= 0.9 and mpc["upright_s"] <= 2.0 * ref
    print(f"goal: ltv-mpc success >= 0.90 within 2x the reference's time to upright: "
          f"{'met' if ok else 'NOT met'} ({mpc['success']:.2f}, {mpc['upright_s'] / ref:.2f}x)")
    out = getattr(args, "out", None)
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        _figure(runs, table, task.dt, Path(out) / "swingup.png")
    return {"starts": starts, "demos": demos, "horizon": HORIZON, "controllers": table,
            "pass": bool(ok)}
