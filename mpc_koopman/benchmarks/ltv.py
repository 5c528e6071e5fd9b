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
p99 <= 3 ms on both scenarios (wall time); the ratios to the linear MPC are reported beside
them, and the thread's CPU time of the same calls (on a shared machine the wall tail is
mostly the wait for a core).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy.stats
from threadpoolctl import threadpool_limits

from mpc_koopman.control.factory import make_controller
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.task import Task
from mpc_koopman.models.edmd import KoopmanModel
from mpc_koopman.models.fit import fit_model, linearized
from mpc_koopman.rollout.demonstrations import pilot_demonstrations

__all__ = ["learned_model", "closed_loop_states", "ltv_times", "paired_trials", "run",
           "SCENARIOS"]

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
    interleaved (module docstring): ``ltv`` and ``linear`` each {``median_us``, ``p99_us``,
    and the same of the thread's CPU time, ``cpu_median_us``, ``cpu_p99_us``: the work
    without the waits for a core on a shared machine} of the best pass (smallest median),
    their ``ratio`` (ltv over linear), and ``replanned``: the calls of that pass whose plan
    was re-planned at the reference (two QPs, or one after a plan refused unbuilt)."""
    linear_model = linearized(model, task.x_goal)
    best: dict[str, dict[str, float]] = {}
    for _ in range(rounds):
        ltv = make_controller(model, task, horizon=HORIZON, solver=solver)
        lin = make_controller(linear_model, task, "mpc:form=condensed", horizon=HORIZON,
                              solver=solver)
        times: dict[str, list[tuple[float, float]]] = {"ltv": [], "linear": []}
        for x in states:
            for name, ctrl in (("ltv", ltv), ("linear", lin)):
                t0, c0 = time.perf_counter(), time.thread_time()
                ctrl.control(x, task.x_goal)
                times[name].append((time.perf_counter() - t0, time.thread_time() - c0))
        for name, t in times.items():
            wall, cpu = (1e6 * np.asarray(t[1:])).T
            row = {"median_us": float(np.median(wall)), "p99_us": float(np.percentile(wall, 99)),
                   "cpu_median_us": float(np.median(cpu)),
                   "cpu_p99_us": float(np.percentile(cpu, 99))}
            if name == "ltv":
                form = getattr(ltv, "formulation", None)
                row["replanned"] = getattr(getattr(form, "inner", form), "retries", 0)
            if name not in best or row["median_us"] < best[name]["median_us"]:
                best[name] = row
    return {**best, "ratio_median": best["ltv"]["median_us"] / best["linear"]["median_us"],
            "ratio_p99": best["ltv"]["p99_us"] / best["linear"]["p99_us"],
            "calls": len(states), "replanned": int(best["ltv"].pop("replanned"))}


def paired_trials(folder_a: str | Path, folder_b: str | Path) -> dict[str, dict[str, Any]]:
    """Two studies of the same seed and size (e.g. the linear MPC's and the ltv's) compared
    trial by trial: their paradigm trials paired by participant, paradigm, trial and seed
    (the same start and the same pilot), from each folder's ``trials.csv``.

    The report's cost is a mean over each participant's successful trials, so a controller
    that lands more often, on harder flights, can show a higher mean cost without costing
    more on any one flight; the pairs tell the two apart.

    Returns
    -------
    dict
        Per paradigm: ``success_a``, ``success_b`` (rates over the pairs), ``only_a``,
        ``only_b`` (pairs only one study's trial succeeded in) and ``mcnemar_p`` (the exact
        two-sided binomial test of those), ``both`` (pairs where both succeeded),
        ``cost_ratio_median`` and ``cost_ratio_mean`` (b over a on those) and
        ``wilcoxon_p`` (signed-rank test of their log ratios; 1.0 without pairs that
        differ); ``steps_ratio_mean`` (b over a, the flights' steps on those pairs) and
        ``cost_steps_rho`` (Spearman's rank correlation of the two log ratios): the cost is
        a sum over the flight's steps, so a controller whose flights last longer costs
        more on them (NaN without a ``steps`` column or with fewer than 3 pairs that
        differ).

    Raises
    ------
    ArgumentError
        A folder without ``trials.csv``, or two studies with no paradigm trial in common.
    """
    def rows(folder: str | Path) -> dict[tuple[str, ...], dict[str, str]]:
        path = Path(folder) / "trials.csv"
        if not path.is_file():
            raise ArgumentError(f"paired_trials: no trials.csv in {folder}")
        with path.open(newline="") as fh:
            return {(r["participant"], r["paradigm"], r["trial"], r["seed"]): r
                    for r in csv.DictReader(fh) if r["phase"] == "paradigm"}

    a, b = rows(folder_a), rows(folder_b)
    common = sorted(set(a) & set(b))
    if not common:
        raise ArgumentError(f"paired_trials: {folder_a} and {folder_b} share no paradigm trial")
    out: dict[str, dict[str, Any]] = {}
    for paradigm in sorted({k[1] for k in common}):
        keys = [k for k in common if k[1] == paradigm]
        sa = np.array([a[k]["success"] == "1" for k in keys])
        sb = np.array([b[k]["success"] == "1" for k in keys])
        only_a, only_b = int((sa & ~sb).sum()), int((sb & ~sa).sum())
        both = [k for k, x, y in zip(keys, sa, sb) if x and y]
        ratio = np.array([float(b[k]["cost"]) / float(a[k]["cost"]) for k in both])
        logs = np.log(ratio[ratio != 1.0]) if len(ratio) else np.zeros(0)
        timed = all("steps" in r for r in (a[common[0]], b[common[0]]))
        steps = (np.array([float(b[k]["steps"]) / float(a[k]["steps"]) for k in both])
                 if timed and both else np.zeros(0))
        differ = ratio != 1.0
        rho = (float(scipy.stats.spearmanr(np.log(ratio[differ]),
                                           np.log(steps[differ])).statistic)
               if len(steps) and differ.sum() >= 3 else float("nan"))
        out[paradigm] = {
            "pairs": len(keys), "success_a": float(sa.mean()), "success_b": float(sb.mean()),
            "only_a": only_a, "only_b": only_b,
            "mcnemar_p": (float(scipy.stats.binomtest(only_a, only_a + only_b).pvalue)
                          if only_a + only_b else 1.0),
            "both": len(both),
            "cost_ratio_median": float(np.median(ratio)) if len(ratio) else float("nan"),
            "cost_ratio_mean": float(np.mean(ratio)) if len(ratio) else float("nan"),
            "wilcoxon_p": float(scipy.stats.wilcoxon(logs).pvalue) if len(logs) else 1.0,
            "steps_ratio_mean": float(np.mean(steps)) if len(steps) else float("nan"),
            "cost_steps_rho": rho,
        }
    return out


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
              f"  ({r['calls']} calls, {r['replanned']} re-planned)")
        print(f"  {'':18s} {'(CPU time of the thread)':28s} {r['ltv']['cpu_median_us']:10.0f} / "
              f"{r['ltv']['cpu_p99_us']:7.0f}   {r['linear']['cpu_median_us']:12.0f} / "
              f"{r['linear']['cpu_p99_us']:7.0f}")
        ok = ok and r["ltv"]["median_us"] <= 1000 and r["ltv"]["p99_us"] <= 3000
    print(f"targets: ltv median <= 1000 us and p99 <= 3000 us on both: "
          f"{'met' if ok else 'NOT met'}")
    out["pass"] = ok
    return out
