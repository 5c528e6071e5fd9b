"""Re-linearised (time-varying) MPC on a nonlinear Koopman model: the ``"ltv"`` formulation
of the MPC engine.

At every call, the learned nonlinear map x+ = f(x, u) (a :class:`~mpc_koopman.KoopmanModel`
on the joint state, any basis) is linearised along the previous plan, shifted by one step:
the predicted states x_k under the plan's inputs u_k give A_k, B_k and c_k with
x_{k+1} ~ A_k x_k + B_k u_k + c_k (exact at the plan, :meth:`KoopmanModel.linearize`). The
predictions along the horizon are then affine in the inputs, E = Sx e_0 + Su v + w (e, v the
deviations from the reference and its steady input), and the problem is the condensed QP
of :class:`~mpc_koopman.control.mpc.condensed.CondensedQP` on those matrices: the input box,
the optional soft or hard state box and rate limit, the cost

    sum_k (x_k - x_ref)' Q (x_k - x_ref) + (u_k - u_ss)' R (u_k - u_ss),  k = 1..N

(the last state's weight ``terminal``, Q by default). The matrices change every call, so
the one back end of the controller is set up again with them each call (the vectors alone
change between calls of the fixed-matrix forms); it is warm-started from the shifted plan
where it takes a primal guess. The first plan (and the one after a fallback) is the steady
input held. A plan along which the model diverges (a prediction that leaves the float
range, matrices that overflow) is status ``NON_FINITE`` and the engine's fallback.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import scipy.sparse as sp

import solvers
from mpc_koopman.control.mpc.condensed import CondensedQP
from mpc_koopman.control.mpc.engine import (
    MPCEngine,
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
from mpc_koopman.core.errors import ArgumentError, NumericalError
from mpc_koopman.core.validation import (
    as_array,
    check_symmetric_psd,
)
from solvers import Status

__all__ = ["RelinearizedMPC", "TimeVaryingQP", "plan_matrices"]


def plan_matrices(model: Any, x: np.ndarray, plan: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The predictions of ``model`` (a KoopmanModel) from ``x`` (nx,) linearised along the
    inputs ``plan`` (N, nu): Sx (N*nx, nx), Su (N*nx, N*nu), d (N*nx,) with the states
    x_1..x_N ~ Sx x + Su U + d (U the plan's inputs stacked; exact at the plan).

    Raises
    ------
    NumericalError
        A prediction along the plan leaves the float range.
    """
    nx, (N, nu) = model.nx, plan.shape
    Sx, Su, d = np.zeros((N, nx, nx)), np.zeros((N, nx, N, nu)), np.zeros((N, nx))
    Phi, G, off, xk = np.eye(nx), np.zeros((nx, N, nu)), np.zeros(nx), x
    K, jacobian, transform = model.K_state, model.basis.jacobian, model.basis.transform
    Kx = K.T
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(N):
            # KoopmanModel.linearize at (xk, u_k), its arithmetic without the LinearModel it
            # builds, and the prediction reused for the next state (KoopmanModel.predict's
            # arithmetic, without its checks of shapes: the checks cost more than it)
            z = np.concatenate([xk, plan[k]])
            J = Kx @ jacobian(z)
            A, B = J[:, :nx], J[:, nx:]
            x_next = (transform(z[None]) @ K)[0]
            if not np.isfinite(x_next).all():
                raise NumericalError(f"the model's prediction along the plan leaves the float "
                                     f"range at step {k + 1}")
            Phi, G = A @ Phi, np.einsum("ij,jkl->ikl", A, G)
            off = A @ off + (x_next - A @ xk - B @ plan[k])
            G[:, k, :] += B
            Sx[k], Su[k], d[k] = Phi, G, off
            xk = x_next
    return Sx.reshape(N * nx, nx), Su.reshape(N * nx, N * nu), d.ravel()


