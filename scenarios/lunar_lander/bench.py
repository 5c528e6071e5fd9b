"""``mpc-koopman bench sim``: steps per second of the pymunk lander beside the Box2D original.

All run in the same process, in turn, the way an agent drives them: ``step`` with a fixed
action (main engine at 0.57, side off), resetting on termination, no rendering. Ours is the
class itself, and :class:`~scenarios.lunar_lander.LunarLanderVector` s of ``k`` landers
(:data:`VECTOR_SIZES`), stepped in one call and autoresetting, each for at least
:data:`VECTOR_STEPS` calls so that every lander flies whole episodes (their rate: lander
steps per second); the original is ``gymnasium.make("LunarLanderContinuous-v3")`` (needs the
``box2d`` package). Each round measures all of them, the original first; reported: the
median rate over the rounds, and the median over the rounds of each rate over the original's
in the same round (the machine's speed drifts from one second to the next).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from scenarios.lunar_lander.env import LunarLander
from scenarios.lunar_lander.vector import LunarLanderVector
from scenarios.rates import steps_per_second

__all__ = ["run", "VECTOR_SIZES", "VECTOR_STEPS"]

ACTION = (0.57, 0.0)
#: The vector environments measured: landers stepped in one call.
VECTOR_SIZES = (128, 16, 1)
#: Calls of a vector's step at least: more than the longest episode under ACTION, so that
#: every lander flies whole episodes (docs/rollout.md).
VECTOR_STEPS = 600


def _make_original():
    import gymnasium as gym

    return gym.make("LunarLanderContinuous-v3")


def run(args: Any) -> dict[str, Any]:
    """Measure and print the table; ``args.quick`` runs fewer and shorter rounds.

    Returns
    -------
    dict
        ``{"steps": int, "repeats": int, "ours": steps/s, "box2d": steps/s or None,
        "ratio": ours / box2d or None, "vector": {k: {"steps_per_s": lander steps/s,
        "ratio": over box2d or None}}}`` (medians over the rounds; ``k`` as a string).
    """
    quick = bool(getattr(args, "quick", False))
    n_steps, repeats, calls = (2000, 3, 50) if quick else (20000, 5, VECTOR_STEPS)
    try:
        _make_original().close()
        have_box2d = True
    except Exception:  # gymnasium raises DependencyNotInstalled without box2d
        have_box2d = False
    action = np.array(ACTION)
    runs: dict[Any, tuple[Any, int, int]] = (
        {"box2d": (_make_original, n_steps, 0)} if have_box2d else {})
    runs["ours"] = (LunarLander, n_steps, 0)
    for k in VECTOR_SIZES:   # (k = 1: fewer steps, each costs the vector's whole overhead)
        runs[k] = (functools.partial(LunarLanderVector, k), n_steps // (4 if k == 1 else 1),
                   calls)
    rates: dict[Any, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, (make, steps, at_least) in runs.items():
            rates[name].append(steps_per_second(make, action, steps, vector_steps=at_least))

    def median(name):
        return float(np.median(rates[name]))

    def ratio(name):
        if not have_box2d:
            return None
        return float(np.median(np.divide(rates[name], rates["box2d"])))

    result = {"steps": n_steps, "repeats": repeats, "ours": median("ours"),
              "box2d": median("box2d") if have_box2d else None, "ratio": ratio("ours"),
              "vector": {str(k): {"steps_per_s": median(k), "ratio": ratio(k)}
                         for k in sorted(VECTOR_SIZES)}}

    print(f"{'simulator':<40} {'steps/s':>10} {'x Box2D':>8}")
    rows: list[tuple[str, Any]] = [("pymunk lander (ours)", "ours")]
    rows += [(f"pymunk vector, k = {k} (per lander)", k) for k in sorted(VECTOR_SIZES)]
    rows += [("Box2D LunarLanderContinuous-v3", "box2d")] if have_box2d else []
    for label, name in rows:
        times = f"{ratio(name):>7.2f}x" if have_box2d else f"{'-':>8}"
        print(f"{label:<40} {median(name):>10.0f} {times}")
    if not have_box2d:
        print("Box2D original not installed (pip install box2d): no ratio")
    print(f"(medians of {repeats} rounds of {n_steps} lander steps, a vector's at least "
          f"{calls} calls; action {ACTION}, no rendering)")
    return result
