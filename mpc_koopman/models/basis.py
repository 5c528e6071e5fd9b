"""Lifting functions (dictionaries) for EDMD on the joint state z = [x, u].

Every basis starts with the constant and the coordinates themselves, psi(z) = [1, z, ...],
so the state can be read back linearly from the lifted space and a learned operator always
contains an affine model. Bases are fitted to the dimension d of z (and, for RBFs drawn from
data, to their centres) by :meth:`Basis.fit`; :class:`~mpc_koopman.EDMD` does that for you.

=================  ==========================================  ===========================
spec               basis                                       features
=================  ==========================================  ===========================
``linear``         :class:`Linear` (the paper's [1, z])         1 + d
``poly:degree=3``  :class:`Polynomial` (all monomials <= deg)   C(d + deg, deg)
``rbf:n_centers=20,kind=gauss``  :class:`RBF` ([1, z, phi_j])   1 + d + n_centers
``trig:angles=2,degree=3``  :class:`Trig` ([1, z, monomials of    d + a + sum_j C(a, j)
                   the other coordinates, sin and cos of the     C(d + deg - j, deg - j)
                   a angles, cos to the power 0 or 1])
=================  ==========================================  ===========================

Every basis has a batched analytic Jacobian, :meth:`Basis.jacobian_batch` (n, m, d), one
vectorised evaluation for a whole horizon of points (what the re-linearised MPC needs at
every step).

Size limit
----------
A basis may have at most :data:`MAX_FEATURES` features. The count is computed from the
formula above, never by enumerating, and checked before anything is built: at construction
when the dimension is known (``dim=``, explicit RBF centres), else first thing in
:meth:`Basis.fit`. :meth:`Basis.check_dimension` makes the same check before any data exist,
so a program can refuse ``poly:degree=50`` on an 8-dimensional z (1.7e9 features) at once::

    basis.get("poly:degree=50").check_dimension(8)   # ArgumentError, one line
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike

from mpc_koopman.core.errors import ArgumentError, DimensionError, NotFittedError
from mpc_koopman.core.registry import Registry
from mpc_koopman.core.validation import as_array, check_scalar

__all__ = [
    "Basis",
    "Linear",
    "Polynomial",
    "RBF",
    "Trig",
    "get",
    "names",
    "n_monomials",
    "MAX_FEATURES",
    "REGISTRY",
]

REGISTRY = Registry("basis")

#: Most lifted features m a basis may have. EDMD holds about eight (m, m) float arrays while
#: fitting (Gram matrices, their right-hand sides, solutions: 64 m^2 bytes, 1 GB at m = 4000)
#: and factorises (m, m) matrices (m^3 / 3 flops each); a lifted chunk of data is
#: ``edmd.CHUNK_ROWS`` x m floats (130 MB at m = 4000).
MAX_FEATURES = 4000


class Basis:
    """Base class: ``transform(Z) -> (n, m)``, ``jacobian(z) -> (m, d)``, ``n_features``."""

    #: Registry name of the class; ``spec`` adds the options.
    name = ""

    def __init__(self, dim: int | None = None) -> None:
        self.dim: int | None = None
        if dim is not None:
            self._set_dim(check_scalar(dim, "dim", low=1, integer=True))

    # -- size ----------------------------------------------------------------------------
    def n_features_for(self, d: int) -> int:
        """Number of features this basis has on ``d`` coordinates (formula, no enumeration).

        Parameters
        ----------
        d : int
            Dimension of z = [x, u] (nx + nu), >= 1.
        """
        d = check_scalar(d, "d", low=1, integer=True)
        return self._count(int(d))

    def check_dimension(self, d: int) -> int:
        """Check that this basis fits ``d`` coordinates within :data:`MAX_FEATURES`; returns
        the number of features. Cheap (a formula), so call it before any data exist.

        Raises
        ------
        ArgumentError
            ``d`` is not an integer >= 1, or the basis would have more than
            :data:`MAX_FEATURES` features on it.
        DimensionError
            Explicit RBF centres of another dimension.
        """
        m = self.n_features_for(d)
        if m > MAX_FEATURES:
            raise ArgumentError(
                f"basis {self.spec!r} on d = {d} coordinates has {_count_text(m)} features, more "
                f"than MAX_FEATURES = {MAX_FEATURES}; choose a smaller basis"
            )
        return m

    # -- fitting -------------------------------------------------------------------------
    def fit(self, Z: ArrayLike) -> Self:
        """Fit the basis to samples ``Z`` (n, d) of the joint state; returns ``self``.

        Raises
        ------
        ArgumentError, DimensionError
            ``Z`` not a finite 2-D array, or a basis too large for d (:meth:`check_dimension`).
        """
        self._set_dim(as_array(Z, "Z", ndim=2).shape[1])
        return self

    def _set_dim(self, d: int) -> None:
        self.check_dimension(d)
        self.dim = int(d)

    def _check_fitted(self) -> int:
        """The dimension d of z; NotFittedError before :meth:`fit` (or ``dim=``)."""
        if self.dim is None:
            raise NotFittedError(f"{type(self).__name__} is not fitted: call fit(Z) or pass dim=")
        return self.dim

    # -- what a basis defines: its count, batch lift, Jacobian and feature names ----------
    def _count(self, d: int) -> int:
        raise NotImplementedError

    def _transform(self, Z: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _jacobian(self, z: np.ndarray) -> np.ndarray:
        return self._jacobian_batch(z[None])[0]

    def _jacobian_batch(self, Z: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _lift_and_jacobian(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(``_transform(Z)`` (n, m), ``_jacobian_batch(Z)`` (n, m, d)), sharing work where
        a basis can."""
        return self._transform(Z), self._jacobian_batch(Z)

    def _feature_names(self, names: list[str]) -> list[str]:
        raise NotImplementedError

    # -- interface -----------------------------------------------------------------------
    @property
    def n_features(self) -> int:
        """Number m of lifted features."""
        return self._count(self._check_fitted())

    def transform(self, Z: ArrayLike) -> np.ndarray:
        """Lift a batch: ``Z`` (n, d) -> ``Psi`` (n, m).

        Raises
        ------
        NotFittedError
            Before :meth:`fit` (or ``dim=``).
        ArgumentError, DimensionError
            ``Z`` not numeric, with NaN or inf, or not of shape (n, d).
        """
        d = self._check_fitted()
        return self._transform(as_array(Z, "Z", shape=(None, d)))

    def jacobian(self, z: ArrayLike) -> np.ndarray:
        """Analytic Jacobian d psi / d z at one point ``z`` (d,) -> (m, d).

        Raises
        ------
        NotFittedError, ArgumentError, DimensionError
            As :meth:`transform`, for ``z`` of shape (d,).
        """
        d = self._check_fitted()
        return self._jacobian(as_array(z, "z", shape=(d,)))

    def jacobian_batch(self, Z: ArrayLike) -> np.ndarray:
        """Analytic Jacobians d psi / d z at the points ``Z`` (n, d) -> (n, m, d), in one
        vectorised evaluation (row i is ``jacobian(Z[i])``).

        Raises
        ------
        NotFittedError, ArgumentError, DimensionError
            As :meth:`transform`.
        """
        d = self._check_fitted()
        return self._jacobian_batch(as_array(Z, "Z", shape=(None, d)))

    def feature_names(self, input_names: Iterable[str] | None = None) -> list[str]:
        """Readable names of the m features, from the names of the d coordinates."""
        d = self._check_fitted()
        names = list(input_names) if input_names is not None else [f"z{i}" for i in range(d)]
        if len(names) != d:
            raise DimensionError(f"input_names must have {d} names, got {len(names)}")
        return self._feature_names(names)

    @property
    def spec(self) -> str:
        """The registry spec of this basis, e.g. ``"poly:degree=3"``. For an RBF basis it
        holds the options, not the centres: centres drawn from data come back by fitting the
        spec to the same data (the draw is seeded); explicit centres are not in it."""
        opts = self._spec_options()
        return self.name + (":" + ",".join(f"{k}={v}" for k, v in opts.items()) if opts else "")

    def _spec_options(self) -> dict[str, Any]:
        return {}

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self._spec_options().items())
        return f"{type(self).__name__}({opts})"


