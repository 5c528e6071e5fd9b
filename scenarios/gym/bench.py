"""``mpc-koopman bench sim --scenario gym:ID``: steps per second of the task's environment
(the adapter, :class:`~scenarios.gym.env.GymTaskEnv`) beside the wrapped environment alone.

Both run in the same process, alternately, ``env.step`` with the input at the middle of the
task's box, resetting at the end of an episode, no rendering; the ratio is what the adapter
(the state map, the input checks, the success rule) costs per step. Reported: the median
rate of several repeats, and their ratio.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from mpc_koopman.core.errors import ArgumentError
from scenarios.gym.env import EnvConfig
from scenarios.rates import alternating_rates

__all__ = ["run"]


def run(args: Any) -> dict[str, Any]:
    """Measure and print the table; ``args.task`` is a ``gym:ID`` or ``module:factory``
    scenario's Task, ``args.quick`` runs fewer and shorter repeats.

    Returns
    -------
    dict
        ``{"steps": int, "repeats": int, "ours": steps/s, "gymnasium": steps/s,
        "ratio": ours / gymnasium}`` (medians over the repeats).
    """
    task = args.task
    quick = bool(getattr(args, "quick", False))
    n_steps, repeats = (1000, 3) if quick else (20000, 5)
    u = (np.asarray(task.u_min) + np.asarray(task.u_max)) / 2
    config = getattr(task.make_env, "args", (None,))[0]
    if not isinstance(config, EnvConfig):
        raise ArgumentError(f"{task.name}: bench sim measures a gym:ID or module:factory "
                            "environment on a task file")
    ours, theirs = alternating_rates([(task.make_env, u),
                                      (functools.partial(config.make_inner), u.astype(np.float32))],
                                     n_steps, repeats)
    result = {"steps": n_steps, "repeats": repeats, "ours": ours, "gymnasium": theirs}
    result["ratio"] = result["ours"] / result["gymnasium"]
    print(f"{'simulator':<40} {'steps/s':>10}")
    print(f"{'the task on ' + config.label:<40} {result['ours']:>10.0f}")
    print(f"{'the environment alone':<40} {result['gymnasium']:>10.0f}")
    print(f"{'ratio task / environment':<40} {result['ratio']:>10.2f}x")
    print(f"(median of {repeats} repeats of {n_steps} steps, no rendering)")
    return result
