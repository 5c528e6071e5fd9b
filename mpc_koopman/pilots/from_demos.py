"""A pilot cloned from demonstrations, for a system the toolkit knows no heuristic for.

:class:`DemoPilot` is behaviour cloning by nearest neighbours: the input of a state is the
mean of the recorded inputs at the ``k`` recorded states nearest to it (distances in the
states' standard deviations; by default ``k = 1``, the nearest one's input: a mean over
neighbours from other episodes blurs the inputs, an engine fired in one and off in another
averaging into its dead zone). It needs no model of the system and reproduces a nonlinear
controller (a swing-up, a pumping law) wherever the demonstrations went; away from them it
repeats the nearest recorded behaviour. Like a heuristic pilot it is the core that the traits
(:class:`~mpc_koopman.pilots.Traits`: delay, noise, bursts, ...) then degrade, so the
synthetic participants of a study or a sweep fly the user's system too.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import as_array, check_scalar

__all__ = ["DemoPilot"]


class DemoPilot:
    """Nearest-neighbour behaviour cloning of recorded (state, input) pairs.

    Parameters
    ----------
    X : array_like, (n, nx)
        Recorded states.
    U : array_like, (n, nu)
        The inputs applied at them.
    k : int
        Neighbours averaged, >= 1 (capped at ``n``).
    u_min, u_max : array_like, (nu,), optional
        The input box the pilot's inputs are clipped to.

    Raises
    ------
    ArgumentError
        Fewer than one pair, non-finite data, a bad ``k``.
    DimensionError
        ``X`` and ``U`` of other row counts.
    """

    def __init__(self, X: np.ndarray, U: np.ndarray, k: int = 1,
                 u_min: np.ndarray | None = None, u_max: np.ndarray | None = None) -> None:
        X = as_array(X, "demonstration states", ndim=2)
        U = as_array(U, "demonstration inputs", shape=(len(X), None))
        if len(X) == 0:
            raise ArgumentError("a pilot from demonstrations needs at least one recorded step")
        self.k = min(int(check_scalar(k, "k", low=1, integer=True)), len(X))
        self.scale = np.where(X.std(axis=0) > 0, X.std(axis=0), 1.0)
        self.tree = cKDTree(X / self.scale)
        self.U = U
        self.nx, self.nu = X.shape[1], U.shape[1]
        self.u_min = np.full(self.nu, -np.inf) if u_min is None else np.asarray(u_min, float)
        self.u_max = np.full(self.nu, np.inf) if u_max is None else np.asarray(u_max, float)

    @classmethod
    def from_episodes(cls, episodes: Sequence[tuple[np.ndarray, np.ndarray]], k: int = 1,
                      u_min: np.ndarray | None = None,
                      u_max: np.ndarray | None = None) -> DemoPilot:
        """The pilot of episodes ``[(X, U), ...]`` (X (T+1, nx), U (T, nu)): each input with
        the state it was applied at."""
        if not episodes:
            raise ArgumentError("a pilot from demonstrations needs at least one episode")
        X = np.vstack([np.asarray(X)[: len(U)] for X, U in episodes])
        U = np.vstack([np.asarray(U) for _, U in episodes])
        return cls(X, U, k, u_min, u_max)

    def batch(self, X: np.ndarray) -> np.ndarray:
        """Inputs (m, nu) of states ``X`` (m, nx)."""
        X = np.asarray(X, dtype=float).reshape(-1, self.nx)
        _, idx = self.tree.query(X / self.scale, k=self.k)
        idx = np.asarray(idx).reshape(len(X), self.k)
        u: np.ndarray = np.clip(self.U[idx].mean(axis=1), self.u_min, self.u_max)
        return u

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The input (nu,) of state ``x`` (nx,)."""
        u: np.ndarray = self.batch(np.asarray(x, dtype=float)[None, :])[0]
        return u
