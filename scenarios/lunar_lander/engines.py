"""Engine rules of the lander: dead zones and the power each input gives.

The main engine fires only for ``u_main > 0``, at 50 % to 100 % power; the side engines fire
only for ``|u_rot| > 0.5``, on the side ``sign(u_rot)``, at 50 % to 100 % power. Inputs are
clipped to [-1, 1] first, as the original does.
"""

from __future__ import annotations

import numpy as np

from scenarios.lunar_lander.constants import MAIN_DEAD_HIGH, SIDE_DEAD

__all__ = ["engine_powers", "main_power", "side_power"]


def main_power(u_main: float) -> float:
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


def side_power(u_rot: float) -> float:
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



def engine_powers(actions: np.ndarray) -> np.ndarray:
    """:func:`main_power` and :func:`side_power` of rows of actions, the same values to the
    bit.

    Parameters
    ----------
    actions : ndarray, (n, 2)
        ``[u_main, u_rot]`` per row, finite.

    Returns
    -------
    ndarray, (2, n)
        Main powers (row 0) and signed side powers (row 1).
    """
    u = actions.T
    # (min(u, 1) + 1) / 2 = min(u, 1) / 2 + 1 / 2 to the bit (halving is exact), and the
    # side power is its clipped input
    on = (u > _DEAD_HIGH) | (u < _DEAD_LOW)
    return np.where(on, np.minimum(np.maximum(u, -1.0), 1.0) * _SLOPE + _OFFSET, 0.0)


_DEAD_HIGH = np.array([[MAIN_DEAD_HIGH], [SIDE_DEAD]])     # on above ...
_DEAD_LOW = np.array([[-np.inf], [-SIDE_DEAD]])            # ... or below
_SLOPE, _OFFSET = np.array([[0.5], [1.0]]), np.array([[0.5], [0.0]])
