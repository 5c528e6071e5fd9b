"""Steps per second of a simulator: the measure of every scenario's ``bench sim`` module (a
module, not a scenario package)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium.vector import VectorEnv

__all__ = ["steps_per_second", "alternating_rates"]


def steps_per_second(make: Callable[[], Any], action: Any, n_steps: int, seed: int = 1,
                     vector_steps: int = 0) -> float:
    """Rate of ``n_steps`` calls of ``env.step(action)`` on ``make()``, resets included, no
    rendering: steps/s.

    A vector environment (a :class:`gymnasium.vector.VectorEnv`, autoreset NEXT_STEP) takes
    ``action`` in every row and counts a step per sub-environment flown: steps/s per
    sub-environment, over at least ``n_steps`` of them and ``vector_steps`` calls (so that
    each sub-environment flies whole episodes; a call that autoresets a sub-environment
    flies it nothing and is not counted for it).
    """
    env = make()
    env.reset(seed=seed)
    if isinstance(env, VectorEnv):
        return _vector_rate(env, action, n_steps, vector_steps)
    start = time.perf_counter()
    for _ in range(n_steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    rate = n_steps / (time.perf_counter() - start)
    env.close()
    return rate


def _vector_rate(env, action, n_steps, vector_steps):
    actions = np.tile(action, (env.num_envs, 1))
    flown = ended = calls = 0
    start = time.perf_counter()
    while flown < n_steps or calls < vector_steps:
        _, _, terminated, truncated, _ = env.step(actions)
        flown += env.num_envs - ended
        ended = np.count_nonzero(terminated | truncated)   # they autoreset at the next call
        calls += 1
    rate = flown / (time.perf_counter() - start)
    env.close()
    return rate


def alternating_rates(runs: list[tuple[Callable[[], Any], Any]], n_steps: int,
                      repeats: int) -> list[float]:
    """The median rate (steps/s) of each ``(make, action)`` of ``runs``, measured in turn
    ``repeats`` times (alternating, so that all see the same machine load)."""
    rates: list[list[float]] = [[] for _ in runs]
    for _ in range(repeats):
        for out, (make, action) in zip(rates, runs):
            out.append(steps_per_second(make, action, n_steps))
    return [float(np.median(r)) for r in rates]
