"""``mpc-koopman bench sim``: steps per second of the pymunk lander beside the Box2D original.

Both run in the same process, alternately, the way an agent drives them: ``env.step`` with a
fixed action (main engine at 0.57, side off), resetting on termination, no rendering. Ours is
the class itself; the original is ``gymnasium.make("LunarLanderContinuous-v3")`` (needs the
``box2d`` package). Reported: the median rate of several repeats, and their ratio.
"""

import time

import numpy as np

from .env import LunarLander

__all__ = ["run", "steps_per_second"]

ACTION = (0.57, 0.0)


def steps_per_second(make, n_steps, seed=1):
    """Rate of ``n_steps`` calls of ``env.step`` on ``make()``, resets included, steps/s."""
    env = make()
    env.reset(seed=seed)
    action = np.array(ACTION)
    start = time.perf_counter()
    for _ in range(n_steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    rate = n_steps / (time.perf_counter() - start)
    env.close()
    return rate


def _make_original():
    import gymnasium as gym

    return gym.make("LunarLanderContinuous-v3")


def run(args):
    """Measure and print the table; ``args.quick`` runs fewer and shorter repeats.

    Returns
    -------
    dict
        ``{"steps": int, "repeats": int, "ours": steps/s, "box2d": steps/s or None,
        "ratio": float or None}`` (medians over the repeats).
    """
    quick = bool(getattr(args, "quick", False))
    n_steps, repeats = (2000, 3) if quick else (20000, 5)
    try:
        _make_original().close()
        have_box2d = True
    except Exception:  # gymnasium raises DependencyNotInstalled without box2d
        have_box2d = False
    ours, theirs = [], []
    for _ in range(repeats):           # alternate, so both see the same machine load
        ours.append(steps_per_second(LunarLander, n_steps))
        if have_box2d:
            theirs.append(steps_per_second(_make_original, n_steps))
    result = {"steps": n_steps, "repeats": repeats, "ours": float(np.median(ours)),
              "box2d": float(np.median(theirs)) if theirs else None}
    result["ratio"] = result["ours"] / result["box2d"] if theirs else None

    print(f"{'simulator':<36} {'steps/s':>10}")
    print(f"{'pymunk lander (ours)':<36} {result['ours']:>10.0f}")
    if theirs:
        print(f"{'Box2D LunarLanderContinuous-v3':<36} {result['box2d']:>10.0f}")
        print(f"{'ratio ours / Box2D':<36} {result['ratio']:>10.2f}x")
    else:
        print("Box2D original not installed (pip install box2d): no ratio")
    print(f"(median of {repeats} repeats of {n_steps} steps, action {ACTION}, no rendering)")
    return result
