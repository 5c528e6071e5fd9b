"""``mpc-koopman bench filter``: the QP safety filter against the authors' sampling filter.

On the same recorded states (the heuristic pilot's demonstrations, each with a user input
pushed toward the edge of the safe set: the pilot's input plus a random kick), both filters
bound to the same learned model, safe set and input box: the mean distance of the applied
input to the user's (the QP filter's must be no larger), the share of states where each
intervened, and the time per filtered step, best of rounds in this process (target: the
QP filter's at least 100x smaller). ``--quick``: fewer states and samples.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from mpc_koopman.rollout.demonstrations import pilot_demonstrations, pilot_model
from mpc_koopman.shared.gates import get as get_gate


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``bench filter`` on ``args.task`` (see the module docstring); the filters' distances,
    shares intervened and times, the speed-up and whether the targets are met."""
    task, quick = args.task, getattr(args, "quick", False)
    if task.safe_set is None:
        from mpc_koopman.core.errors import ArgumentError

        raise ArgumentError(f"scenario {task.name!r} defines no safe set (Task.safe_set)")
    model = pilot_model(task)
    rng = np.random.default_rng(0)
    X = np.concatenate([x[:-1] for x, _ in pilot_demonstrations(task, n_episodes=4, seed=1)])
    U = np.concatenate([u for _, u in pilot_demonstrations(task, n_episodes=4, seed=1)])
    pick = rng.choice(len(X), size=min(len(X), 40 if quick else 200), replace=False)
    X = X[pick]
    U = np.clip(U[pick] + rng.normal(0.0, 0.8, size=U[pick].shape), task.u_min, task.u_max)
    n = 2000 if quick else 10_000
    gates = {
        "safety-filter": get_gate("safety-filter:horizon=30"),
        f"sampled-filter (n={n})": get_gate(f"sampled-filter:n={n},horizon=30"),
    }
    res: dict[str, dict[str, float]] = {}
    for name, gate in gates.items():
        bound = gate.bind(model, task.safe_set, task.u_min, task.u_max)
        out, _ = bound.apply(U, np.zeros_like(U), X)  # also the warm-up
        moved = np.abs(out - U).max(axis=1) > 0
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            bound.apply(U, np.zeros_like(U), X)
            best = min(best, time.perf_counter() - t0)
        res[name] = {"distance": float(np.linalg.norm(out - U, axis=1).mean()),
                     "intervened": float(moved.mean()),
                     "us_per_filtered_step": best / max(int(moved.sum()), 1) * 1e6}
    qp, sampled = res["safety-filter"], res[f"sampled-filter (n={n})"]
    print(f"{len(X)} states, horizon 30; distance to the user's input, share intervened, "
          "time per filtered step:")
    for name, r in res.items():
        print(f"  {name:26s} {r['distance']:.4f}  {r['intervened']:.2f}  "
              f"{r['us_per_filtered_step']:10.1f} us")
    speedup = sampled["us_per_filtered_step"] / qp["us_per_filtered_step"]
    print(f"QP filter {speedup:.0f}x faster per filtered step (want >= 100), distance "
          f"{qp['distance']:.4f} vs {sampled['distance']:.4f} (want <=)")
    return {"filters": res, "speedup": speedup,
            "pass": speedup >= 100 and qp["distance"] <= sampled["distance"] + 1e-9}
