"""Re-linearised (time-varying) MPC on a nonlinear Koopman model.

At every call, the learned nonlinear map x+ = f(x, u) (a :class:`~mpc_koopman.KoopmanModel`
on the joint state, any basis) is linearised along the previous plan, shifted by one step:
the predicted states x_k under the plan's inputs u_k give A_k, B_k and c_k with
x_{k+1} ~ A_k x_k + B_k u_k + c_k (exact at the plan, :meth:`KoopmanModel.linearize`). One
condensed QP in the inputs U (N nu) follows, with the input box:

    min  sum_k (x_k - x_ref)' Q (x_k - x_ref) + (u_k - u_ss)' R (u_k - u_ss),  k = 1..N

(the last state's weight ``terminal``, Q by default), solved by a back end of :mod:`solvers`
(set up anew each call: the matrices change). The first plan is the steady input held. A
plan along which the model diverges (non-finite matrices) gives the steady input, status
``Status.NON_FINITE``, and the next call starts again from the steady input.
"""

import numpy as np

import solvers
from mpc_koopman.core.errors import ArgumentError, NumericalError
from mpc_koopman.core.validation import as_array, check_box, check_scalar, check_symmetric_psd

__all__ = ["RelinearizedMPC"]


class RelinearizedMPC:
    """``control(x, x_ref)``: the first input of the re-linearised plan (module docstring).

    Parameters
    ----------
    model : KoopmanModel
    Q : array_like, (nx, nx)
    R : array_like, (nu, nu)
    horizon : int
    u_min, u_max : array_like, (nu,) or float
    terminal : array_like, (nx, nx), optional
        Weight of the last predicted state (default Q).
    solver : str

    Attributes
    ----------
    status : solvers.Status or None
    u_plan : ndarray, (N, nu) or None
    """

    def __init__(self, model, Q, R, horizon, u_min, u_max, terminal=None, solver="daqp"):
        self.model, nx, nu = model, model.nx, model.nu
        self.N = int(check_scalar(horizon, "horizon", low=1, high=1000, integer=True))
        self.Q = check_symmetric_psd(as_array(Q, "Q", shape=(nx, nx)), "Q")
        self.R = check_symmetric_psd(as_array(R, "R", shape=(nu, nu)), "R", definite=True)
        P = self.Q if terminal is None else as_array(terminal, "terminal", shape=(nx, nx))
        self.P = check_symmetric_psd(P, "terminal")
        self.u_min, self.u_max = check_box(u_min, u_max, "u", nu)
        if not (np.isfinite(self.u_min).all() and np.isfinite(self.u_max).all()):
            raise ArgumentError("the re-linearised MPC needs a finite input box")
        if solver not in solvers.available():
            raise ArgumentError(f"solver {solver!r} is not installed; available: "
                                + ", ".join(solvers.available()))
        self.solver = solver
        self.status = self.u_plan = self._ref = None

    def reset(self):
        """Forget the plan (the next call starts from the steady input)."""
        self.status = self.u_plan = None

    def _steady(self, x_ref):
        if self._ref is None or not np.array_equal(x_ref, self._ref[0]):
            lin = self.model.linearize(x_ref, self.model.z_mean[self.model.nx:])
            u_ss = np.clip(lin.steady_input(x_ref), self.u_min, self.u_max)
            self._ref = (x_ref.copy(), u_ss)
        return self._ref[1]

    def control(self, x, x_ref):
        """The first input (nu,) of the plan from ``x`` (nx,) to ``x_ref`` (nx,)."""
        nx, nu, N = self.model.nx, self.model.nu, self.N
        x = as_array(x, "x", shape=(nx,))
        x_ref = as_array(x_ref, "x_ref", shape=(nx,))
        u_ss = self._steady(x_ref)
        if self.u_plan is None:
            plan = np.tile(u_ss, (N, 1))
        else:  # the previous plan, shifted, its last input held
            plan = np.vstack([self.u_plan[1:], self.u_plan[-1:]])
        # the states along the plan, and the model linearised at each of them
        Sx, Su, d = np.zeros((N, nx, nx)), np.zeros((N, nx, N, nu)), np.zeros((N, nx))
        Phi, G, off, xk = np.eye(nx), np.zeros((nx, N, nu)), np.zeros(nx), x
        Kx, jacobian = self.model.K_state.T, self.model.basis.jacobian
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                for k in range(N):
                    # KoopmanModel.linearize at (xk, u_k), its arithmetic without the
                    # LinearModel it builds, and the prediction reused for the next state
                    J = Kx @ jacobian(np.concatenate([xk, plan[k]]))
                    A, B = J[:, :nx], J[:, nx:]
                    x_next = self.model.predict(xk, plan[k])
                    Phi, G = A @ Phi, np.einsum("ij,jkl->ikl", A, G)
                    off = A @ off + (x_next - A @ xk - B @ plan[k])
                    G[:, k, :] += B
                    Sx[k], Su[k], d[k] = Phi, G, off
                    xk = x_next
        except NumericalError:
            if k == 0:  # the state itself: not the plan's fault (the shared step falls back)
                raise
            self.status, self.u_plan = solvers.Status.NON_FINITE, None  # diverged on the plan
            return u_ss.copy()
        Sx, Su = Sx.reshape(N * nx, nx), Su.reshape(N * nx, N * nu)
        weights = np.zeros((N * nx, N * nx))
        for k in range(N):
            weights[k * nx:(k + 1) * nx, k * nx:(k + 1) * nx] = self.P if k == N - 1 else self.Q
        Rbar = np.kron(np.eye(N), self.R)
        with np.errstate(over="ignore", invalid="ignore"):
            error0 = Sx @ x + d.ravel() - np.tile(x_ref, N)
            H = 2.0 * (Su.T @ weights @ Su + Rbar)
            q = 2.0 * (Su.T @ weights @ error0 - Rbar @ np.tile(u_ss, N))
        if not (np.isfinite(H).all() and np.isfinite(q).all()):  # a plan the model diverges on
            self.status, self.u_plan = solvers.Status.NON_FINITE, None
            return u_ss.copy()
        backend = solvers.get(self.solver)
        backend.setup(0.5 * (H + H.T), q, lb=np.tile(self.u_min, N), ub=np.tile(self.u_max, N))
        if backend.takes_primal_warm_start:
            backend.warm_start(x=plan.ravel())
        res = backend.solve()
        self.status = res.status
        if not res.status.ok or not np.isfinite(res.x).all():
            self.u_plan = None
            return u_ss.copy()
        self.u_plan = np.clip(res.x.reshape(N, nu), self.u_min, self.u_max)
        return self.u_plan[0].copy()