class TimeVaryingQP(CondensedQP):
    """The condensed QP of ``problem`` with the predictions of ``model`` (a KoopmanModel)
    relinearised along the shifted plan at every :meth:`solve` (module docstring), on
    ``backend``, set up again per solve; ``problem.A``, ``B``, ``c`` are not used (the sizes,
    weights, boxes and limits are). With ``shortcut`` the unconstrained optimum of the
    linearised QP is taken when it meets every constraint."""

    name = "ltv"
    kind = "time-varying"
    _plan: np.ndarray | None  # the inputs (N, nu) the next call is relinearised along
    _x: Any  # the state of the last update (nx,)

    def __init__(self, problem: MPCProblem, backend: solvers.base.QPBackend, model: Any,
                 shortcut: bool = False) -> None:
        p = problem
        self.problem, self.backend, self.shortcut, self.model = p, backend, bool(shortcut), model
        self.nx, self.nu = p.B.shape
        self.N, self.idx = p.N, p.bounded
        self.x_min, self.x_max = p.x_min[self.idx], p.x_max[self.idx]
        self.soft = p.soft and len(self.idx) > 0
        self.n_slack = p.N * len(self.idx) if self.soft and not self._soft_rows() else 0
        self._D = None if p.du_max is None else (sp.eye(p.N * self.nu, format="csc")
                                                  - sp.eye(p.N * self.nu, k=-self.nu,
                                                           format="csc"))
        self._soft = None
        self.z = self.e0 = self._plan = self._x = None
        self._rate: tuple[Any, Any] = (None, None)

    # ---- the protocol --------------------------------------------------------------------
    def set_reference(self, x_ref: np.ndarray, u_ss: np.ndarray) -> None:
        self.x_ref, self.u_ss = x_ref, u_ss
        self.forget()

    def update(self, x: np.ndarray, u_prev: Any = None, rate0: Any = None) -> None:
        self._x, self._rate = x, (u_prev, rate0)

    def solve(self) -> tuple[Status, int]:
        N, nu = self.N, self.nu
        x, x_ref, u_ss = self._x, self.x_ref, self.u_ss
        if self._plan is None:  # the steady input held, or the last plan shifted
            plan = np.tile(u_ss, (N, 1))
        else:
            plan = np.vstack([self._plan[1:], self._plan[-1:]])
        self.z = None
        try:
            Sx, Su, d = plan_matrices(self.model, x, plan)
            with np.errstate(over="ignore", invalid="ignore"):
                # in deviations: E = Sx e_0 + Su v + w
                w = Sx @ x_ref + Su @ np.tile(u_ss, N) + d - np.tile(x_ref, N)
            if not np.isfinite(w).all():
                raise NumericalError("the plan's predictions overflow")
            self._condense(Sx, Su, w[:, None])
        except NumericalError:  # a plan the model diverges on
            return Status.NON_FINITE, 0
        self._build()
        self.m = 0 if self.A_con is None else self.A_con.shape[0]
        self._reference(x_ref, u_ss, np.ones(1))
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
        vectors = dict(q=self.q, l=self.l, u=self.u, lb=self.lb, ub=self.ub)
        try:
            install(backend, self.H, vectors, A=self.A_con, soft=self._soft, new_matrices=True)
        except solvers.NonFiniteDataError:
            return Status.NON_FINITE, 0
        except solvers.SolverException:  # (e.g. a solver that refuses the matrices)
            return Status.ERROR, 0
        if backend.takes_primal_warm_start:  # the shifted plan, in deviations
            guess = np.zeros(self.n)
            guess[: N * nu] = (plan - u_ss).ravel()
            backend.warm_start(x=guess)
        res = backend.solve()
        if res.status.ok:
            self.z = res.x
            self._keep(self._inputs(res.x))
        return res.status, res.iterations

    def _keep(self, v: np.ndarray) -> None:
        """The plan the next call is relinearised along: the inputs of ``v`` in the box."""
        p = self.problem
        self._plan = np.clip(self.u_ss + v.reshape(self.N, self.nu), p.u_min, p.u_max)

    def _soft_rows(self) -> bool:
        return self.backend.takes_soft_rows

    def forget(self) -> None:
        self.z = self._plan = None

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


