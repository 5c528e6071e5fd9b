"""Extended Dynamic Mode Decomposition on the joint state z = [x, u].

For each episode (X, U) with X (T+1, nx) and U (T, nu), the lifted pairs are
psi(z_t) -> psi(z_{t+1}), z_t = [x_t, u_t], taken inside the episode only. The operator K
(m, m) solves the least-squares problem  min_K sum_t ||psi(z_{t+1}) - K^T psi(z_t)||^2
(+ ridge ||K||^2), i.e. K = (G + ridge I)^-1 A_ with G = sum psi_t^T psi_t and
A_ = sum psi_t^T psi_{t+1}, accumulated chunk by chunk so the lifted data set is never held
whole.

Every basis lifts to [1, z, ...], so the state columns of K (features 1..nx) give the state
model x_{t+1} = K_x^T psi(x_t, u_t). Those columns are fitted on every transition
x_t, u_t -> x_{t+1} (T per episode); the other columns need z_{t+1}, whose input u_{t+1} is
unknown for the last step, so they use the T-1 pairs that have one. Column by column this is
the least-squares solution on all the data there is.
"""

import copy
import hashlib
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ._validation import check_scalar
from .basis import Basis
from .errors import ArgumentError, DimensionError, NotFittedError, RankDeficiencyWarning
from .linear_model import LinearModel

__all__ = ["EDMD", "KoopmanModel", "check_episodes", "episodes_digest"]

#: Rows lifted at a time: 4096 rows of 165 features is 5 MB.
CHUNK_ROWS = 4096
#: Rows of the data sample used to fit data-dependent bases (RBF centres).
FIT_SAMPLE_ROWS = 20000


def check_episodes(episodes):
    """Validate a list of (X, U) episodes; return them as float arrays and (nx, nu).

    Raises
    ------
    ValueError (ArgumentError or DimensionError)
        With the episode index, the argument and, for non-finite data, the row.
    """
    if isinstance(episodes, tuple) and len(episodes) == 2 and np.ndim(episodes[0]) == 2:
        raise ArgumentError("episodes must be a list of (X, U) pairs; wrap a single one in [..]")
    try:
        episodes = list(episodes)
    except TypeError as exc:
        raise ArgumentError("episodes must be a list of (X, U) pairs") from exc
    if not episodes:
        raise ArgumentError("episodes is empty")
    out, nx, nu = [], None, None
    for k, ep in enumerate(episodes):
        try:
            X, U = ep
        except (TypeError, ValueError) as exc:
            raise ArgumentError(f"episodes[{k}] must be a pair (X, U)") from exc
        X, U = np.asarray(X, dtype=float), np.asarray(U, dtype=float)
        if X.ndim != 2 or U.ndim != 2:
            raise DimensionError(
                f"episodes[{k}]: X must be (T+1, nx) and U (T, nu), got {X.shape} and {U.shape}"
            )
        if X.shape[0] != U.shape[0] + 1:
            raise DimensionError(
                f"episodes[{k}]: X must have one row more than U (X[t+1] follows X[t], U[t]), "
                f"got {X.shape[0]} rows of X and {U.shape[0]} of U"
            )
        if U.shape[0] < 1:
            raise DimensionError(f"episodes[{k}]: needs at least one transition, U has 0 rows")
        if nx is None:
            nx, nu = X.shape[1], U.shape[1]
        elif (X.shape[1], U.shape[1]) != (nx, nu):
            raise DimensionError(
                f"episodes[{k}]: widths (nx, nu) = {(X.shape[1], U.shape[1])} differ from "
                f"episode 0's {(nx, nu)}"
            )
        for name, M in (("X", X), ("U", U)):
            bad = ~np.isfinite(M)
            if bad.any():
                row, col = np.argwhere(bad)[0]
                raise ArgumentError(
                    f"episodes[{k}]: {name} has a non-finite value {M[row, col]} at row {row}, "
                    f"column {col}"
                )
        out.append((X, U))
    return out, nx, nu


def episodes_digest(episodes):
    """SHA-256 of the episodes' shapes and bytes (a fingerprint of the training data)."""
    h = hashlib.sha256()
    for X, U in episodes:
        for M in (X, U):
            M = np.ascontiguousarray(M, dtype=float)
            h.update(str(M.shape).encode())
            h.update(M.tobytes())
    return h.hexdigest()


class _Normal:
    """Sufficient statistics of a least-squares problem: G = sum phi phi^T, C = sum phi y^T."""

    def __init__(self, m, p):
        self.G = np.zeros((m, m))
        self.C = np.zeros((m, p))
        self.n = 0

    def add(self, Phi, Y):
        self.last_gram = Phi.T @ Phi  # kept: the joint statistics reuse it
        self.G += self.last_gram
        self.C += Phi.T @ Y
        self.n += Phi.shape[0]


