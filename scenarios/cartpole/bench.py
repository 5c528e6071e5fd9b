"""``mpc-koopman bench sim --scenario cartpole``: steps per second of the pymunk cart-pole
beside Gymnasium's ``CartPole-v1``.

Both run in the same process, alternately, the way an agent drives them: ``env.step`` with
a fixed action, resetting on termination, no rendering. Ours is the task's environment
(``args.task.make_env``: balance or swing-up; 10 pymunk substeps a step,
``constants.SUBSTEPS``), pushed with input 0.2; Gymnasium's integrates its
equations with one Euler step a step and takes a discrete action (1: push toward +x).
Ours does more work per step for its accuracy (docs/cartpole.md); the ratio says how much it
costs. Reported: the median rate of several repeats, and their ratio.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from scenarios.rates import alternating_rates

__all__ = ["run"]

ACTION = (0.2,)


def _make_original():
    import gymnasium as gym

    return gym.make("CartPole-v1")


def run(args: Any) -> dict[str, Any]:
    """Measure and print the table; ``args.task`` is the scenario's Task, ``args.quick``
    runs fewer and shorter repeats.

    Returns
    -------
    dict
        ``{"steps": int, "repeats": int, "ours": steps/s, "gymnasium": steps/s,
        "ratio": ours / gymnasium}`` (medians over the repeats).
    """
    quick = bool(getattr(args, "quick", False))
    n_steps, repeats = (2000, 3) if quick else (20000, 5)
    ours, theirs = alternating_rates([(args.task.make_env, np.array(ACTION)),
                                      (_make_original, 1)], n_steps, repeats)
    result = {"steps": n_steps, "repeats": repeats, "ours": ours, "gymnasium": theirs}
    result["ratio"] = result["ours"] / result["gymnasium"]

    print(f"{'simulator':<36} {'steps/s':>10}")
    print(f"{'pymunk cart-pole (ours, ' + args.task.name + ')':<36} {result['ours']:>10.0f}")
    print(f"{'Gymnasium CartPole-v1':<36} {result['gymnasium']:>10.0f}")
    print(f"{'ratio ours / Gymnasium':<36} {result['ratio']:>10.2f}x")
    print(f"(median of {repeats} repeats of {n_steps} steps, action {ACTION} against 1, "
          "no rendering)")
    return result