class RelinearizedMPC(MPCEngine):
    """``control(x, x_ref)``: the first input of the re-linearised plan (module docstring),
    on the MPC engine (its fallback, statuses, time budget, state limit, box tolerance).

    Parameters
    ----------
    model : KoopmanModel
    Q : array_like, (nx, nx)
    R : array_like, (nu, nu)
    horizon : int
        In [1, :data:`~mpc_koopman.control.mpc.formulation.MAX_HORIZON`], its QP within
        :func:`~mpc_koopman.control.mpc.check_size`'s limit.
    u_min, u_max : array_like, (nu,) or float
        A finite input box.
    terminal : array_like, (nx, nx), optional
        Weight of the last predicted state (default Q).
    solver : str
        A name of :func:`solvers.available`.
    x_min, x_max, du_max, soft_state, slack_weight, time_budget, solver_options :
        As for :class:`~mpc_koopman.control.mpc.MPC`.
    fallback : controller, optional
        With ``control(x, x_ref)``; default none: the steady input at the reference (the
        model linearised there), clipped to the box.
    shortcut : bool
        Take the unconstrained optimum of the linearised QP when it meets every constraint.
    form : "ltv"
        A registered formulation of kind ``"time-varying"``.

    Attributes
    ----------
    As :class:`~mpc_koopman.control.mpc.engine.MPCEngine` (``status``, ``u_plan``, ...).

    Raises
    ------
    ArgumentError, DimensionError, TypeError, UnknownSolverError
        As :class:`~mpc_koopman.control.mpc.MPC`, and an input box that is not finite.
    """

    def __init__(self, model: Any, Q: Any, R: Any, horizon: int, u_min: Any, u_max: Any,
                 terminal: Any = None, solver: str = "daqp", x_min: Any = None,
                 x_max: Any = None, du_max: Any = None, soft_state: bool = True,
                 slack_weight: float = 1e3, time_budget: float | None = None,
                 fallback: Any = None, shortcut: bool = False,
                 solver_options: dict[str, Any] | None = None, form: str = "ltv") -> None:
        self.model, nx, nu = model, model.nx, model.nu
        self.N = N = check_horizon(horizon)
        self.Q = check_symmetric_psd(as_array(Q, "Q", shape=(nx, nx)), "Q")
        self.R = check_symmetric_psd(as_array(R, "R", shape=(nu, nu)), "R", definite=True)
        P = self.Q if terminal is None else as_array(terminal, "terminal", shape=(nx, nx))
        self.P = check_symmetric_psd(P, "terminal")
        x_lo, x_hi, n_bounded, slack_weight = self._set_limits(u_min, u_max, x_min, x_max,
                                                               du_max, slack_weight, nx, nu)
        if not (np.isfinite(self.u_min).all() and np.isfinite(self.u_max).all()):
            raise ArgumentError("the re-linearised MPC needs a finite input box")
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
        self._set_box(nx, nu)
        self._steady: tuple[np.ndarray, np.ndarray] | None = None
        self._start(form_cls(problem, backend, model, bool(shortcut)))

    def _steady_input(self, x_ref: np.ndarray) -> np.ndarray:
        """The steady input of the model linearised at ``x_ref`` (and the data's mean
        input), clipped to the box (kept for the last reference)."""
        if self._steady is None or not np.array_equal(x_ref, self._steady[0]):
            lin = self.model.linearize(x_ref, self.model.z_mean[self.model.nx:])
            u_ss = np.clip(lin.steady_input(x_ref), self.u_min, self.u_max)
            self._steady = (x_ref.copy(), u_ss)
        return self._steady[1]
