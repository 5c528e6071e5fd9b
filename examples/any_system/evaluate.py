"""The model learned from each system's demonstrations, flown alone and in shared control with
the pilot cloned from the same demonstrations (docs/any-system.md).

    python examples/any_system/evaluate.py DEMOS [--starts N] [--gates G1,G2]

``DEMOS`` is the folder ``make_demos.py`` wrote. For each system: the model of ``fit --demos``
(EDMD on [x, u], linearised at the goal) under the LQR of the task's weights, flown from
``N`` starts (seeds 10000, 10001, ...; none of them a demonstration's) by the cloned pilot
alone (user only), the controller alone (autonomy), and the two through each gate. Prints a
Markdown table of successes and the mean running cost of the successful flights.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

import scenarios
from mpc_koopman import SharedController, gating, make_controller
from mpc_koopman.study.demos import demo_task, fit_demos
from mpc_koopman.study.measures import running_cost

SYSTEMS = {"pendulum": "gym:Pendulum-v1", "mountaincar": "gym:MountainCarContinuous-v0",
           "lunarlander": "gym:LunarLanderContinuous-v3"}


def fly(task, shared, starts):
    """(successes, mean cost of the successful flights) from ``starts`` seeds."""
    env = task.make_env()
    wins, costs = 0, []
    for seed in starts:
        x, info = env.reset(seed=int(seed))
        X, U = [x], []
        while info["outcome"] is None:
            u, _ = shared.step(x, task.pilot(x))
            x, _, _, _, info = env.step(u)
            X.append(x)
            U.append(u)
        if info["outcome"] == "success":
            wins += 1
            costs.append(running_cost(np.array(X), np.array(U), task.x_goal, None, task.Q,
                                      task.R))
    env.close()
    return wins, float(np.mean(costs)) if costs else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("demos", type=Path)
    parser.add_argument("--starts", type=int, default=100)
    parser.add_argument("--gates", default="user-only,autonomy,half-plane,magnitude:delta=0.3")
    args = parser.parse_args()
    starts = np.arange(10000, 10000 + args.starts)
    print("| system | gate | successes | mean cost of the successes |")
    print("|---|---|---|---|")
    for name, scenario in SYSTEMS.items():
        folder = args.demos / "mpc-koopman" / f"{name}-noisy-v0"
        task, _ = demo_task(scenarios.get(scenario), folder)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = fit_demos(folder, task).model
        for gate in args.gates.split(","):
            shared = SharedController(make_controller(model, task, "lqr"), gating.get(gate),
                                      task.x_goal)
            wins, cost = fly(task, shared, starts)
            print(f"| {scenario} | {gate} | {wins}/{len(starts)} | {cost:.3g} |", flush=True)


if __name__ == "__main__":
    main()
