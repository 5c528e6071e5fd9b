"""Steps per second of a simulator: the measure of every scenario's ``bench sim`` module (a
module, not a scenario package)."""

import time

import numpy as np

__all__ = ["steps_per_second", "alternating_rates"]


def steps_per_second(make, action, n_steps, seed=1):
    """Rate of ``n_steps`` calls of ``env.step(action)`` on ``make()``, resets included, no
    rendering: steps/s."""
    env = make()
    env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(n_steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    rate = n_steps / (time.perf_counter() - start)
    env.close()
    return rate


def alternating_rates(runs, n_steps, repeats):
    """The median rate (steps/s) of each ``(make, action)`` of ``runs``, measured in turn
    ``repeats`` times (alternating, so that all see the same machine load)."""
    rates = [[] for _ in runs]
    for _ in range(repeats):
        for out, (make, action) in zip(rates, runs):
            out.append(steps_per_second(make, action, n_steps))
    return [float(np.median(r)) for r in rates]