class _RLS:
    """Recursive least squares in block (Woodbury) form: W = (G + ridge I)^-1 C, P = its inverse.

    Each update with rows Phi (n, m) and targets Y (n, p) gives exactly the batch solution on
    all rows seen so far (up to round-off).
    """

    def __init__(self, P, W):
        self.P, self.W = P, W

    def update(self, Phi, Y):
        PPhiT = self.P @ Phi.T
        S = np.eye(Phi.shape[0]) + Phi @ PPhiT
        gain = scipy.linalg.solve(S, PPhiT.T, assume_a="pos").T  # (m, n)
        self.W = self.W + gain @ (Y - Phi @ self.W)
        self.P = self.P - gain @ PPhiT.T
        self.P = 0.5 * (self.P + self.P.T)


class EDMD:
    """EDMD estimator of a Koopman operator on z = [x, u].

    Parameters
    ----------
    basis : Basis or str
        Lifting functions (an instance or a spec such as ``"poly:degree=2"``).
    ridge : float
        Tikhonov weight (>= 0) added to G. 0 gives the plain least-squares solution; when the
        data are rank deficient it is the minimum-norm one and a
        :class:`~mpc_koopman.errors.RankDeficiencyWarning` is issued.
    dt : float
        Seconds per step of the data; carried into the linear model.
    rcond : float
        Relative eigenvalue threshold below which G counts as rank deficient.

    Examples
    --------
    >>> import numpy as np
    >>> from mpc_koopman import EDMD, basis
    >>> X = np.cumsum(np.ones((11, 1)), axis=0); U = np.zeros((10, 1))
    >>> model = EDMD(basis.Linear()).fit([(X, U)])
    >>> float(model.predict([3.0], [0.0])[0])
    4.0
    """

    def __init__(self, basis="linear", ridge=0.0, dt=1.0, rcond=1e-12):
        self.basis = basis
        self.ridge = ridge
        self.dt = dt
        self.rcond = rcond
        self._rls = None

    def _lifted_pairs(self, episodes, basis, nx):
        """Yield (Psi_t, X_next, Psi_next) chunks: rows t of an episode, X_{t+1}, psi_{t+1}.

        ``Psi_next`` has one row fewer than ``Psi_t`` in the chunk that holds an episode's
        last transition (no successor input there).
        """
        for X, U in episodes:
            T = U.shape[0]
            Z = np.hstack([X[:-1], U])
            for s in range(0, T, CHUNK_ROWS):
                e = min(s + CHUNK_ROWS, T)
                Psi = basis.transform(Z[s : min(e + 1, T)])  # one extra row: the successor
                yield Psi[: e - s], X[s + 1 : e + 1], Psi[1:]

    def _prepare(self, episodes):
        check_scalar(self.ridge, "ridge", low=0.0)
        check_scalar(self.dt, "dt", low=0.0, low_inclusive=False)
        episodes, nx, nu = check_episodes(episodes)
        basis = self.basis
        if isinstance(basis, str):
            from .basis import get

            basis = get(basis)
        if not isinstance(basis, Basis):
            raise TypeError(f"basis must be a Basis or a spec string, got {type(basis).__name__}")
        return episodes, nx, nu, basis

    def fit(self, episodes):
        """Fit the operator on a list of episodes ``[(X, U), ...]``; returns a KoopmanModel.

        Parameters
        ----------
        episodes : list of (X, U)
            X (T+1, nx) states, U (T, nu) inputs; x(t), u(t) -> x(t+1) inside each episode.

        Raises
        ------
        ValueError
            Bad data (names the episode, the argument and the row), a negative ridge, or fewer
            transitions than lifted features. Nothing half-fitted is kept.
        """
        episodes, nx, nu, basis = self._prepare(episodes)
        basis = copy.deepcopy(basis)
        basis.fit(_sample_rows(episodes, FIT_SAMPLE_ROWS))
        m = basis.n_features
        n_pairs = sum(U.shape[0] for _, U in episodes)
        if n_pairs < m:
            raise ArgumentError(
                f"episodes hold {n_pairs} transitions, fewer than the basis' {m} features; "
                "record more data or choose a smaller basis"
            )
        state = _Normal(m, nx)  # targets x_{t+1}, every transition
        joint = _Normal(m, m)  # targets psi(z_{t+1}), transitions that have a successor
        z_sum = np.zeros(nx + nu)
        for Psi, Xn, Psin in self._lifted_pairs(episodes, basis, nx):
            state.add(Psi, Xn)
            # The joint rows are the state rows less an episode's last one: reuse G.
            joint.G += state.last_gram
            if len(Psin) < len(Psi):
                joint.G -= np.outer(Psi[-1], Psi[-1])
            joint.C += Psi[: len(Psin)].T @ Psin
            joint.n += len(Psin)
            z_sum += Psi[:, 1 : 1 + nx + nu].sum(0)
        W_state = self._solve(state, "state")
        W_joint = self._solve(joint, "joint") if joint.n else np.zeros((m, m))
        K = W_joint.copy()
        K[:, 1 : 1 + nx] = W_state
        self._stats = (state, joint)
        self._rls = None
        self._model = KoopmanModel(
            basis=basis,
            K=K,
            nx=nx,
            nu=nu,
            dt=float(self.dt),
            z_mean=z_sum / n_pairs,
            n_samples=n_pairs,
            data_digest=episodes_digest(episodes),
        )
        return self._model

    def _solve(self, normal, what):
        G = normal.G + self.ridge * np.eye(len(normal.G))
        eig = np.linalg.eigvalsh(G)
        if eig[0] > self.rcond * max(eig[-1], 1e-300):
            return scipy.linalg.solve(G, normal.C, assume_a="pos")
        warnings.warn(
            f"the lifted data are rank deficient ({what} part: smallest/largest eigenvalue of "
            f"G = {eig[0]:.2e}/{eig[-1]:.2e}); using the minimum-norm least-squares solution. "
            "Richer data (varied inputs, several starts) or ridge > 0 make it unique.",
            RankDeficiencyWarning,
            stacklevel=3,
        )
        return scipy.linalg.lstsq(G, normal.C, cond=self.rcond)[0]

    def partial_fit(self, episodes):
        """Add episodes by recursive least squares; returns the updated KoopmanModel.

        After ``fit(a)`` then ``partial_fit(b)`` the operator equals ``fit(a + b)`` (up to
        round-off). A first call without a prior ``fit`` with ``ridge > 0`` starts the
        recursion from P = I / ridge, which equals the ridge batch fit; with ``ridge == 0`` a
        first call is a batch fit.
        """
        if self._rls is None and not hasattr(self, "_model"):
            if self.ridge > 0:
                return self._start_recursion(episodes)
            return self.fit(episodes)
        model = self._model
        episodes, nx, nu, _ = self._prepare(episodes)
        if (nx, nu) != (model.nx, model.nu):
            raise DimensionError(
                f"episodes have (nx, nu) = {(nx, nu)}, the model {(model.nx, model.nu)}"
            )
        if self._rls is None:
            self._init_rls_from_stats()
        return self._rls_step(episodes)

    def _start_recursion(self, episodes):
        episodes, nx, nu, basis = self._prepare(episodes)
        basis = copy.deepcopy(basis).fit(_sample_rows(episodes, FIT_SAMPLE_ROWS))
        m = basis.n_features
        P = np.eye(m) / self.ridge
        self._rls = (_RLS(P.copy(), np.zeros((m, nx))), _RLS(P.copy(), np.zeros((m, m))))
        self._model = KoopmanModel(
            basis=basis,
            K=np.zeros((m, m)),
            nx=nx,
            nu=nu,
            dt=float(self.dt),
            z_mean=np.zeros(nx + nu),
            n_samples=0,
            data_digest=None,
        )
        self._digest = hashlib.sha256()
        return self._rls_step(episodes)

    def _init_rls_from_stats(self):
        for normal in self._stats:
            G = normal.G + self.ridge * np.eye(len(normal.G))
            if np.linalg.eigvalsh(G)[0] <= self.rcond * np.linalg.eigvalsh(G)[-1]:
                raise ArgumentError(
                    "cannot start recursive least squares: the data so far are rank deficient; "
                    "fit on richer data first or use ridge > 0"
                )
        state, joint = self._stats
        m = len(state.G)
        self._rls = tuple(
            _RLS(np.linalg.inv(n.G + self.ridge * np.eye(m)), w)
            for n, w in ((state, self._model.K[:, 1 : 1 + self._model.nx]), (joint, self._model.K))
        )
        self._digest = hashlib.sha256(self._model.data_digest.encode())

    def _rls_step(self, episodes):
        model = self._model
        state_rls, joint_rls = self._rls
        z_sum = model.z_mean * model.n_samples
        n = model.n_samples
        for Psi, Xn, Psin in self._lifted_pairs(episodes, model.basis, model.nx):
            for s in range(0, len(Psi), 256):  # keep the Woodbury system small
                state_rls.update(Psi[s : s + 256], Xn[s : s + 256])
                if s < len(Psin):
                    joint_rls.update(Psi[s : min(s + 256, len(Psin))], Psin[s : s + 256])
            z_sum += Psi[:, 1 : 1 + model.nx + model.nu].sum(0)
            n += len(Psi)
        self._digest.update(episodes_digest(episodes).encode())
        K = joint_rls.W.copy()
        K[:, 1 : 1 + model.nx] = state_rls.W
        self._model = KoopmanModel(
            basis=model.basis,
            K=K,
            nx=model.nx,
            nu=model.nu,
            dt=model.dt,
            z_mean=z_sum / n,
            n_samples=n,
            data_digest=self._digest.hexdigest(),
        )
        return self._model


