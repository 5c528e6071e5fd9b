"""``mpc-koopman bench sim``: steps per second of the pymunk lander beside the Box2D original.

Both run in the same process, alternately, the way an agent drives them: ``env.step`` with a
fixed action (main engine at 0.57, side off), resetting on termination, no rendering. Ours is
the class itself; the original is ``gymnasium.make("LunarLanderContinuous-v3")`` (needs the
``box2d`` package). Reported: the median rate of several repeats, and their ratio.
"""

import numpy as np

from ..rates import alternating_rates
from .env import LunarLander

__all__ = ["run"]

ACTION = (0.57, 0.0)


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
    runs = [(LunarLander, np.array(ACTION))] + ([(_make_original, np.array(ACTION))]
                                                 if have_box2d else [])
    ours, *theirs = alternating_rates(runs, n_steps, repeats)
    result = {"steps": n_steps, "repeats": repeats, "ours": ours,
              "box2d": theirs[0] if theirs else None}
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
