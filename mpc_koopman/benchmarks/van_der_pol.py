"""Korda and Mezic's forced Van der Pol oscillator (Automatica 2018), the analytic test
system of the lifted predictor: dx1 = 2 x2, dx2 = -0.8 x1 + 2 x2 - 10 x1^2 x2 + u, 0.01 s
steps (RK4), inputs in [-1, 1]."""

import numpy as np

__all__ = ["DT", "step", "episodes", "square_wave"]

DT = 0.01


def _f(X, U):
    x1, x2 = X[..., 0], X[..., 1]
    return np.stack([2.0 * x2, -0.8 * x1 + 2.0 * x2 - 10.0 * x1**2 * x2 + U[..., 0]], axis=-1)


def step(X, U):
    """One RK4 step of states X (..., 2) under inputs U (..., 1)."""
    k1 = _f(X, U)
    k2 = _f(X + DT / 2 * k1, U)
    k3 = _f(X + DT / 2 * k2, U)
    k4 = _f(X + DT * k3, U)
    return X + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def episodes(n=1000, T=200, seed=0, U=None):
    """``n`` episodes [(X (T+1, 2), U (T, 1))] from starts uniform in [-1, 1]^2 under random
    inputs uniform in [-1, 1] (or the given U (n, T, 1)), simulated together."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n, 2))
    U = rng.uniform(-1.0, 1.0, (n, T, 1)) if U is None else np.asarray(U, dtype=float)
    X = [x]
    for t in range(U.shape[1]):
        x = step(x, U[:, t])
        X.append(x)
    X = np.stack(X, axis=1)
    return [(X[i], U[i]) for i in range(n)]


def square_wave(T, period=30, amplitude=1.0):
    """Inputs (T, 1) of a square wave of ``period`` steps."""
    return amplitude * np.where((np.arange(T) // (period // 2)) % 2 == 0, 1.0, -1.0)[:, None]
