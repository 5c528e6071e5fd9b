"""Heuristic pilots of the cart-pole's two tasks: an LQR-like balance that carries the cart to
its goal, and an energy-based swing-up that hands over to that balance near upright.

Both are functions of the state alone (no memory), vectorised over a batch of states
(k, 4) -> (k, 1), as the synthetic participants fly many trials at once
(:class:`mpc_koopman.pilots.Squad`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from mpc_koopman import lqr
from scenarios.cartpole.constants import (
    CART_MASS,
    DT,
    FORCE_MAG,
    GOAL_X,
    GRAVITY,
    POLE_HALF_LENGTH,
    POLE_MASS,
)
from scenarios.cartpole.success import wrap

__all__ = ["BalancePilot", "SwingUpPilot", "linearised"]

_M = CART_MASS + POLE_MASS
_ML = POLE_MASS * POLE_HALF_LENGTH
# The pole's moment about the pivot, 4/3 m l^2 (a rod pinned at its end).
_J = 4.0 / 3.0 * POLE_MASS * POLE_HALF_LENGTH**2


def linearised(dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Florian's cart-pole equations linearised at upright and rest, held input over ``dt``.

    With ``L = l (4/3 - m / M)``: ``theta_ddot = (g theta - F / M) / L`` and
    ``x_ddot = F / M - (m l / M) theta_ddot``.

    Returns
    -------
    A : ndarray, (4, 4)
    B : ndarray, (4, 1)
        Per unit input (``FORCE_MAG`` newtons); ``x(t + dt) = A x(t) + B u(t)`` about
        ``[x_goal, 0, 0, 0]``.
    """
    L = POLE_HALF_LENGTH * (4.0 / 3.0 - POLE_MASS / _M)
    Ac = np.zeros((4, 4))
    Ac[0, 1] = Ac[2, 3] = 1.0
    Ac[3, 2] = GRAVITY / L
    Ac[1, 2] = -_ML / _M * GRAVITY / L
    Bc = np.zeros((4, 1))
    Bc[3, 0] = -1.0 / (_M * L)
    Bc[1, 0] = 1.0 / _M + _ML / (_M**2 * L)
    # exact discretisation with the input held: expm of [[Ac, Bc], [0, 0]] dt
    E = scipy.linalg.expm(np.block([[Ac, Bc * FORCE_MAG], [np.zeros((1, 5))]]) * dt)
    return E[:4, :4], E[:4, 4:]


class BalancePilot:
    """LQR-like balance: state feedback to ``[goal, 0, 0, 0]`` with the position error capped.

    ``u = clip(-K [clip(x - goal, -reach, reach), x_dot, wrap(theta), theta_dot], -1, 1)``,
    ``K`` the discrete LQR gain of :func:`linearised` for ``Q = diag(q)``, ``R = r``. The cap
    ``reach`` keeps a far goal from tipping the pole past the balance task's 12 degrees: the
    cart travels toward it at the pace of a goal ``reach`` away.

    Parameters
    ----------
    goal : float
        The cart's goal position, m.
    reach : float
        Largest position error the law sees, m.
    q : tuple of float, (4,)
        State weights of the gain.
    r : float
        Input weight of the gain.

    Examples
    --------
    >>> BalancePilot()(np.array([0.0, 0.0, 0.02, 0.0])).shape
    (1,)
    """

    def __init__(self, goal: float = GOAL_X, reach: float = 0.5,
                 q: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
                 r: float = 10.0) -> None:
        self.goal, self.reach = float(goal), float(reach)
        A, B = linearised()
        self.K = lqr(A, B, np.diag(q), np.array([[r]]))[0][0]   # (4,)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Input ``[u]`` for state ``x``: (1,) for x (4,), or (k, 1) for a batch (k, 4)."""
        x = np.asarray(x, dtype=float)
        K = self.K
        e = np.minimum(np.maximum(x[..., 0] - self.goal, -self.reach), self.reach)
        u = -(K[0] * e + K[1] * x[..., 1] + K[2] * wrap(x[..., 2]) + K[3] * x[..., 3])
        return np.minimum(np.maximum(u, -1.0), 1.0)[..., None]

    batch = __call__  # the synthetic participants' vectorised entry point


class SwingUpPilot:
    """Energy-based swing-up (Astrom & Furuta), then the :class:`BalancePilot` catch.

    Away from upright (``|wrap(theta)| >= catch``) the cart is pushed to bring the pole's
    energy ``E = J theta_dot^2 / 2 + m g l (cos theta - 1)`` (0 upright at rest, ``J`` its
    moment about the pivot) to 0: ``dE/dt = -m l x_ddot theta_dot cos theta``, so
    ``k E theta_dot cos theta``, capped at ``+-pump``, pumps while ``E < 0`` and brakes past
    it; a weak spring ``-kx (x - goal) - kv x_dot`` added to it keeps the cart near the goal.
    Within ``catch`` of upright the balance law takes over.

    Parameters
    ----------
    goal : float
        The cart's goal position, m.
    catch : float
        Angle from upright within which the balance law flies, rad.
    k : float
        Energy gain, per (J rad/s).
    pump : float
        Largest input of the energy term.
    kx, kv : float
        Centring gains, per m and per m/s.

    Examples
    --------
    >>> SwingUpPilot()(np.array([0.0, 0.0, 3.1, 0.1])).shape
    (1,)
    """

    def __init__(self, goal: float = 0.0, catch: float = 0.5, k: float = 5.0, pump: float = 0.8,
                 kx: float = 0.5, kv: float = 0.3) -> None:
        self.goal, self.catch, self.k, self.pump = float(goal), catch, k, pump
        self.kx, self.kv = kx, kv
        self.balance = BalancePilot(goal)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Input ``[u]`` for state ``x``: (1,) for x (4,), or (k, 1) for a batch (k, 4)."""
        x = np.asarray(x, dtype=float)
        px, v, w = x[..., 0], x[..., 1], x[..., 3]
        c = np.cos(x[..., 2])
        energy = 0.5 * _J * w * w + _ML * GRAVITY * (c - 1.0)
        pump = np.minimum(np.maximum(self.k * energy * w * c, -self.pump), self.pump)
        pump = pump - self.kx * (px - self.goal) - self.kv * v
        pump = np.minimum(np.maximum(pump, -1.0), 1.0)[..., None]
        near = (np.abs(wrap(x[..., 2])) < self.catch)[..., None]
        return np.where(near, self.balance(x), pump)

    batch = __call__