@REGISTRY.register("linear")
class Linear(Basis):
    """psi(z) = [1, z]: the paper's basis; EDMD with it is a least-squares affine fit."""

    name = "linear"

    def _count(self, d: int) -> int:
        return 1 + d

    def _transform(self, Z: np.ndarray) -> np.ndarray:
        out = np.empty((Z.shape[0], 1 + Z.shape[1]))
        out[:, 0] = 1.0
        out[:, 1:] = Z
        return out

    def _jacobian_batch(self, Z: np.ndarray) -> np.ndarray:
        n, d = Z.shape
        J = np.zeros((n, 1 + d, d))
        J[:, 1:, :] = np.eye(d)
        return J

    def _feature_names(self, names: list[str]) -> list[str]:
        return ["1", *names]


@REGISTRY.register("poly")
@REGISTRY.register("polynomial")
class Polynomial(Basis):
    """All monomials of z of total degree 0..``degree``, graded (1, z, then degree 2, ...).

    With d = 8 and degree 3 there are C(11, 3) = 165 features.

    Parameters
    ----------
    degree : int
        Highest total degree, 1 .. ``MAX_FEATURES - 1`` (d = 1 has degree + 1 features).
    dim : int, optional
        Dimension d of z, when known (else set by :meth:`fit`).
    """

    name = "poly"

    def __init__(self, degree: int = 2, dim: int | None = None) -> None:
        degree = check_scalar(degree, "degree", low=1, high=MAX_FEATURES - 1, integer=True)
        self.degree = int(degree)
        super().__init__(dim)

    def _count(self, d: int) -> int:
        return n_monomials(d, self.degree)

    def _set_dim(self, d: int) -> None:
        super()._set_dim(d)  # checks the count first: nothing is enumerated above the limit
        # Exponents (m, d), graded; each monomial of degree >= 1 is its parent (one degree
        # lower) times one coordinate, which makes the batch transform one product a feature.
        # A monomial is the sorted tuple of its coordinates; its parent drops the last one.
        exps, parent, var = [[0] * d], [0], [0]
        index: dict[tuple[int, ...], int] = {(): 0}
        for deg in range(1, self.degree + 1):
            for combo in itertools.combinations_with_replacement(range(d), deg):
                e = [0] * d
                for i in combo:
                    e[i] += 1
                index[combo] = len(exps)
                exps.append(e)
                parent.append(index[combo[:-1]])
                var.append(combo[-1])
        self.exponents = np.array(exps, dtype=int)
        self._parent, self._var = np.array(parent, dtype=int), np.array(var, dtype=int)
        # for the Jacobian: the feature of exponents e_j - e_i (m, d) and the factor e_ji
        # (0 where e_ji = 0, with any index)
        lowered = np.zeros((len(exps), d), dtype=int)
        for j, e in enumerate(exps):
            combo = tuple(i for i in range(d) for _ in range(e[i]))
            for i in set(combo):
                rest = list(combo)
                rest.remove(i)
                lowered[j, i] = index[tuple(rest)]
        self._lowered, self._coef = lowered, self.exponents.astype(float)

    def _transform(self, Z: np.ndarray) -> np.ndarray:
        out = np.empty((Z.shape[0], len(self.exponents)))
        out[:, 0] = 1.0
        for j in range(1, len(self.exponents)):
            np.multiply(out[:, self._parent[j]], Z[:, self._var[j]], out=out[:, j])
        return out

    def _jacobian_batch(self, Z: np.ndarray) -> np.ndarray:
        return self._lift_and_jacobian(Z)[1]

    def _lift_and_jacobian(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # d/dz_i z^e_j = e_ji z^(e_j - e_i), and z^(e_j - e_i) is itself a feature (one
        # degree lower): the Jacobian is the lift gathered and scaled
        Psi = self._transform(Z)
        return Psi, Psi[:, self._lowered] * self._coef

    def _feature_names(self, names: list[str]) -> list[str]:
        out = []
        for e in self.exponents:
            parts = [n if p == 1 else f"{n}^{p}" for n, p in zip(names, e) if p]
            out.append("*".join(parts) or "1")
        return out

    def _spec_options(self) -> dict[str, Any]:
        return {"degree": self.degree}


@REGISTRY.register("rbf")
class RBF(Basis):
    """psi(z) = [1, z, phi(||z - c_1||), ..., phi(||z - c_k||)] with radial functions phi.

    Parameters
    ----------
    centers : array_like, (k, d), optional
        Centres c_j. If omitted, ``n_centers`` rows are drawn from the data by :meth:`fit`.
    kind : {"thinplate", "gauss"}
        ``thinplate``: phi(r) = r^2 log r (0 at r = 0); ``gauss``: phi(r) = exp(-(r/width)^2).
    width : float
        Length scale of the Gaussian kind, in the units of z, in [1e-100, 1e100] (so that
        width^2 is a normal float).
    n_centers : int
        Number of centres drawn from data when ``centers`` is not given, 1 ..
        ``MAX_FEATURES - 2`` (the features are 1 + d + n_centers).
    seed : int
        Seed (>= 0) of the draw of centres from data.
    dim : int, optional
        Dimension d of z, when known (else that of ``centers``, or set by :meth:`fit`).
    """

    name = "rbf"
    KINDS = ("thinplate", "gauss")

    def __init__(
        self,
        centers: ArrayLike | None = None,
        kind: str = "thinplate",
        width: float = 1.0,
        n_centers: int = 20,
        seed: int = 0,
        dim: int | None = None,
    ) -> None:
        if not isinstance(kind, str) or kind not in self.KINDS:
            raise ArgumentError(f"kind must be one of {self.KINDS}, got {kind!r}")
        self.kind = kind
        self.width = float(check_scalar(width, "width", low=1e-100, high=1e100))
        self.n_centers = int(
            check_scalar(n_centers, "n_centers", low=1, high=MAX_FEATURES - 2, integer=True)
        )
        self.seed = int(check_scalar(seed, "seed", low=0, integer=True))
        self.centers: np.ndarray | None = None
        if centers is not None:
            C = as_array(centers, "centers", ndim=2)
            if C.shape[0] < 1 or C.shape[1] < 1:
                raise DimensionError(f"centers must have shape (k, d), k, d >= 1, got {C.shape}")
            self.centers = C
            self.n_centers = C.shape[0]
            dim = C.shape[1] if dim is None else dim
        super().__init__(dim)

    def _count(self, d: int) -> int:
        return 1 + d + self.n_centers

    def check_dimension(self, d: int) -> int:
        m = super().check_dimension(d)
        if self.centers is not None and self.centers.shape[1] != d:
            raise DimensionError(f"centers must have shape (k, {d}), got {self.centers.shape}")
        return m

    check_dimension.__doc__ = Basis.check_dimension.__doc__

    def fit(self, Z: ArrayLike) -> Self:
        """Fit to ``Z`` (n, d); draw ``n_centers`` distinct rows of Z as centres if none given."""
        data = as_array(Z, "Z", ndim=2)
        self.check_dimension(data.shape[1])  # before drawing centres
        if self.centers is None:
            if data.shape[0] < self.n_centers:
                raise ArgumentError(
                    f"need at least n_centers={self.n_centers} samples to draw centres, "
                    f"got {data.shape[0]}"
                )
            rng = np.random.default_rng(self.seed)
            self.centers = data[rng.choice(data.shape[0], self.n_centers, replace=False)].copy()
        self._set_dim(data.shape[1])
        return self

    def _check_fitted(self) -> int:
        d = super()._check_fitted()
        self._centres()
        return d

    def _centres(self) -> np.ndarray:
        """The centres (k, d); NotFittedError without them."""
        if self.centers is None:
            raise NotFittedError("RBF has no centres: pass centers= or call fit(Z)")
        return self.centers

    def _radial(self, r2: np.ndarray) -> np.ndarray:
        if self.kind == "gauss":
            result: np.ndarray = np.exp(-r2 / self.width**2)
            return result
        with np.errstate(divide="ignore", invalid="ignore"):
            out = 0.5 * r2 * np.log(r2)  # r^2 log r = (r^2 / 2) log r^2
        return np.where(r2 > 0.0, out, 0.0)

    def _transform(self, Z: np.ndarray) -> np.ndarray:
        n, d = Z.shape
        C = self._centres()
        out = np.empty((n, 1 + d + self.n_centers))
        out[:, 0] = 1.0
        out[:, 1 : 1 + d] = Z
        # ||z - c||^2 = ||z||^2 - 2 z.c + ||c||^2, clipped at 0 against round-off.
        r2 = (Z**2).sum(1)[:, None] - 2.0 * Z @ C.T + (C**2).sum(1)[None]
        out[:, 1 + d :] = self._radial(np.maximum(r2, 0.0))
        return out

    def _jacobian_batch(self, Z: np.ndarray) -> np.ndarray:
        n, d = Z.shape
        diff = Z[:, None, :] - self._centres()[None]  # (n, k, d)
        r2 = (diff**2).sum(2)
        if self.kind == "gauss":
            scale = -2.0 / self.width**2 * np.exp(-r2 / self.width**2)
        else:  # d/dz (r^2 log r) = (2 log r + 1)(z - c) = (log r^2 + 1)(z - c) -> 0 as r -> 0
            with np.errstate(divide="ignore"):
                scale = np.where(r2 > 0.0, np.log(np.where(r2 > 0.0, r2, 1.0)) + 1.0, 0.0)
        J = np.zeros((n, 1 + d + self.n_centers, d))
        J[:, 1 : 1 + d, :] = np.eye(d)
        J[:, 1 + d :, :] = scale[:, :, None] * diff
        return J

    def _feature_names(self, names: list[str]) -> list[str]:
        return ["1", *names, *(f"{self.kind}_{j}" for j in range(self.n_centers))]

    def _spec_options(self) -> dict[str, Any]:
        opts: dict[str, Any] = {"kind": self.kind, "n_centers": self.n_centers, "seed": self.seed}
        if self.kind == "gauss":
            opts["width"] = self.width
        return opts


@REGISTRY.register("trig")
class Trig(Basis):
    """psi(z) = [1, z, monomials of w of degree 1..``degree``] with w the coordinates of z
    that are not angles and the sine and cosine of each angle (the linear monomials of the
    other coordinates are z's own, so left out, and so are those with a cosine squared,
    which sin^2 + cos^2 = 1 makes combinations of the others): observables on the circle for
    states that run on through full turns (a pendulum's angle), where a polynomial in the
    angle itself only fits the turns in the data.

    Parameters
    ----------
    angles : int or tuple of int
        Indices (in [0, d)) of the coordinates of z that are angles, radians; distinct.
    degree : int
        Highest total degree of the monomials of w, 1 .. ``MAX_FEATURES - 1``.
    dim : int, optional
        Dimension d of z, when known (else set by :meth:`fit`).
    """

    name = "trig"

    def __init__(self, angles: int | tuple[int, ...] = 0, degree: int = 2,
                 dim: int | None = None) -> None:
        raw = (angles,) if isinstance(angles, (int, np.integer)) else angles
        if not isinstance(raw, (tuple, list)) or not raw:
            raise ArgumentError(f"angles must be an index or a tuple of indices, got {angles!r}")
        self.angles = tuple(int(check_scalar(a, "angles", low=0, integer=True)) for a in raw)
        if len(set(self.angles)) != len(self.angles):
            raise ArgumentError(f"angles must be distinct, got {self.angles}")
        self.degree = int(check_scalar(degree, "degree", low=1, high=MAX_FEATURES - 1,
                                       integer=True))
        super().__init__(dim)

    def _count(self, d: int) -> int:
        # monomials of w with each cosine to the power 0 or 1 (j of them to 1)
        a, D = len(self.angles), self.degree
        kept = sum(math.comb(a, j) * n_monomials(d, D - j) for j in range(min(a, D) + 1))
        return d + kept - (d - a)

    def check_dimension(self, d: int) -> int:
        d = int(check_scalar(d, "d", low=1, integer=True))
        if max(self.angles) >= d:
            raise ArgumentError(f"angles {self.angles} must be indices of z's {d} coordinates")
        return super().check_dimension(d)

    check_dimension.__doc__ = Basis.check_dimension.__doc__

    def _set_dim(self, d: int) -> None:
        super()._set_dim(d)
        self._others = np.array([i for i in range(d) if i not in self.angles], dtype=int)
        self._angle_idx = np.array(self.angles, dtype=int)
        self._inner = Polynomial(self.degree, dim=d + len(self.angles))
        # the inner features kept: all but the constant, the other coordinates' own, and
        # those with a cosine squared (cos^2 = 1 - sin^2: they would repeat the others)
        E = self._inner.exponents
        keep = np.asarray((E[:, d:] <= 1).all(axis=1), dtype=bool)
        keep[: 1 + len(self._others)] = False
        self._keep = np.flatnonzero(keep)

    def _lifted_w(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w (n, d + a), sin, cos (n, a) of the angles)."""
        theta = Z[:, self._angle_idx]
        s, c = np.sin(theta), np.cos(theta)
        return np.hstack([Z[:, self._others], s, c]), s, c

    def _transform(self, Z: np.ndarray) -> np.ndarray:
        W, _, _ = self._lifted_w(Z)
        inner = self._inner._transform(W)[:, self._keep]
        return np.hstack([np.ones((len(Z), 1)), Z, inner])

    def _jacobian_batch(self, Z: np.ndarray) -> np.ndarray:
        return self._lift_and_jacobian(Z)[1]

    def _lift_and_jacobian(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, d = Z.shape
        a, o = len(self.angles), len(self._others)
        W, s, c = self._lifted_w(Z)
        Pw, Jw = self._inner._lift_and_jacobian(W)
        Jw = Jw[:, self._keep, :]  # (n, k, d + a)
        J = np.zeros((n, d + 1 + len(self._keep), d))
        J[:, 1 : 1 + d, :] = np.eye(d)
        inner = J[:, 1 + d :, :]
        inner[:, :, self._others] = Jw[:, :, :o]
        # the chain rule through sin and cos of each angle
        inner[:, :, self._angle_idx] = (Jw[:, :, o : o + a] * c[:, None, :]
                                        - Jw[:, :, o + a :] * s[:, None, :])
        return np.hstack([np.ones((n, 1)), Z, Pw[:, self._keep]]), J

    def _feature_names(self, names: list[str]) -> list[str]:
        w = ([names[i] for i in self._others] + [f"sin({names[i]})" for i in self.angles]
             + [f"cos({names[i]})" for i in self.angles])
        inner = self._inner._feature_names(w)
        return ["1", *names, *(inner[j] for j in self._keep)]

    def _spec_options(self) -> dict[str, Any]:
        angles: Any = self.angles[0] if len(self.angles) == 1 else self.angles
        return {"angles": angles, "degree": self.degree}


def get(spec: str, **overrides: Any) -> Basis:
    """Build a basis from a spec string, e.g. ``get("poly:degree=3")``."""
    basis: Basis = REGISTRY.get(spec, **overrides)  # the registry holds bases only
    return basis


def names() -> list[str]:
    """Registered basis names."""
    return REGISTRY.names()


def n_monomials(d: int, degree: int) -> int:
    """Number of monomials of total degree <= ``degree`` in ``d`` variables: C(d+deg, deg)."""
    return math.comb(d + degree, degree)


def _count_text(m: int) -> str:
    """A feature count for a message: exact when short, else in scientific notation."""
    return str(m) if m < 10**12 else f"about {float(m):.2g}" if m < 10**300 else "over 1e300"
