"""Engine rules of the lander: dead zones and the power each input gives.

The main engine fires only for ``u_main > 0``, at 50 % to 100 % power; the side engines fire
only for ``|u_rot| > 0.5``, on the side ``sign(u_rot)``, at 50 % to 100 % power. Inputs are
clipped to [-1, 1] first, as the original does.
"""

from .constants import MAIN_DEAD_HIGH, SIDE_DEAD

__all__ = ["main_power", "side_power"]


def main_power(u_main):
    """Main engine power for a main input.

    Parameters
    ----------
    u_main : float
        Main input; values outside [-1, 1] are clipped.

    Returns
    -------
    float
        0 for ``u_main <= 0`` (the dead zone), else ``(min(u_main, 1) + 1) / 2`` in (0.5, 1].
    """
    if u_main > MAIN_DEAD_HIGH:
        return (min(u_main, 1.0) + 1.0) * 0.5
    return 0.0


def side_power(u_rot):
    """Signed side engine power for a rotation input.

    Parameters
    ----------
    u_rot : float
        Rotation input; values outside [-1, 1] are clipped.

    Returns
    -------
    float
        0 for ``|u_rot| <= 0.5`` (the dead zone), else ``sign(u_rot) * min(|u_rot|, 1)``: the
        sign picks the engine (+1 turns the lander clockwise and pushes it to +x), the
        magnitude in (0.5, 1] is the power.
    """
    if u_rot > SIDE_DEAD:
        return min(u_rot, 1.0)
    if u_rot < -SIDE_DEAD:
        return max(u_rot, -1.0)
    return 0.0
