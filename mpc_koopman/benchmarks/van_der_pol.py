"""Korda and Mezic's forced Van der Pol oscillator (Automatica 2018), the analytic test
system of the lifted predictor: dx1 = 2 x2, dx2 = -0.8 x1 + 2 x2 - 10 x1^2 x2 + u, 0.01 s
steps (RK4 with the input held over the step), inputs in [-1, 1].

Their script (``VanDerPol.m`` of github.com/MilanKorda/KoopmanMPC) also fixes the test: a
3 s open-loop prediction from x0 = (0.5, 0.5) (:data:`KM_X0`) under the square wave
u_i = (-1)^round(i / 30) (:func:`square_wave`). Its RK4 takes the fourth stage from the
first (``k4 = f(x + dt k1)``, a slip of theirs); :func:`step` is the classical RK4, which
differs from theirs too little on the training trajectories to change the comparison
(docs/models.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["DT", "KM_X0", "step", "simulate", "episodes", "square_wave"]

DT = 0.01
#: The initial state of Korda and Mezic's prediction figure.
KM_X0 = (0.5, 0.5)


def _f(X: np.ndarray, U: np.ndarray) -> np.ndarray:
    x1, x2 = X[..., 0], X[..., 1]
    return np.stack([2.0 * x2, -0.8 * x1 + 2.0 * x2 - 10.0 * x1**2 * x2 + U[..., 0]], axis=-1)


def step(X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """One RK4 step of states X (..., 2) under inputs U (..., 1)."""
    k1 = _f(X, U)
    k2 = _f(X + DT / 2 * k1, U)
    k3 = _f(X + DT / 2 * k2, U)
    k4 = _f(X + DT * k3, U)
    result: np.ndarray = X + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return result


def simulate(x0: ArrayLike, U: ArrayLike) -> np.ndarray:
    """States (n, T+1, 2) from starts x0 (n, 2) under inputs U (n, T, 1), together."""
    x, inputs = np.asarray(x0, dtype=float), np.asarray(U, dtype=float)
    X = [x]
    for t in range(inputs.shape[1]):
        x = step(x, inputs[:, t])
        X.append(x)
    return np.stack(X, axis=1)


def episodes(
    n: int = 1000, T: int = 200, seed: int = 0, U: ArrayLike | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` episodes [(X (T+1, 2), U (T, 1))] from starts uniform in [-1, 1]^2 under random
    inputs uniform in [-1, 1] (or the given U (n, T, 1)), simulated together."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n, 2))
    inputs = rng.uniform(-1.0, 1.0, (n, T, 1)) if U is None else np.asarray(U, dtype=float)
    X = simulate(x, inputs)
    return [(X[i], inputs[i]) for i in range(n)]


def square_wave(T: int, half_period: int = 30, amplitude: float = 1.0) -> np.ndarray:
    """Korda and Mezic's test input (T, 1): u_i = amplitude (-1)^round(i / half_period),
    with MATLAB's round (halves away from zero). At the default, +amplitude for steps 0-14,
    then the sign flips every 30 steps (0.3 s): a period of 0.6 s."""
    i = np.arange(T)
    return amplitude * np.where(np.floor(i / half_period + 0.5) % 2 == 0, 1.0, -1.0)[:, None]