def _sample_rows(episodes, n_max):
    """Up to ``n_max`` rows of z = [x, u] spread evenly over the episodes (for Basis.fit)."""
    total = sum(U.shape[0] for _, U in episodes)
    step = max(1, total // n_max)
    return np.vstack([np.hstack([X[:-1:step], U[::step]]) for X, U in episodes])


@dataclass(eq=False)
class KoopmanModel:
    """A fitted Koopman operator on z = [x, u].

    Attributes
    ----------
    basis : Basis
        The fitted lifting functions, psi(z) (m,).
    K : ndarray, (m, m)
        psi(z_{t+1}) ~ K^T psi(z_t); columns 1..nx give the state x_{t+1}.
    nx, nu : int
    dt : float
        Seconds per step.
    z_mean : ndarray, (nx + nu,)
        Mean of the training z (the default linearisation point).
    n_samples : int
        Number of transitions fitted.
    data_digest : str
        SHA-256 of the training episodes.
    """

    basis: Basis
    K: np.ndarray
    nx: int
    nu: int
    dt: float
    z_mean: np.ndarray
    n_samples: int
    data_digest: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def K_state(self):
        """(m, nx): x_{t+1} = K_state^T psi(x_t, u_t)."""
        return self.K[:, 1 : 1 + self.nx]

    def predict(self, x, u):
        """Next state from ``x`` (nx,) or (n, nx) and ``u`` (nu,) or (n, nu)."""
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        single = x.ndim == 1
        x, u = np.atleast_2d(x), np.atleast_2d(u)
        if x.shape[1] != self.nx or u.shape[1] != self.nu or len(x) != len(u):
            raise DimensionError(
                f"x must be (n, {self.nx}) and u (n, {self.nu}), got {x.shape} and {u.shape}"
            )
        out = self.basis.transform(np.hstack([x, u])) @ self.K_state
        return out[0] if single else out

    def rollout(self, x0, U):
        """Simulate from ``x0`` (nx,) under inputs ``U`` (T, nu); returns X (T+1, nx)."""
        U = np.asarray(U, dtype=float)
        if U.ndim != 2 or U.shape[1] != self.nu:
            raise DimensionError(f"U must have shape (T, {self.nu}), got {U.shape}")
        X = np.empty((len(U) + 1, self.nx))
        X[0] = x0
        for t, u in enumerate(U):
            X[t + 1] = self.predict(X[t], u)
        return X

    def linearize(self, x0=None, u0=None):
        """Affine model x+ = A x + B u + c, exact for the linear basis, tangent otherwise.

        A = K_x^T dpsi/dx, B = K_x^T dpsi/du at (x0, u0); c makes the model agree with the
        learned map at that point (it carries gravity in the lander). The point defaults to
        the mean of the training data.
        """
        if self.K is None:
            raise NotFittedError("model is not fitted")
        x0 = self.z_mean[: self.nx] if x0 is None else np.asarray(x0, dtype=float)
        u0 = self.z_mean[self.nx :] if u0 is None else np.asarray(u0, dtype=float)
        if x0.shape != (self.nx,) or u0.shape != (self.nu,):
            raise DimensionError(
                f"x0 must be ({self.nx},) and u0 ({self.nu},), got {x0.shape} and {u0.shape}"
            )
        z0 = np.concatenate([x0, u0])
        J = self.K_state.T @ self.basis.jacobian(z0)  # (nx, nx + nu)
        A, B = J[:, : self.nx], J[:, self.nx :]
        c = self.predict(x0, u0) - A @ x0 - B @ u0
        return LinearModel(
            A=A,
            B=B,
            c=c,
            dt=self.dt,
            basis=self.basis.spec,
            data_digest=self.data_digest,
        )
