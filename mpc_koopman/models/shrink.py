"""EDMD shrunk toward the linear model: a nonlinear basis whose nonlinear features pay a
ridge and whose constant and linear features do not.

EDMD's ``ridge`` weighs every coefficient alike, on features of any scale: on the lander
the constant and the positions' coefficients (the offset that carries gravity, the drift)
are shrunk as much as a quadratic's, so a ridge moves the model's rest point at the goal
before it tames the quadratic terms that diverge off the data. Here the state map of a
basis (whose first 1 + d features are [1, z], z = [x, u] of width d, as every basis' of
:mod:`~mpc_koopman.models.basis`) is fitted by

    min_K sum_t |x_{t+1} - K' psi(z_t)|^2 + ridge |K|^2 + weight sum_j s_j |K_j|^2

over the nonlinear features j > d only, s_j the mean square of feature j over the data:
the penalty on a feature weighs as much as ``weight`` transitions of it, whatever its
units. ``weight`` = 0 is the plain fit, and as it grows the nonlinear coefficients go to
zero and the model to the linear basis' least-squares fit (``inf``: that fit exactly), so
cross-validation over the weight (:mod:`~mpc_koopman.models.cv`) chooses how much of the
nonlinearity the data supports, between the two.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from mpc_koopman.core.validation import check_scalar
from mpc_koopman.models.edmd import KoopmanModel, check_episodes
from mpc_koopman.models.fit import fit_model

__all__ = ["fit_toward_linear", "SHRINK_WEIGHTS"]

#: The weights a study's per-fit choice tries (``StudyConfig.cv``), in transitions; the
#: linear basis (``inf``) is tried beside them.
SHRINK_WEIGHTS = (1.0, 10.0, 100.0, 1e3, 1e4)


def fit_toward_linear(episodes: Sequence[tuple[Any, Any]], basis: Any, weight: float,
                      ridge: float = 0.0, dt: float = 1.0) -> KoopmanModel:
    """The KoopmanModel of ``basis`` on [x, u] fitted on ``episodes`` (X (T+1, nx),
    U (T, nu)) with its nonlinear features shrunk by ``weight`` (module docstring; 0: the
    plain fit, ``inf``: the linear basis' fit) and every feature by ``ridge``; ``dt``
    seconds per step.

    Raises
    ------
    ArgumentError
        A negative or NaN ``weight``, and what :func:`~mpc_koopman.models.fit.fit_model`
        refuses (episodes, basis, ridge).
    """
    if not (isinstance(weight, (int, float)) and weight == math.inf):
        weight = float(check_scalar(weight, "weight", low=0.0))
    pairs, nx, nu = check_episodes(episodes)
    if weight == math.inf:
        return fit_model(pairs, "ltv", basis="linear", ridge=ridge, dt=dt)
    model = fit_model(pairs, "ltv", basis=basis, ridge=ridge, dt=dt)
    if weight == 0.0:
        return model
    d = nx + nu
    Z = np.vstack([np.hstack([X[:-1], U]) for X, U in pairs])
    Psi = model.basis.transform(Z)  # (every basis starts with [1, z]: models.basis)
    G = Psi.T @ Psi
    C = Psi.T @ np.vstack([X[1:] for X, _ in pairs])
    penalty = np.diag(G) / len(Z)  # (the mean square of each feature)
    penalty[: 1 + d] = 0.0
    # (the normal equations in the scale of each feature: the penalty of a large feature
    # and a small linear block's directions in one well-conditioned solve)
    scale = np.sqrt(np.where(np.diag(G) > 0, np.diag(G), 1.0))
    M = (G + ridge * np.eye(len(G)) + weight * np.diag(penalty)) / np.outer(scale, scale)
    W = np.linalg.lstsq(M, C / scale[:, None], rcond=1e-14)[0] / scale[:, None]
    K = model.K.copy()  # (the joint part is EDMD's; only the state map is shrunk)
    K[:, 1 : 1 + nx] = W
    return dataclasses.replace(model, K=K)
