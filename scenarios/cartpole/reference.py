"""A swing-up controller that knows the physics, for comparison only: energy shaping through
the analytic cart-pole, then an LQR catch (what a controller learned from data is measured
against in ``mpc-koopman bench swingup``).

Away from upright it asks for the cart acceleration of Spong's energy shaping,

    a = clip(k E theta_dot cos theta, +-a_max) - kx (x - goal) - kv x_dot,

(E the pole's energy relative to upright at rest: dE/dt = -m l a theta_dot cos theta, so the
first term raises E while E < 0 and brakes past it) and turns it into the force that gives
that acceleration under Florian's equations (collocated partial feedback linearisation):
with c = cos theta, s = sin theta, L(theta) = l (4/3 - m c^2 / M),

    x_ddot = T (1 + m l c^2 / (M L)) - m l g c s / (M L),   T = (F + m l theta_dot^2 s) / M,

solved for F. Within ``catch`` of upright the discrete LQR of the equations linearised at
upright (:func:`~scenarios.cartpole.pilot.linearised`) catches and holds the pole.
"""

from __future__ import annotations

import numpy as np

from mpc_koopman import lqr
from scenarios.cartpole.constants import (
    CART_MASS,
    FORCE_MAG,
    GRAVITY,
    POLE_HALF_LENGTH,
    POLE_MASS,
)
from scenarios.cartpole.pilot import linearised
from scenarios.cartpole.success import wrap

__all__ = ["EnergyShapingReference"]

_M = CART_MASS + POLE_MASS
_ML = POLE_MASS * POLE_HALF_LENGTH
_J = 4.0 / 3.0 * POLE_MASS * POLE_HALF_LENGTH**2


class EnergyShapingReference:
    """Energy shaping plus LQR catch from the analytic cart-pole (module docstring); a
    function of the state, vectorised: x (4,) -> u (1,), X (k, 4) -> U (k, 1), in [-1, 1].

    Parameters
    ----------
    goal : float
        The cart's goal position, m.
    k : float
        Energy gain, m/s^2 per (J rad/s).
    a_max : float
        Largest cart acceleration of the energy term, m/s^2.
    kx, kv : float
        Centring gains, 1/s^2 and 1/s.
    catch : float
        Angle from upright within which the LQR flies, rad.
    Q, R : array_like
        The catch's LQR weights (4, 4) and (1, 1), per unit input.
    """

    def __init__(self, goal: float = 0.0, k: float = 60.0, a_max: float = 7.0,
                 kx: float = 1.0, kv: float = 1.5, catch: float = 0.4,
                 Q: np.ndarray | None = None, R: np.ndarray | None = None) -> None:
        self.goal, self.k, self.a_max, self.kx, self.kv = float(goal), k, a_max, kx, kv
        self.catch = catch
        A, B = linearised()
        Q = np.diag([1.0, 1.0, 20.0, 2.0]) if Q is None else np.asarray(Q, dtype=float)
        R = np.array([[0.5]]) if R is None else np.asarray(R, dtype=float)
        self.K = lqr(A, B, Q, R)[0]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Input ``[u]`` for state ``x``: (1,) for x (4,), or (k, 1) for a batch (k, 4)."""
        x = np.asarray(x, dtype=float)
        px, v, th, w = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
        s, c = np.sin(th), np.cos(th)
        energy = 0.5 * _J * w * w + _ML * GRAVITY * (c - 1.0)
        a = np.clip(self.k * energy * w * c, -self.a_max, self.a_max)
        a = a - self.kx * (px - self.goal) - self.kv * v
        L = POLE_HALF_LENGTH * (4.0 / 3.0 - POLE_MASS * c * c / _M)
        T = (a + _ML * GRAVITY * c * s / (_M * L)) / (1.0 + _ML * c * c / (_M * L))
        swing = (_M * T - _ML * w * w * s) / FORCE_MAG
        e = np.stack([px - self.goal, v, wrap(th), w], axis=-1)
        catch = -(e @ self.K.T)[..., 0]
        near = np.abs(wrap(th)) < self.catch
        return np.clip(np.where(near, catch, swing), -1.0, 1.0)[..., None]

    def control(self, x: np.ndarray, x_ref: np.ndarray | None = None) -> np.ndarray:
        """The Controller protocol's call (``x_ref`` is not used: the goal is fixed)."""
        return self(x)

    batch = __call__
