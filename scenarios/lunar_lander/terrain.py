"""The lander's terrain: a jagged line of CHUNKS points with a flat helipad in the middle."""

from __future__ import annotations

import numpy as np

from scenarios.lunar_lander.constants import CHUNKS, HELIPAD_Y, H, W

__all__ = ["clearance", "terrain"]


def terrain(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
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


def clearance(polygons: list[np.ndarray], xs: np.ndarray, ys: np.ndarray) -> float:
    """The least height of convex polygons above a terrain line; negative: that deep below.

    Exact for a piecewise-linear line: on each of its pieces the height above it is linear,
    so its least value over a polygon lies at a vertex of the polygon or where the polygon's
    lower edge passes over a corner of the line. Beyond ``xs[0]`` and ``xs[-1]`` the line
    keeps its end heights.

    Parameters
    ----------
    polygons : sequence of ndarray, each (n_vertices, 2)
        Vertices (m) in order around each polygon.
    xs, ys : ndarray, (n_points,)
        The terrain line, xs increasing.

    Returns
    -------
    float
        m.
    """
    low = np.inf
    for p in polygons:
        px, py = p[:, 0], p[:, 1]
        low = min(low, float(np.min(py - np.interp(px, xs, ys))))
        corner = (xs > px.min()) & (xs < px.max())
        if corner.any():
            # each edge a -> b spanning a corner's x gives a height there; the least is the
            # polygon's lower boundary
            ax, ay, bx, by = px, py, np.roll(px, -1), np.roll(py, -1)
            cx = xs[corner][:, None]
            spans = (np.minimum(ax, bx) <= cx) & (cx <= np.maximum(ax, bx)) & (ax != bx)
            with np.errstate(divide="ignore", invalid="ignore"):
                at = ay + (cx - ax) * (by - ay) / (bx - ax)
            bottom = np.where(spans, at, np.inf).min(axis=1)
            low = min(low, float(np.min(bottom - ys[corner])))
    return low
