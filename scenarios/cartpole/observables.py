"""The swing-up's cost on observables for the nonlinear MPC
(:class:`~mpc_koopman.control.mpc.ltv.ObservableCost`): what a controller of the learned
model weighs to pump energy into the pole far from upright and to catch it near.

The observables of a state [x, x_dot, theta, theta_dot] are

    g(x) = [x, x_dot, 1 - cos theta, sin theta, theta_dot, e]

with e = E / (m g l) the pole's energy relative to upright at rest, E = J theta_dot^2 / 2 +
m g l (cos theta - 1) (J = 4/3 m l^2 about the pivot): 0 upright at rest, -2 hanging at
rest. All are smooth on the circle, so a turn more or less of theta costs nothing. Weighing
e (towards 0) asks for the energy of the upright, which is what the energy-pumping pilots
do; 1 - cos theta and sin theta ask for the angle; the cart's terms keep it near the goal.
"""

from __future__ import annotations

import numpy as np

from mpc_koopman.control.mpc.ltv import ObservableCost
from scenarios.cartpole.constants import GRAVITY, POLE_HALF_LENGTH

__all__ = ["NAMES", "features", "jacobian", "swing_up_cost", "WEIGHTS"]

#: The observables' names, in order.
NAMES = ("x", "x_dot", "1-cos", "sin", "theta_dot", "energy")
# J theta_dot^2 / 2 / (m g l) = (2/3) (l / g) theta_dot^2
_E_RATE = 2.0 * POLE_HALF_LENGTH / (3.0 * GRAVITY)

#: The default weights of :func:`swing_up_cost` (per observable, of the squared deviations
#: from the goal's observables).
WEIGHTS = (0.5, 0.05, 2.0, 0.5, 0.02, 4.0)


def features(X: np.ndarray) -> np.ndarray:
    """g (n, 6) of states X (n, 4) (module docstring)."""
    x, v, th, w = X[:, 0], X[:, 1], X[:, 2], X[:, 3]
    c = np.cos(th)
    return np.stack([x, v, 1.0 - c, np.sin(th), w, _E_RATE * w * w + c - 1.0], axis=1)


def jacobian(X: np.ndarray) -> np.ndarray:
    """dg/dx (n, 6, 4) of states X (n, 4)."""
    n = len(X)
    th, w = X[:, 2], X[:, 3]
    s, c = np.sin(th), np.cos(th)
    J = np.zeros((n, 6, 4))
    J[:, 0, 0] = J[:, 1, 1] = J[:, 4, 3] = 1.0
    J[:, 2, 2], J[:, 3, 2] = s, c
    J[:, 5, 2], J[:, 5, 3] = -s, 2.0 * _E_RATE * w
    return J


def swing_up_cost(weights: tuple[float, ...] = WEIGHTS,
                  terminal: float = 1.0) -> ObservableCost:
    """The swing-up's :class:`ObservableCost`: diagonal ``weights`` (6,) on the observables
    of :data:`NAMES`, the last state's ``terminal`` times them."""
    W = np.diag(np.asarray(weights, dtype=float))
    return ObservableCost(features, jacobian, W, terminal * W, NAMES)
