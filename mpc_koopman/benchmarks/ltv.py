"""``mpc-koopman bench mpc --form ltv``: the nonlinear MPC's time per step (the real-time
iteration of :mod:`mpc_koopman.control.mpc.ltv`, N = 30, DAQP) beside the linear condensed
MPC on the same learned data, in the same run, on the cart-pole swing-up and the lander.

Per scenario: EDMD (the scenario's ``ltv_basis``, else ``poly:degree=2``) on 20 noisy
demonstrations of its heuristic pilot (:func:`learned_model`); the states of one closed loop
of the ``ltv-mpc`` (``make_controller``, the task's own settings) from the seed-0 start; then,
for ``rounds`` passes, a fresh ``ltv-mpc`` and a fresh linear condensed MPC (the model
linearised at the goal) each called on those states in turn, the two interleaved call by call
so that both see the same machine load. The first call of each pass (the nonlinear MPC's
first plan is a rollout) is left out. BLAS runs one thread, as in the study's workers: at
these sizes more threads only contend. Targets (issue 25): the ``ltv`` median <= 1 ms and
p99 <= 3 ms on both scenarios; the ratios to the linear MPC are reported beside them.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from mpc_koopman.control.factory import make_controller
from mpc_koopman.core.task import Task
from mpc_koopman.models.edmd import KoopmanModel
from mpc_koopman.models.fit import fit_model, linearized
from mpc_koopman.rollout.demonstrations import pilot_demonstrations

__all__ = ["learned_model", "closed_loop_states", "ltv_times", "run", "SCENARIOS"]

#: The scenarios of the benchmark.
SCENARIOS = ("cartpole_swingup", "lunar_lander")
HORIZON = 30


def learned_model(task: Task, n_demos: int = 20, seed: int = 1000, noise: float = 0.2,
                  ridge: float = 1e-6) -> KoopmanModel:
    """EDMD on ``n_demos`` demonstrations of the task's heuristic pilot (input noise
    ``noise``, seeds from ``seed``), the task's ``ltv_basis`` (else ``poly:degree=2``)."""
    basis = task.extra.get("ltv_basis", "poly:degree=2")
    episodes = pilot_demonstrations(task, n_demos, seed, noise=noise)
    return fit_model(episodes, "ltv", basis=basis, ridge=ridge, task=task)


def closed_loop_states(task: Task, controller: Any, steps: int, seed: int = 0) -> np.ndarray:
    """States (<= steps, nx) of ``controller`` flying the task's environment from the start
    of ``seed`` (until the episode ends)."""
    env = task.make_env()
    x, _ = env.reset(seed=seed)
    states = []
    for _ in range(steps):
        states.append(x)
        x, _, terminated, truncated, _ = env.step(controller.control(x, task.x_goal))
        if terminated or truncated:
            break
    env.close()
    return np.array(states)


def ltv_times(task: Task, model: KoopmanModel, states: np.ndarray, rounds: int = 2,
              solver: str = "daqp") -> dict[str, Any]:
    """Per-call microseconds of the ``ltv-mpc`` and the linear condensed MPC on ``states``,
    interleaved (module docstring): ``ltv`` and ``linear`` each {``median_us``, ``p99_us``}
    of the best pass (smallest median), and their ``ratio`` (ltv over linear)."""
    linear_model = linearized(model, task.x_goal)
    best: dict[str, dict[str, float]] = {}
    for _ in range(rounds):
        ltv = make_controller(model, task, horizon=HORIZON, solver=solver)
        lin = make_controller(linear_model, task, "mpc:form=condensed", horizon=HORIZON,
                              solver=solver)
        times: dict[str, list[float]] = {"ltv": [], "linear": []}
        for x in states:
            for name, ctrl in (("ltv", ltv), ("linear", lin)):
                t0 = time.perf_counter()
                ctrl.control(x, task.x_goal)
                times[name].append(time.perf_counter() - t0)
        for name, t in times.items():
            us = 1e6 * np.asarray(t[1:])
            row = {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99))}
            if name not in best or row["median_us"] < best[name]["median_us"]:
                best[name] = row
    return {**best, "ratio_median": best["ltv"]["median_us"] / best["linear"]["median_us"],
            "ratio_p99": best["ltv"]["p99_us"] / best["linear"]["p99_us"],
            "calls": len(states)}


def run(args: Any) -> dict[str, Any]:
    quick = getattr(args, "quick", False)
    out: dict[str, Any] = {"horizon": HORIZON, "scenarios": {}}
    with threadpool_limits(1):
        for name in SCENARIOS:
            task = args.load_scenario(name)
            model = learned_model(task, n_demos=5 if quick else 20)
            ltv = make_controller(model, task, horizon=HORIZON, solver="daqp")
            states = closed_loop_states(task, ltv, 60 if quick else 500)
            res = ltv_times(task, model, states, rounds=1 if quick else 3)
            res["basis"], res["features"] = model.basis.spec, model.basis.n_features
            out["scenarios"][name] = res
    print(f"MPC time per control(), N = {HORIZON}, DAQP, one BLAS thread; the states of the "
          "ltv's closed loop from seed 0")
    print(f"  {'scenario':18s} {'basis':28s} {'ltv median / p99 us':>22s} "
          f"{'linear median / p99 us':>24s}   ltv / linear (median, p99)")
    ok = True
    for name, r in out["scenarios"].items():
        print(f"  {name:18s} {r['basis'][:28]:28s} {r['ltv']['median_us']:10.0f} / "
              f"{r['ltv']['p99_us']:7.0f}   {r['linear']['median_us']:12.0f} / "
              f"{r['linear']['p99_us']:7.0f}     {r['ratio_median']:.1f}x, {r['ratio_p99']:.1f}x"
              f"  ({r['calls']} calls)")
        ok = ok and r["ltv"]["median_us"] <= 1000 and r["ltv"]["p99_us"] <= 3000
    print(f"targets: ltv median <= 1000 us and p99 <= 3000 us on both: "
          f"{'met' if ok else 'NOT met'}")
    out["pass"] = ok
    return out
