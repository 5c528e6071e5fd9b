"""Nonlinear MPC on a learned Koopman model by real-time iteration: the ``"ltv"``
formulation of the MPC engine.

The learned map x+ = f(x, u) (a :class:`~mpc_koopman.KoopmanModel` on the joint state, any
basis) is linearised at N points (xb_k, ub_k), k = 0..N-1, all at once: one batched lift
and one batched analytic Jacobian of the basis (:meth:`Basis.jacobian_batch`) give

    x_{k+1} ~ f(xb_k, ub_k) + A_k (x_k - xb_k) + B_k (u_k - ub_k)

(multiple shooting: the points need not lie on one trajectory; their gaps enter the
offsets). The points are the previous solution's predicted states and inputs shifted by one
step, with xb_0 the measured state (the first call, and the one after a fallback, roll the
model out under the steady input). The stacked predictions E = Sx e_0 + Su v + w (e, v the
deviations from the reference and its steady input) come from the block-bidiagonal
recursion solved in log2(N) batched products (:func:`plan_matrices`), no loop over the
stages, and the problem is the condensed QP of
:class:`~mpc_koopman.control.mpc.condensed.CondensedQP` on those matrices (the input box, the
optional soft or hard state box and rate limit), with the cost

    sum_k e_k' Q_k e_k + 2 l_k' e_k + v_k' R v_k,  k = 1..N

where Q_k is Q (the terminal weight at k = N) and, with an :class:`ObservableCost`, the
Gauss-Newton model of its weighted observables r(x) = g(x) - g(x_ref) at the predicted
states: Q_k += G_k' W G_k, l_k = G_k' W h_k (G_k the observables' Jacobian, h_k their
linearised value at x_ref). A cost on observables such as 1 - cos(theta) or an energy is what
lets the controller pump energy far from the goal.

One QP per sample is the real-time iteration (sequential convex programming with one QP a
step); ``iterations`` > 1 re-linearises at the new solution and solves again, which iterated
to convergence is the full SQP (Gauss-Newton) solution of the nonlinear problem. The matrices
change every QP, so the back end is set up again with them (the vectors alone change between
calls of the fixed-matrix forms); it is warm-started from the shifted plan where it takes a
primal guess.

A learned model may diverge off its data (a quadratic basis extrapolates), and the points of
the next QP are the last plan's predictions, so one divergent plan would feed the next. A
QP along the plan that overflows or that the back end cannot answer (:data:`RETRIED`) is
therefore solved once more with the points at the reference (the measured state first): the
model linearised there, the linear MPC's QP; so is the first plan when the model's rollout
under the steady input leaves the float range. Such a plan is told before its QP is built:
the predictions' sensitivities bound the condensed Hessian's condition number
(:meth:`TimeVaryingQP._condition_bound`), and beyond :data:`MAX_CONDITION` the QP's answer
would be rounding, so the call re-plans at once (``ERROR``, no solver set-up; where the
bound, loose by lambda_min(H) / lambda_min(R), passes the limit, the Hessian's own condition
number decides).
A refused plan is most often refused again from the next state (the state is off the
model's data, where its Jacobians along any plan grow), so the call after a re-plan starts
at the reference, and the one after that along its plan again. The re-planned QP is
warm-started from the shifted plan's inputs. Only when the QP at the reference fails too is
the call ``NON_FINITE`` (or the back end's status) and the engine's fallback.

The predictor (:class:`Predictor`) takes the map and its Jacobian at the N points in one
product with the lift on a polynomial or trig basis (their derivatives are features of the
same basis); other bases give their own batched Jacobian. The terminal weight is
by default the Riccati one of Q, R on the model linearised at the reference, as the linear
MPC's: it stands for the cost beyond the horizon, which a horizon as short as the lander's
(0.6 s) does not see.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import scipy.linalg
import scipy.sparse as sp

import solvers
from mpc_koopman.control.lqr import lqr
from mpc_koopman.control.mpc.condensed import CondensedQP
from mpc_koopman.control.mpc.engine import (
    check_fallback,
    check_time_budget,
    install,
    make_backend,
)
from mpc_koopman.control.mpc.formulation import (
    MPCProblem,
    check_horizon,
    check_size,
    formulation_class,
)
from mpc_koopman.control.mpc.lifted import LiftedForm, Remembering, rest_input
from mpc_koopman.core.errors import ArgumentError, DimensionError, NumericalError
from mpc_koopman.core.validation import as_array, check_scalar, check_symmetric_psd
from mpc_koopman.models.delay import History
from solvers import Status

__all__ = ["RelinearizedMPC", "TimeVaryingQP", "ObservableCost", "Predictor", "plan_matrices"]

#: Largest number of QPs one call solves (``iterations``).
MAX_ITERATIONS = 100
#: The statuses of a QP linearised along the plan after which the call linearises at the
#: reference instead (the linear MPC's points) and solves once more.
RETRIED = frozenset({Status.NON_FINITE, Status.ERROR})
#: Largest condition number of a QP's Hessian that is handed to the back end: beyond it the
#: rounding of the Hessian alone moves the answer by more than a solver's tolerance (1e-6
#: relative error at kappa * eps), so the QP is ``ERROR`` without a solver set up: a plan
#: along which the model diverges (off its data) is re-planned at the reference.
MAX_CONDITION = 1e-6 / float(np.finfo(float).eps)


def _condition(H: np.ndarray) -> float:
    """The condition number of the symmetric matrix ``H`` (inf unless positive definite)."""
    eig = np.linalg.eigvalsh(H)
    return float(eig[-1] / eig[0]) if eig[0] > 0 else np.inf


@dataclass(frozen=True, eq=False)
class ObservableCost:
    """A cost on observables of the state: sum_k r_k' W r_k with r_k = g(x_k) - g(x_ref)
    (``terminal`` the weight of the last state), added to the MPC's state cost.

    Attributes
    ----------
    features : callable
        g: states X (n, nx) -> observables (n, ng), vectorised.
    jacobian : callable
        dg/dx: states X (n, nx) -> (n, ng, nx), analytic.
    weight : ndarray, (ng, ng)
        Symmetric positive semidefinite W.
    terminal : ndarray, (ng, ng)
        Weight of the last predicted state's observables (default ``weight``).
    names : tuple of str
        Readable names of the ng observables.
    """

    features: Callable[[np.ndarray], np.ndarray]
    jacobian: Callable[[np.ndarray], np.ndarray]
    weight: np.ndarray
    terminal: np.ndarray | None = None
    names: tuple[str, ...] = ()

    def checked(self, nx: int) -> ObservableCost:
        """This cost with its weights checked and made (ng, ng) matrices, its callables
        checked on one state of nx zeros.

        Raises
        ------
        TypeError, DimensionError, ArgumentError
            Callables that are not, or give other shapes; weights not symmetric PSD.
        """
        if not (callable(self.features) and callable(self.jacobian)):
            raise TypeError("ObservableCost: features and jacobian must be callables")
        g = np.asarray(self.features(np.zeros((1, nx))), dtype=float)
        if g.ndim != 2 or g.shape[0] != 1:
            raise DimensionError(f"ObservableCost.features must give (n, ng), got {g.shape}")
        ng = g.shape[1]
        J = np.asarray(self.jacobian(np.zeros((1, nx))), dtype=float)
        if J.shape != (1, ng, nx):
            raise DimensionError(f"ObservableCost.jacobian must give (n, {ng}, {nx}), got "
                                 f"{J.shape}")

        def matrix(W: Any, name: str) -> np.ndarray:
            W = np.asarray(W, dtype=float)
            W = np.diag(W) if W.ndim == 1 else W
            return check_symmetric_psd(as_array(W, name, shape=(ng, ng)), name)

        W = matrix(self.weight, "weight")
        P = W if self.terminal is None else matrix(self.terminal, "terminal")
        return ObservableCost(self.features, self.jacobian, W, P, tuple(self.names))


class Predictor:
    """The learned map of ``model`` (a KoopmanModel) and its Jacobians, batched: one lift
    and one basis Jacobian for many points, without the per-call checks of
    :meth:`KoopmanModel.predict` (the points come from the MPC, already checked).

    On a polynomial basis (``poly``, ``linear``) the lift is built degree by degree (one
    product per degree, each monomial its parent one degree lower times one coordinate) and
    the map and its Jacobian come from one product with it: d psi_j / d z_l = e_jl
    psi_(e_j - e_l) is itself a feature, so [f | df/dz] = psi(z) [K | M] with M gathered
    from K once (:func:`polynomial_tables`). A ``trig`` basis is [1, z, monomials of
    w = (the other coordinates, sin and cos of the angles)]: the same on the monomials of w,
    then the chain rule through sin and cos. Other bases take their own lift and Jacobian.
    """

    def __init__(self, model: Any) -> None:
        from mpc_koopman.models.basis import Trig

        self.model, self.nx, self.nu = model, model.nx, model.nu
        self.basis, self.Kx = model.basis, np.ascontiguousarray(model.K_state)
        self.KxT = np.ascontiguousarray(self.Kx.T)
        d = self.basis._check_fitted()  # (NotFittedError now rather than per call)
        self._poly: _Graded | None = None
        self._trig: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, _Graded] | None
        self._trig = None
        exponents = _exponents(self.basis, d)
        if exponents is not None:
            self._poly = _Graded(exponents, self.Kx)
        elif type(self.basis) is Trig:
            b = self.basis  # psi = [1, z, inner(w)[keep]], inner the monomials of w
            inner = np.asarray(b._inner.exponents, dtype=int)
            K_inner = np.zeros((len(inner), self.nx))
            K_inner[b._keep] = self.Kx[1 + d :]
            self._trig = (np.asarray(b._others), np.asarray(b._angle_idx), self.Kx[0],
                          self.Kx[1 : 1 + d], _Graded(inner, K_inner))
            self._z_order = np.argsort(np.concatenate([b._others, b._angle_idx]))
            self._KzT = np.ascontiguousarray(self.Kx[1 : 1 + d].T)

    def _w(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w (n, o + 2a), sin, cos (n, a)) of a trig basis's points Z."""
        assert self._trig is not None
        others, angles = self._trig[:2]
        theta = Z[:, angles]
        s, c = np.sin(theta), np.cos(theta)
        return np.hstack([Z[:, others], s, c]), s, c

    def lift(self, Z: np.ndarray) -> np.ndarray:
        """psi(Z) (n, m) of the joint points Z (n, nx + nu)."""
        if self._poly is not None:
            return self._poly.lift(Z)
        if self._trig is not None:
            inner = self._trig[4].lift(self._w(Z)[0])[:, self.basis._keep]
            return np.hstack([np.ones((len(Z), 1)), Z, inner])
        out: np.ndarray = self.basis._transform(Z)
        return out

    def step(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """x+ (n, nx) of the states X (n, nx) under the inputs U (n, nu)."""
        Z = np.hstack([X, U])
        if self._trig is not None:
            k0, Kz, graded = self._trig[2:]
            out: np.ndarray = k0 + Z @ Kz + graded.lift(self._w(Z)[0]) @ graded.K
            return out
        out = self.lift(Z) @ self.Kx
        return out

    def linearize(self, X: np.ndarray, U: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f (n, nx), A (n, nx, nx), B (n, nx, nu)) of the map at the points (X, U)."""
        f, J = self.jacobian(np.hstack([X, U]))
        return f, J[:, :, : self.nx], J[:, :, self.nx :]

    def jacobian(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f (n, nx), [A | B] (n, nx, nx + nu)) of the map at the joint points Z."""
        if self._poly is not None:
            return self._poly.map_and_jacobian(Z)
        if self._trig is not None:
            others, angles, k0, Kz, graded = self._trig
            W, s, c = self._w(Z)
            f, Jw = graded.map_and_jacobian(W)  # (n, nx), (n, nx, o + 2a)
            o, a = len(others), len(angles)
            dw = np.concatenate([Jw[:, :, :o], Jw[:, :, o : o + a] * c[:, None, :]
                                 - Jw[:, :, o + a :] * s[:, None, :]], axis=2)
            J = dw.take(self._z_order, axis=2)  # (the columns of z in their order)
            J += self._KzT
            return k0 + Z @ Kz + f, J
        Psi, Jb = self.basis._lift_and_jacobian(Z)
        return Psi @ self.Kx, np.matmul(self.KxT, Jb)

    def rollout(self, x: np.ndarray, U: np.ndarray) -> np.ndarray:
        """States (N+1, nx) from x (nx,) under U (N, nu); raises NumericalError when a
        prediction leaves the float range."""
        X = np.empty((len(U) + 1, self.nx))
        X[0] = x
        with np.errstate(over="ignore", invalid="ignore"):
            for k in range(len(U)):
                X[k + 1] = self.step(X[k : k + 1], U[k : k + 1])[0]
                if not np.isfinite(X[k + 1]).all():
                    raise NumericalError(f"the model's prediction along the plan leaves the "
                                         f"float range at step {k + 1}")
        return X


def _exponents(basis: Any, d: int) -> np.ndarray | None:
    """The exponents (m, d) of a polynomial basis's monomials, graded (row 0 the constant):
    a ``poly`` basis's own, [0; I] for ``linear`` ([1, z]); None for any other basis."""
    from mpc_koopman.models.basis import Linear, Polynomial

    if type(basis) is Polynomial:
        return np.asarray(basis.exponents, dtype=int)
    if type(basis) is Linear:
        return np.vstack([np.zeros((1, d), dtype=int), np.eye(d, dtype=int)])
    return None


def polynomial_tables(exponents: np.ndarray
                      ) -> tuple[list[tuple[Any, np.ndarray, np.ndarray]], np.ndarray]:
    """For graded monomials of ``exponents`` (m, d) (each monomial's lower-degree factors
    listed before it, row 0 the constant): per degree, the (features (a slice where they
    are contiguous), parents, coordinates) with psi_feature = psi_parent z_coordinate; and
    ``lowered`` (m, d), the feature of e_j - e_l (0 where e_jl = 0, where it is not used).

    Raises
    ------
    ArgumentError
        Exponents that are not such a list (a monomial without its parent).
    """
    m, d = exponents.shape
    degree = exponents.sum(axis=1)
    if m == 0 or degree[0] != 0:
        raise ArgumentError("polynomial_tables: the first monomial must be the constant")
    index = {tuple(e): j for j, e in enumerate(exponents.tolist())}
    lowered = np.zeros((m, d), dtype=int)
    parent, var = np.zeros(m, dtype=int), np.zeros(m, dtype=int)
    for j, e in enumerate(exponents.tolist()):
        for l in np.flatnonzero(e):
            f = list(e)
            f[l] -= 1
            k = index.get(tuple(f))
            if k is None or k >= j:
                raise ArgumentError("polynomial_tables: the exponents are not graded monomials")
            lowered[j, l], parent[j], var[j] = k, k, l
    grades: list[tuple[Any, np.ndarray, np.ndarray]] = []
    for g in range(1, int(degree.max()) + 1):
        idx = np.flatnonzero(degree == g)
        # (a slice where the degree's features are contiguous: written in place)
        cols = slice(idx[0], idx[-1] + 1) if idx[-1] - idx[0] + 1 == len(idx) else idx
        grades.append((cols, parent[idx], var[idx]))
    return grades, lowered


class _Graded:
    """The polynomial map W (n, p) -> psi(W) K of graded monomials ``exponents`` (m, p)
    (:func:`polynomial_tables`) with coefficients K (m, nx), and its Jacobian, from one
    product with the lift: [f | df/dw] = psi(w) [K | M]."""

    def __init__(self, exponents: np.ndarray, K: np.ndarray) -> None:
        self.grades, lowered = polynomial_tables(exponents)
        (m, p), nx = exponents.shape, K.shape[1]
        self.K, self.nx = K, nx
        Mt = np.zeros((m, p, nx))  # df_i/dw_l = sum_k psi_k Mt[k, l, i]
        j, l = np.nonzero(exponents)
        np.add.at(Mt, (lowered[j, l], l), exponents[j, l][:, None] * K[j])
        self.KM = np.ascontiguousarray(np.hstack([K, Mt.transpose(0, 2, 1).reshape(m, -1)]))

    def lift(self, W: np.ndarray) -> np.ndarray:
        """psi(W) (n, m) (a transposed view: built feature by feature, rows gathered)."""
        out = np.empty((len(self.KM), W.shape[0]))
        out[0] = 1.0
        WT = W.T
        for idx, parent, var in self.grades:
            if isinstance(idx, slice):
                np.multiply(out.take(parent, axis=0), WT.take(var, axis=0), out=out[idx])
            else:
                out[idx] = out.take(parent, axis=0) * WT.take(var, axis=0)
        return out.T

    def map_and_jacobian(self, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(psi(W) K (n, nx), its Jacobian (n, nx, p))."""
        out = self.lift(W) @ self.KM
        return out[:, : self.nx], out[:, self.nx :].reshape(len(W), self.nx, -1)


def plan_matrices(A: np.ndarray, B: np.ndarray, d: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The predictions of e_{k+1} = A_k e_k + B_k v_k + d_k, k = 0..N-1 (A (N, nx, nx),
    B (N, nx, nu), d (N, nx)): Sx (N*nx, nx), Su (N*nx, N*nu), w (N*nx,) with the stacked
    e_1..e_N = Sx e_0 + Su v + w.

    The stacked recursion is (I - S) E = R, R = [blockdiag(B) | A_0 e_0 on the first block
    | d] (S: A_k on the block sub-diagonal, nilpotent), so E = (I + S)(I + S^2)(I + S^4)..
    R: log2(N) rounds of batched products of the (nx, nx) blocks, no loop over the stages
    and no (N nx)^2 matrix. S^s carries block k - s to block k through
    P_s[k] = A_k A_{k-1} .. A_{k-s+1}, and P_2s[k] = P_s[k] P_s[k - s].
    """
    N, nx, nu = B.shape
    R = np.zeros((N, nx, N * nu + nx + 1))
    k = np.arange(N)
    R[:, :, : N * nu].reshape(N, nx, N, nu)[k, :, k, :] = B
    R[0, :, N * nu : N * nu + nx] = A[0]
    R[:, :, -1] = d
    P, s = A, 1  # P[k] = P_s[k], valid for k >= s - 1
    while s < N:
        R[s:] += np.matmul(P[s:], R[:-s])
        if 2 * s < N:
            doubled = np.empty_like(P)
            doubled[2 * s - 1 :] = np.matmul(P[2 * s - 1 :], P[s - 1 : N - s])
            P = doubled
        s *= 2
    S = R.reshape(N * nx, -1)
    return S[:, N * nu : N * nu + nx], S[:, : N * nu], S[:, -1]


class TimeVaryingQP(CondensedQP):
    """The condensed QP of ``problem`` with the predictions of ``model`` (a KoopmanModel)
    relinearised at every :meth:`solve` along the shifted plan (module docstring), on
    ``backend``, set up again per QP; ``problem.A``, ``B``, ``c`` are not used (the sizes,
    weights, boxes and limits are). With ``shortcut`` the unconstrained optimum of the
    linearised QP is taken when it meets every constraint; ``cost`` an optional checked
    :class:`ObservableCost`; ``iterations`` QPs per call (1: the real-time iteration)."""

    name = "ltv"
    kind = "time-varying"
    _traj: tuple[np.ndarray, np.ndarray] | None  # the last plan: states (N+1, nx), inputs
    _x: Any  # the state of the last update (nx,)

    def __init__(self, problem: MPCProblem, backend: solvers.base.QPBackend, model: Any,
                 shortcut: bool = False, cost: ObservableCost | None = None,
                 iterations: int = 1) -> None:
        p = problem
        self.problem, self.backend, self.shortcut, self.model = p, backend, bool(shortcut), model
        self.predictor, self.cost, self.iterations = Predictor(model), cost, int(iterations)
        self.nx, self.nu = p.B.shape
        self.N, self.idx = p.N, p.bounded
        self.x_min, self.x_max = p.x_min[self.idx], p.x_max[self.idx]
        self.soft = p.soft and len(self.idx) > 0
        self.n_slack = p.N * len(self.idx) if self.soft and not self._soft_rows() else 0
        self._D = None if p.du_max is None else (sp.eye(p.N * self.nu, format="csc")
                                                  - sp.eye(p.N * self.nu, k=-self.nu,
                                                           format="csc"))
        self._soft = None
        self.laws = None  # (the fixed-matrix form's active-set laws: none here)
        # the stage weights Q, .., Q, P (N, nx, nx) and the inputs' blocks' indices
        self._Qs = np.stack([p.Q] * (p.N - 1) + [p.P])
        self._q: np.ndarray | None = None  # the Frobenius norms of _Qs, once needed
        eig_R = np.linalg.eigvalsh(p.R)
        self._r_min, self._r_max = float(eig_R[0]), float(eig_R[-1])
        self._t = np.arange(p.N)
        self.z = self.e0 = self._traj = self._x = None
        self._replanned = False  # whether the last call re-planned at the reference
        self.sqp_steps = self.retries = 0
        self._one = np.ones(1)
        self._rate: tuple[Any, Any] = (None, None)

    # ---- the protocol --------------------------------------------------------------------
    def set_reference(self, x_ref: np.ndarray, u_ss: np.ndarray) -> None:
        p, N = self.problem, self.N
        self.x_ref, self.u_ss, self._z_ref = x_ref, u_ss, np.concatenate([x_ref, u_ss])
        self._g_ref = None if self.cost is None else self.cost.features(x_ref[None])[0]
        # what stays while the reference does: the boxes of v and of the bounded states
        self._box = np.tile(p.u_min - u_ss, N), np.tile(p.u_max - u_ss, N)
        self._rows = (np.tile(self.x_min - x_ref[self.idx], N),
                      np.tile(self.x_max - x_ref[self.idx], N))
        self._box0 = list(zip((p.u_min - u_ss).tolist(), (p.u_max - u_ss).tolist()))
        self._steady = np.tile(u_ss, (N, 1))
        self.forget()

    def update(self, x: np.ndarray, u_prev: Any = None, rate0: Any = None) -> None:
        self._x, self._rate = x, (u_prev, rate0)

    def set_terminal(self, P: np.ndarray) -> None:
        """The weight of the last predicted state from now on, P (nx, nx)."""
        # (a new array: spawned copies share the old one)
        self._Qs, self._q = np.concatenate([self._Qs[:-1], P[None]]), None

    def solve(self) -> tuple[Status, int]:
        N, x = self.N, self._x
        self.z, self.sqp_steps = None, 0
        at_ref = False  # whether the points are the reference's (the linear MPC's)
        steady = self._steady
        if self._traj is None:  # the steady input held, the model rolled out
            U = guess = steady
            try:
                X = self.predictor.rollout(x, U)[:N]
            except NumericalError:
                X, at_ref = self._reference_points(x), True
        else:  # the last plan shifted by one step, from the measured state
            Xp, Up = self._traj
            X = np.vstack([x[None], Xp[2:]])
            U = guess = np.vstack([Up[1:], Up[-1:]])
            if self._replanned:  # the last call's plan was refused: this one at the reference
                X, U, at_ref = self._reference_points(x), steady, True
        self._replanned = False
        total = 0
        for i in range(self.iterations):
            status, its = self._qp(X, U, guess)
            total += max(its, 0)
            self.sqp_steps += 1
            if status in RETRIED and i == 0 and not at_ref:  # the model diverges on the plan
                X, U, at_ref = self._reference_points(x), steady, True
                status, its = self._qp(X, U, guess)
                total += max(its, 0)
                self.sqp_steps += 1
                self.retries += 1
                self._replanned = True
            if not status.ok:
                return status, total
            Xn, Un = self._traj  # type: ignore[misc]
            step = float(np.abs(Un - U).max())
            X, U = Xn[:N], Un
            guess = U
            if step <= 1e-12:
                break
        return status, total

    def _reference_points(self, x: np.ndarray) -> np.ndarray:
        """The points (N, nx) of a plan at the reference from the measured state ``x``:
        the model linearised there is the linear MPC's (the joint form's at the goal)."""
        X = np.tile(self.x_ref, (self.N, 1))
        X[0] = x
        return X

    def _qp(self, Xb: np.ndarray, Ub: np.ndarray, guess: np.ndarray) -> tuple[Status, int]:
        """One QP of the problem linearised at the points (Xb (N, nx), Ub (N, nu)), the
        back end warm-started from the inputs ``guess`` (N, nu) where it takes a primal
        guess; keeps the solution's plan as the next points."""
        N, nu = self.N, self.nu
        x, x_ref, u_ss = self._x, self.x_ref, self.u_ss
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                Zb = np.hstack([Xb, Ub])
                f, J = self.predictor.jacobian(Zb)
                if not (np.isfinite(f).all() and np.isfinite(J).all()):
                    raise NumericalError("the model's linearisation along the plan overflows")
                A, B = J[:, :, : self.nx], J[:, :, self.nx :]
                # in deviations: e_{k+1} = A_k e_k + B_k v_k + d_k
                d = f + np.matmul(J, (self._z_ref - Zb)[:, :, None])[:, :, 0] - x_ref
                Sx, Su, w = plan_matrices(A, B, d)
                if not np.isfinite(w).all():
                    raise NumericalError("the plan's predictions overflow")
                Qs, lin = self._weights(f)
                kappa = self._condition_bound(Su, Qs)
                if not np.isfinite(kappa):
                    raise NumericalError("the plan's predictions overflow")
            self._condense_tv(Sx, Su, w, Qs, lin)
            # (the bound is loose by lambda_min(H) / lambda_min(R): beyond the limit, the
            # condition number itself decides; no solver set up: its answer would be rounding)
            if kappa > MAX_CONDITION and _condition(self.Hc) > MAX_CONDITION:
                return Status.ERROR, 0
        except NumericalError:  # a plan the model diverges on
            return Status.NON_FINITE, 0
        self._build()
        self.m = 0 if self.A_con is None else self.A_con.shape[0]
        self._plan_vectors()
        CondensedQP.update(self, x, *self._rate)
        if self.shortcut:
            v = np.dot(self._minus_Kc, self.e0)
            v -= self.kd
            if self._feasible(v):
                self.z = v
                self._keep(v)
                return Status.SOLVED, 0
        backend = self.backend
        self.vectors()
        if not np.isfinite(self.q).all():  # (e.g. a state the linearisation amplifies)
            return Status.NON_FINITE, 0
        vectors = dict(q=self.q, l=self.l, u=self.u, lb=self.lb, ub=self.ub)
        try:
            install(backend, self.H, vectors, A=self.A_con, soft=self._soft, new_matrices=True)
        except solvers.NonFiniteDataError:
            return Status.NON_FINITE, 0
        except solvers.SolverException:  # (e.g. a solver that refuses the matrices)
            return Status.ERROR, 0
        if backend.takes_primal_warm_start:  # the shifted plan's inputs, in deviations
            z0 = np.zeros(self.n)
            z0[: N * nu] = (guess - u_ss).ravel()
            backend.warm_start(x=z0)
        res = backend.solve()
        if res.status.ok:
            self.z = res.x
            self._keep(self._inputs(res.x))
        return res.status, res.iterations

    def _condition_bound(self, Su: np.ndarray, Qs: np.ndarray) -> float:
        """An upper bound on the condition number of the condensed Hessian 2 (Su' Q Su + R)
        of the predictions ``Su`` (N nx, N nu) under the stage weights ``Qs`` (N, nx, nx):
        its largest eigenvalue is at most sum_k |Q_k|_F |Su_k|_F^2 + |R|_2 (Su_k the rows
        of stage k), its smallest at least lambda_min(R). (Close to the condition number
        where it matters: a model that diverges along the plan makes Su nearly rank one.)"""
        q = (np.linalg.norm(Qs, axis=(1, 2)) if Qs is not self._Qs or self._q is None
             else self._q)
        if Qs is self._Qs:
            self._q = q  # (the fixed weights' norms, kept until set_terminal)
        rows = Su.reshape(self.N, -1)
        return (float(q @ np.square(rows).sum(axis=1)) + self._r_max) / self._r_min

    def _weights(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The stage weights Q_k (N, nx, nx) and linear terms l_k (N, nx) (None without an
        observable cost), the cost's observables linearised at the points P (N, nx)."""
        if self.cost is None:
            return self._Qs, None
        c, N, x_ref = self.cost, self.N, self.x_ref
        G = np.asarray(c.jacobian(P), dtype=float)  # (N, ng, nx)
        h = (np.asarray(c.features(P), dtype=float) - self._g_ref
             - np.einsum("kgi,ki->kg", G, P - x_ref))
        last = c.weight if c.terminal is None else c.terminal
        W = np.stack([c.weight] * (N - 1) + [last])  # (N, ng, ng)
        WG = np.matmul(W, G)
        Qs = self._Qs + np.matmul(G.transpose(0, 2, 1), WG)
        lin = np.einsum("kgi,kg->ki", WG, h)
        if not (np.isfinite(Qs).all() and np.isfinite(lin).all()):
            raise NumericalError("the observable cost along the plan overflows")
        return Qs, lin

    def _condense_tv(self, Sx: np.ndarray, Su: np.ndarray, w: np.ndarray, Qs: np.ndarray,
                     lin: np.ndarray | None) -> None:
        """The condensed cost, law and state rows of E = Sx e_0 + Su v + w under the stage
        weights ``Qs`` (N, nx, nx) and linear terms ``lin`` (N, nx) or None: ``Hc``, ``F``,
        ``G`` (the constant part of the gradient, one column), ``Kc``, ``Kd`` (with the
        shortcut), ``Su_b``, ``Sx_b``, ``Sd_b``; raises NumericalError when they overflow
        or Hc is not positive definite in floating point."""
        p, N, nx, nu = self.problem, self.N, self.nx, self.nu
        self.Sx, self.Su, self.Sd = Sx, Su, w[:, None]
        with np.errstate(over="ignore", invalid="ignore"):
            QSu = np.matmul(Qs, Su.reshape(N, nx, N * nu)).reshape(N * nx, N * nu)
            H = Su.T @ QSu
            H.reshape(N, nu, N, nu)[self._t, :, self._t, :] += p.R
            self.Hc = H + H.T  # 2 (Su' Q Su + R), exactly symmetric
            self.F = 2.0 * QSu.T @ Sx
            g = QSu.T @ w if lin is None else QSu.T @ w + Su.T @ lin.ravel()
            self.G = 2.0 * g[:, None]
        if not all(np.isfinite(M).all() for M in (self.Hc, self.F, self.G)):
            raise NumericalError("the condensed QP overflows along the plan")
        if self.shortcut:
            try:
                cho = scipy.linalg.cho_factor(self.Hc)
            except np.linalg.LinAlgError:
                raise NumericalError("the condensed Hessian is not positive definite") from None
            self.Kc, self.Kd = (scipy.linalg.cho_solve(cho, self.F),
                                scipy.linalg.cho_solve(cho, self.G))
            self._minus_Kc = -self.Kc
        else:
            self.Kd = np.zeros((N * nu, 1))
        rows = (nx * np.arange(N)[:, None] + self.idx).ravel()  # of E: the bounded states
        self.Su_b, self.Sx_b, self.Sd_b = self.Su[rows], self.Sx[rows], self.Sd[rows]

    def _plan_vectors(self) -> None:
        """The vectors of this QP's predictions at e_0 = 0 (CondensedQP's of the reference,
        its offset the one column ``Sd``; the boxes kept from :meth:`set_reference`)."""
        self.d = self._one
        self.kd = self.Kd[:, 0]
        Sdb_d = self.Sd_b[:, 0]
        self._row_lo, self._row_hi = self._rows[0] - Sdb_d, self._rows[1] - Sdb_d
        self._reference_vectors(*self._box)
        self.z, self._f = None, np.zeros(len(self._row_lo))

    def _keep(self, v: np.ndarray) -> None:
        """The plan the next call is relinearised along: the inputs of ``v`` clipped to the
        box and the states the linearised model predicts under ``v``."""
        p = self.problem
        U = np.minimum(np.maximum(self.u_ss + v.reshape(self.N, self.nu), p.u_min), p.u_max)
        X = np.empty((self.N + 1, self.nx))
        X[0] = self._x
        E = X[1:].reshape(-1)
        np.dot(self.Su, v, out=E)
        E += np.dot(self.Sx, self.e0)
        E += self.Sd[:, 0]
        X[1:] += self.x_ref
        self._traj = (X, U)

    def _soft_rows(self) -> bool:
        return self.backend.takes_soft_rows

    def forget(self) -> None:
        self.z = self._traj = None
        self._replanned = False

    def reset(self) -> None:
        self.forget()
        if self.backend.n is not None:
            self.backend.reset()

    def spawn(self) -> TimeVaryingQP:
        other = copy.copy(self)
        # (a back end not yet set up holds no solver state: a copy of it is a fresh one)
        other.backend = (self.backend.spawn() if self.backend.n is not None
                         else copy.copy(self.backend))
        other.forget()
        return other


def _same(z: np.ndarray) -> np.ndarray:
    """The QP's state as it is (a model with delays is not lifted further)."""
    return z


def _padded(W: np.ndarray, n: int) -> np.ndarray:
    """The weight W (m, m) of the measured state as one (n, n) of the embedded state: the
    past entries weigh nothing (W itself when m = n)."""
    out = np.zeros((n, n))
    out[: len(W), : len(W)] = W
    return out


def _open_past(bound: Any, name: str, nm: int, n: int) -> Any:
    """A state bound of the measured state (nm,) as one of the embedded state (n,): the
    past entries open (the bound as given when nm = n or it is None)."""
    if bound is None or nm == n:
        return bound
    full = np.full(n, -np.inf if name == "x_min" else np.inf)
    full[:nm] = np.broadcast_to(as_array(bound, name, finite=False), (nm,))
    return full


class RelinearizedMPC(Remembering):
    """``control(x, x_ref)``: the first input of the real-time iteration's plan (module
    docstring), on the MPC engine (its fallback, statuses, time budget, state limit, box
    tolerance).

    Parameters
    ----------
    model : KoopmanModel
        With time delays (``model.delays`` = k > 0) the controller keeps the history of its
        states and inputs (a fresh one on :meth:`spawn`, emptied on :meth:`reset`, as
        :class:`~mpc_koopman.control.mpc.LiftedMPC` does); ``control`` then takes the
        measured state (``model.measured_nx``,), and Q, ``terminal`` and the state bounds
        are of that state (the past entries weigh nothing and are not bounded).
    Q : array_like, (nx, nx)
    R : array_like, (nu, nu)
    horizon : int
        In [1, :data:`~mpc_koopman.control.mpc.formulation.MAX_HORIZON`], its QP within
        :func:`~mpc_koopman.control.mpc.check_size`'s limit.
    u_min, u_max : array_like, (nu,) or float
        A finite input box.
    terminal : "dare", None or array_like (nx, nx)
        Weight of the last predicted state: the discrete Riccati solution of Q, R on the
        model linearised at the reference (default: the linear MPC's terminal weight, which
        stands for the cost beyond a short horizon; recomputed when the reference changes),
        Q (None), or a given matrix.
    solver : str
        A name of :func:`solvers.available`.
    x_min, x_max, du_max, soft_state, slack_weight, time_budget, solver_options :
        As for :class:`~mpc_koopman.control.mpc.MPC`.
    fallback : controller, optional
        With ``control(x, x_ref)``; default none: the steady input at the reference (the
        model linearised there), clipped to the box.
    shortcut : bool
        Take the unconstrained optimum of the linearised QP when it meets every constraint.
    cost : ObservableCost, optional
        Weighted observables of the state added to the cost (Gauss-Newton).
    iterations : int
        QPs per call, in [1, :data:`MAX_ITERATIONS`]: 1 is the real-time iteration; more
        re-linearise at each new solution (a full SQP when they converge, stopping when the
        inputs move by under 1e-12).
    form : "ltv"
        A registered formulation of kind ``"time-varying"``.

    Attributes
    ----------
    As :class:`~mpc_koopman.control.mpc.engine.MPCEngine` (``status``, ``u_plan``, ...).

    Raises
    ------
    ArgumentError, DimensionError, TypeError, UnknownSolverError
        As :class:`~mpc_koopman.control.mpc.MPC`, an input box that is not finite, a bad
        ``iterations`` or ``cost``.
    """

    def __init__(self, model: Any, Q: Any, R: Any, horizon: int, u_min: Any, u_max: Any,
                 terminal: Any = "dare", solver: str = "daqp", x_min: Any = None,
                 x_max: Any = None, du_max: Any = None, soft_state: bool = True,
                 slack_weight: float = 1e3, time_budget: float | None = None,
                 fallback: Any = None, shortcut: bool = False,
                 solver_options: dict[str, Any] | None = None, form: str = "ltv",
                 cost: ObservableCost | None = None, iterations: int = 1) -> None:
        self.model, nx, nu = model, model.nx, model.nu
        delays = int(getattr(model, "delays", 0))
        nm = model.measured_nx if delays else nx  # the state the caller measures
        self.N = N = check_horizon(horizon)
        self.Q = _padded(check_symmetric_psd(as_array(Q, "Q", shape=(nm, nm)), "Q"), nx)
        self.R = check_symmetric_psd(as_array(R, "R", shape=(nu, nu)), "R", definite=True)
        self._dare = isinstance(terminal, str)
        if self._dare and terminal != "dare":
            raise ArgumentError(f"terminal must be 'dare', None or an (nx, nx) matrix, got "
                                f"{terminal!r:.40}")
        P = (self.Q if terminal is None or self._dare
             else _padded(as_array(terminal, "terminal", shape=(nm, nm)), nx))
        self.P = check_symmetric_psd(P, "terminal")
        x_min, x_max = (_open_past(b, name, nm, nx)
                        for b, name in ((x_min, "x_min"), (x_max, "x_max")))
        if delays and cost is not None:
            raise ArgumentError("an observable cost needs a model without delays")
        x_lo, x_hi, n_bounded, slack_weight = self._set_limits(u_min, u_max, x_min, x_max,
                                                               du_max, slack_weight, nx, nu)
        if not (np.isfinite(self.u_min).all() and np.isfinite(self.u_max).all()):
            raise ArgumentError("the re-linearised MPC needs a finite input box")
        iterations = int(check_scalar(iterations, "iterations", low=1, high=MAX_ITERATIONS,
                                      integer=True))
        if cost is not None and not isinstance(cost, ObservableCost):
            raise TypeError(f"cost must be an ObservableCost, got {type(cost).__name__}")
        self.cost = None if cost is None else cost.checked(nx)
        self.time_budget = time_budget = check_time_budget(time_budget)
        check_fallback(fallback)
        self.fallback, self.solver = fallback, solver
        form_cls = formulation_class(form, kind="time-varying")
        backend = make_backend(solver, solver_options, time_budget)
        check_size(nx, nu, N, n_bounded=n_bounded, rate_limit=self.du_max is not None,
                   soft=bool(soft_state), dense=backend.holds_dense, sparse=False,
                   soft_rows=backend.takes_soft_rows)
        self.form = form_cls.name
        # the sizes, weights and limits; the matrices of each call come from the model
        zeros = np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros(nx)
        problem = MPCProblem(*zeros, self.Q, self.R, self.P, N, self.u_min, self.u_max,
                             x_lo, x_hi, self.du_max, bool(soft_state), slack_weight)
        self._set_box(nm, nu)
        self._steady: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None
        qp = form_cls(problem, backend, model, bool(shortcut), self.cost, iterations)
        # with delays the QP's state is the embedded one, kept by a history (lifted.py)
        self._start(LiftedForm(qp, _same, nm, History(delays, nm, nu)) if delays else qp)

    def _steady_input(self, x_ref: np.ndarray) -> np.ndarray:
        """The steady input of the model linearised at ``x_ref`` (and the data's mean
        input), clipped to the box (kept for the last reference); with delays the input
        that holds the embedded state of ``x_ref`` at rest with itself in the history
        (:func:`~mpc_koopman.control.mpc.lifted.rest_input`)."""
        form = self.formulation
        if self._steady is None or not np.array_equal(x_ref, self._steady[0]):
            u_mean, history = self.model.z_mean[self.model.nx:], self._history()
            if history is None:
                lin = self.model.linearize(x_ref, u_mean)
                u_ss = np.clip(lin.steady_input(x_ref), self.u_min, self.u_max)
            else:  # the history's input is the steady input itself
                model = self.model

                def moved(u: np.ndarray) -> np.ndarray:
                    xa = history.at_rest(x_ref, u)
                    return model.linearize(xa, u).step(xa, u) - xa

                u_ss = np.clip(rest_input(moved, u_mean), self.u_min, self.u_max)
                lin = self.model.linearize(history.at_rest(x_ref, u_ss), u_mean)
            self._steady = (x_ref.copy(), u_ss, self._riccati(lin))
        if self._steady[2] is not None:
            tv = form.inner if isinstance(form, LiftedForm) else form
            cast(TimeVaryingQP, tv).set_terminal(self._steady[2])
        return self._steady[1]

    def _riccati(self, lin: Any) -> np.ndarray | None:
        """With ``terminal="dare"``: the Riccati weight of Q, R on the model ``lin``
        linearised at the reference (Q where it has none: not stabilisable), else None."""
        if not self._dare:
            return None
        try:
            P = lqr(lin.A, lin.B, self.Q, self.R)[1]
        except NumericalError:  # (RiccatiError)
            return self.Q
        return P
