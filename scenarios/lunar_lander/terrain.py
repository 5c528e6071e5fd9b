"""The lander's terrain: a jagged line of CHUNKS points with a flat helipad in the middle."""

import numpy as np

from .constants import CHUNKS, HELIPAD_Y, H, W

__all__ = ["terrain"]


def terrain(rng):
    """Draw a terrain line as the original does.

    ``CHUNKS + 1`` heights ~ U(0, H/2) are drawn, the five around the pad set to
    ``HELIPAD_Y``, then each point is the average ``0.33 (h[i-1] + h[i] + h[i+1])``; as in the
    original, point 0 averages in the last (extra) height through Python's ``h[-1]``, and the
    pad ends up at ``0.99 HELIPAD_Y``.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws ``CHUNKS + 1`` uniforms.

    Returns
    -------
    xs, ys : ndarray, (CHUNKS,)
        Points of the terrain line, m; xs run evenly from 0 to W.
    """
    h = rng.uniform(0.0, H / 2, size=CHUNKS + 1)
    mid = CHUNKS // 2
    h[mid - 2 : mid + 3] = HELIPAD_Y
    ys = 0.33 * (np.roll(h, 1)[:CHUNKS] + h[:CHUNKS] + h[1 : CHUNKS + 1])
    xs = np.linspace(0.0, W, CHUNKS)
    return xs, ys
