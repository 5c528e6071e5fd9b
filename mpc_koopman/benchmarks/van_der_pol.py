"""Korda and Mezic's forced Van der Pol oscillator (Automatica 2018), the analytic test
system of the lifted predictor: dx1 = 2 x2, dx2 = -0.8 x1 + 2 x2 - 10 x1^2 x2 + u, 0.01 s
steps (RK4 with the input held over the step), inputs in [-1, 1].

Their script (``VanDerPol.m`` of github.com/MilanKorda/KoopmanMPC) also fixes the test: a
3 s open-loop prediction from x0 = (0.5, 0.5) (:data:`KM_X0`) under the square wave
u_i = (-1)^round(i / 30) (:func:`square_wave`). Its RK4 takes the fourth stage from the
first (``k4 = f(x + dt k1)``, a slip of theirs); :func:`step` is the classical RK4, which
differs from theirs too little on the training trajectories to change the comparison
(docs/models.md).

The tracking test (:func:`tracking_errors`) has a reference of its own to compare with: the
nonlinear MPC on this true model, solved to convergence by SQP (:func:`oracle_tracking`),
the floors that the input bound sets for any controller (:func:`rise_bound`,
:func:`segment_optimum`, :func:`preview_optimum`) and the MPCs given preview of the reference
(:func:`preview_tracking`), all in :func:`oracle_table`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mpc_koopman.core.errors import ArgumentError, NumericalError

__all__ = ["DT", "KM_X0", "rk4", "step", "simulate", "episodes", "square_wave", "linearise",
           "TRACKING_REFERENCE", "local_linearisation", "fit_predictor", "tracking_errors",
           "TRACKING_Q", "TRACKING_R", "step_jacobian", "step_jacobian_complex", "plan_cost",
           "sqp_plan", "oracle_tracking", "preview_optimum", "segment_optimum", "rise_bound",
           "preview_tracking", "oracle_table"]

DT = 0.01
#: The initial state of Korda and Mezic's prediction figure.
KM_X0 = (0.5, 0.5)


def _f(X: np.ndarray, U: np.ndarray) -> np.ndarray:
    x1, x2 = X[..., 0], X[..., 1]
    return np.stack([2.0 * x2, -0.8 * x1 + 2.0 * x2 - 10.0 * x1**2 * x2 + U[..., 0]], axis=-1)


def rk4(f: Callable[[np.ndarray, np.ndarray], np.ndarray], X: np.ndarray, U: np.ndarray,
        dt: float) -> np.ndarray:
    """One classical RK4 step of dx/dt = f(x, u) from states X (..., nx), the inputs U
    (..., nu) held over the step of ``dt`` seconds."""
    k1 = f(X, U)
    k2 = f(X + dt / 2 * k1, U)
    k3 = f(X + dt / 2 * k2, U)
    k4 = f(X + dt * k3, U)
    result: np.ndarray = X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return result


def step(X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """One RK4 step of states X (..., 2) under inputs U (..., 1)."""
    return rk4(_f, X, U, DT)


def simulate(x0: ArrayLike, U: ArrayLike) -> np.ndarray:
    """States (n, T+1, 2) from starts x0 (n, 2) under inputs U (n, T, 1), together."""
    x, inputs = np.asarray(x0, dtype=float), np.asarray(U, dtype=float)
    X = [x]
    for t in range(inputs.shape[1]):
        x = step(x, inputs[:, t])
        X.append(x)
    return np.stack(X, axis=1)


def episodes(
    n: int = 1000, T: int = 200, seed: int = 0, U: ArrayLike | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` episodes [(X (T+1, 2), U (T, 1))] from starts uniform in [-1, 1]^2 under random
    inputs uniform in [-1, 1] (or the given U (n, T, 1)), simulated together."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n, 2))
    inputs = rng.uniform(-1.0, 1.0, (n, T, 1)) if U is None else np.asarray(U, dtype=float)
    X = simulate(x, inputs)
    return [(X[i], inputs[i]) for i in range(n)]


def square_wave(T: int, half_period: int = 30, amplitude: float = 1.0) -> np.ndarray:
    """Korda and Mezic's test input (T, 1): u_i = amplitude (-1)^round(i / half_period),
    with MATLAB's round (halves away from zero). At the default, +amplitude for steps 0-14,
    then the sign flips every 30 steps (0.3 s): a period of 0.6 s."""
    i = np.arange(T)
    return amplitude * np.where(np.floor(i / half_period + 0.5) % 2 == 0, 1.0, -1.0)[:, None]


def linearise(step_fn: Callable[[np.ndarray, np.ndarray], np.ndarray], x: np.ndarray,
              u: np.ndarray, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (nx, nx), B (nx, nu), c (nx,)): the discrete step ``step_fn`` (states (k, nx),
    inputs (k, nu) -> next states) linearised at (x (nx,), u (nu,)), x+ ~ A x + B u + c, by
    central differences of step ``h`` (all points in one batch)."""
    nx, n = len(x), len(x) + len(u)
    E = h * np.eye(n)
    points = np.concatenate([x, u])[None, :] + np.vstack([E, -E])
    nxt = step_fn(points[:, :nx], points[:, nx:])
    J = (nxt[:n] - nxt[n:]).T / (2 * h)
    A, B = J[:, :nx], J[:, nx:]
    return A, B, step_fn(x, u) - A @ x - B @ u


#: The tracking test's reference of x1: piecewise constant, 2 s (200 steps) each; each value
#: a steady state (x2 = 0, u = 0.8 x1 inside the input box).
TRACKING_REFERENCE = (0.5, -0.5, 0.8, 0.0)


#: The tracking test's weights (:func:`tracking_errors`, :func:`oracle_tracking`): 1 on x1
#: (and on the last x1), 0 on x2, 0.01 on u - u_ss.
TRACKING_Q, TRACKING_R = np.diag([1.0, 0.0]), 0.01


def local_linearisation() -> tuple[np.ndarray, np.ndarray]:
    """(A (2, 2), B (2, 1)): the oscillator linearised at the origin, the input held over a
    step (exact discretisation)."""
    import scipy.linalg

    Ac, Bc = np.array([[0.0, 2.0], [-0.8, 2.0]]), np.array([[0.0], [1.0]])
    E = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * DT)
    return E[:2, :2], E[:2, 2:]


def fit_predictor(n_centers: int = 100, n: int = 200, T: int = 1000, seed: int = 0) -> Any:
    """Korda and Mezic's lifted predictor (their Section 8.1): the state and ``n_centers``
    thin-plate RBFs with centres uniform in the unit box [-1, 1]^2, fitted on
    :func:`episodes` (``n`` trajectories of ``T`` steps, data seed ``seed``)."""
    from mpc_koopman.models.basis import RBF
    from mpc_koopman.models.lifted import fit_lifted

    centers = np.random.default_rng(seed + 1).uniform(-1.0, 1.0, (n_centers, 2))
    return fit_lifted(episodes(n, T, seed), RBF(centers=centers, kind="thinplate"), dt=DT)


def tracking_errors(predictor: Any = None, horizon: int = 100, steps_each: int = 200,
                    reference: tuple[float, ...] = TRACKING_REFERENCE
                    ) -> dict[str, dict[str, float]]:
    """RMS tracking error of x1 against ``reference`` (default :data:`TRACKING_REFERENCE`,
    each value held ``steps_each`` steps) under |u| <= 1 from the origin, and the median
    seconds per step, of the lifted MPC (``lifted``, on ``predictor``, default
    :func:`fit_predictor`), of the MPC on :func:`local_linearisation` (``linear``) and of the
    MPC on the true step linearised afresh at each step at the state and the last input
    (``local``, the L-MPC of their motor test, its time including the rebuild), all condensed
    on DAQP, weight 1 on x1 (and on the last x1), 0.01 on u (:data:`TRACKING_Q`,
    :data:`TRACKING_R`), N = ``horizon``; ``ratio``: the lifted RMS over each other's. BLAS
    runs on one thread (the products are small). Each MPC sees the current set point only,
    held over its horizon, as in Korda and Mezic's motor script (``yr = yrr(i+1)``).

    Korda and Mezic test Van der Pol's predictions only (their Section 8.1); this
    closed-loop test is the issue's. Every set point is a steady state on x2 = 0, where the
    steady-state gain of every linearisation is the true one, and the error is the
    transitions', spent at the input bound by every controller (docs/models.md): this test
    cannot tell the predictors apart much: the nonlinear MPC on the true oscillator and the
    input bound's floor (:func:`oracle_table`) bound what any predictor could gain. Their
    closed-loop comparison with a local linearisation is the bilinear motor's
    (:mod:`mpc_koopman.benchmarks.motor`)."""
    import time

    from threadpoolctl import threadpool_limits

    from mpc_koopman.control.mpc import MPC, LiftedMPC
    from mpc_koopman.models.linear import LinearModel

    lifted = fit_predictor() if predictor is None else predictor
    Q, R = TRACKING_Q, TRACKING_R * np.eye(1)

    def local(x: np.ndarray, u: np.ndarray) -> MPC:
        A, B, c = linearise(step, x, u)
        return MPC(LinearModel(A, B, c, dt=DT), Q, R, horizon, -1.0, 1.0, terminal=Q,
                   solver="daqp", form="condensed")

    fixed = {
        "lifted": LiftedMPC(lifted, Q, R, horizon, -1.0, 1.0, solver="daqp", form="condensed"),
        "linear": MPC(LinearModel(*local_linearisation(), dt=DT), Q, R, horizon, -1.0, 1.0,
                      terminal=Q, solver="daqp", form="condensed"),
    }
    refs = np.repeat(reference, steps_each)
    out: dict[str, dict[str, float]] = {}
    with threadpool_limits(1):
        for name in ("lifted", "linear", "local"):
            x, u, errors, times = np.zeros(2), np.zeros(1), [], []
            for r in refs:
                t0 = time.perf_counter()
                ctrl = fixed[name] if name in fixed else local(x, u)
                u = ctrl.control(x, np.array([r, 0.0]))
                times.append(time.perf_counter() - t0)
                x = step(x, u)
                errors.append(x[0] - r)
            out[name] = {"rms": float(np.sqrt(np.mean(np.square(errors)))),
                         "step_s": float(np.median(times))}
    out["ratio"] = {k: out["lifted"]["rms"] / out[k]["rms"] for k in ("linear", "local")}
    return out


# -- the oracle: nonlinear MPC on the true oscillator (issue 25) --------------------------

def _jf(X: np.ndarray) -> np.ndarray:
    """df/dx (..., 2, 2) of the oscillator at states X (..., 2) (df/du is (0, 1))."""
    x1, x2 = X[..., 0], X[..., 1]
    J = np.zeros(X.shape + (2,))
    J[..., 0, 1] = 2.0
    J[..., 1, 0] = -0.8 - 20.0 * x1 * x2
    J[..., 1, 1] = 2.0 - 10.0 * x1**2
    return J


def step_jacobian(X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The analytic Jacobians of :func:`step` at states X (n, 2) and inputs U (n, 1): (A (n,
    2, 2), B (n, 2, 1)), the derivatives carried through the four RK4 stages (forward mode,
    all points in one batch)."""
    n = len(X)
    D = np.zeros((n, 2, 3))  # d(stage point)/d(x, u)
    D[:, :, :2] = np.eye(2)
    Du = np.zeros((n, 2, 3))  # df/du, the input held over the step
    Du[:, 1, 2] = 1.0
    k = _f(X, U)
    dk = _jf(X) @ D + Du
    total_k, total_dk = k.copy(), dk.copy()
    for c, w in ((DT / 2, 2.0), (DT / 2, 2.0), (DT, 1.0)):
        P, DP = X + c * k, D + c * dk
        k, dk = _f(P, U), _jf(P) @ DP + Du
        total_k += w * k
        total_dk += w * dk
    J = D + DT / 6 * total_dk
    return J[:, :, :2], J[:, :, 2:]


def step_jacobian_complex(X: np.ndarray, U: np.ndarray, h: float = 1e-30
                          ) -> tuple[np.ndarray, np.ndarray]:
    """The Jacobians of :func:`step` as :func:`step_jacobian` gives them, by the complex step
    (Im step(z + i h e_j) / h: no subtraction, so exact to rounding for any small ``h``), all
    points and directions in one batch; the independent check of the analytic ones."""
    Z = np.concatenate([X, U], axis=1).astype(complex)
    P = np.repeat(Z[:, None, :], 3, axis=1) + 1j * h * np.eye(3)[None]
    J = step(P[..., :2], P[..., 2:]).imag / h  # (n, 3 directions, 2)
    J = np.swapaxes(J, 1, 2)
    return J[:, :, :2], J[:, :, 2:]


def plan_cost(x0: np.ndarray, U: np.ndarray, refs: np.ndarray, Q: np.ndarray = TRACKING_Q,
              R: float = TRACKING_R) -> np.ndarray:
    """The tracking cost of input sequences U (m, N) from the state x0 (2,) on the true step:
    sum_k e_k' Q e_k (k = 1..N, e_k = x_k - (refs[k-1], 0)) + R sum_k (u_k - 0.8 refs[k])^2
    (k = 0..N-1, 0.8 r the steady input of the set point x1 = r), (m,), one batched
    rollout."""
    X = simulate(np.repeat(x0[None], len(U), axis=0), U[:, :, None])[:, 1:]
    return _cost(X, U, np.stack([refs, np.zeros_like(refs)], axis=-1), Q, R)


def _cost(X: np.ndarray, U: np.ndarray, Xr: np.ndarray, Q: np.ndarray, R: float
          ) -> np.ndarray:
    """:func:`plan_cost` (m,) of the predicted states X (m, N, 2) under U (m, N), the
    reference states Xr (N, 2)."""
    E = X - Xr
    cost: np.ndarray = (np.einsum("mki,ij,mkj->m", E, Q, E)
                        + R * np.sum((U - 0.8 * Xr[:, 0]) ** 2, axis=1))
    return cost


def sqp_plan(x0: ArrayLike, U0: ArrayLike, refs: ArrayLike, Q: np.ndarray = TRACKING_Q,
             R: float = TRACKING_R, tol: float = 1e-6, max_iter: int = 200
             ) -> tuple[np.ndarray, dict[str, float]]:
    """The optimal input sequence U (N,) from x0 (2,) on the true oscillator: the minimiser
    of :func:`plan_cost` under |u| <= 1, by sequential quadratic programming from U0 (N,).

    Each iteration rolls the plan out on :func:`step`, takes the exact Jacobians along it
    (:func:`step_jacobian`), the sensitivities Su of the predicted states to the inputs
    (:func:`~mpc_koopman.control.mpc.ltv.plan_matrices`) and solves the Gauss-Newton QP in
    the step dU (H = Su' Q Su + R I, gradient Su' Q e + R (U - u_ss), the box on U + dU) on
    DAQP, then backtracks (Armijo, halving) on the true cost. The gradient is exact, so a
    zero step is a KKT point of the nonlinear problem: it stops when max |dU| <= ``tol``.
    refs (N,) is the set point of x1 at the predicted states 1..N (constant for an MPC
    without preview).

    Returns
    -------
    U : np.ndarray, (N,)
        The plan.
    info : dict
        ``iterations``, ``step`` (the last QP step's max |dU|), ``kkt`` (max |U -
        clip(U - g)|, g the cost's gradient), ``cost``, ``converged`` (1.0 or 0.0).
    """
    import solvers
    from mpc_koopman.control.mpc.ltv import plan_matrices

    x0 = np.asarray(x0, dtype=float)
    U = np.clip(np.asarray(U0, dtype=float).copy(), -1.0, 1.0)
    refs = np.asarray(refs, dtype=float)
    N = len(U)
    Xr = np.stack([refs, np.zeros(N)], axis=-1)
    alphas = 0.5 ** np.arange(31)
    qp = solvers.get("daqp")
    X = simulate(x0[None], U[None, :, None])[0]
    cost = float(_cost(X[None, 1:], U[None], Xr, Q, R)[0])
    info: dict[str, float] = {}
    for it in range(1, max_iter + 1):
        A, B = step_jacobian(X[:-1], U[:, None])
        _, Su, _ = plan_matrices(A, B, np.zeros((N, 2)))
        S = Su.reshape(N, 2, N)
        QS = np.einsum("ij,kjn->kin", Q, S)
        H = np.einsum("kim,kin->mn", S, QS) + R * np.eye(N)
        g = np.einsum("kin,ki->n", QS, X[1:] - Xr) + R * (U - 0.8 * refs)
        kkt = float(np.max(np.abs(U - np.clip(U - g, -1.0, 1.0))))
        qp.setup(H, g, lb=-1.0 - U, ub=1.0 - U)
        res = qp.solve()
        if not res.status.ok:
            raise NumericalError(f"benchmarks/van_der_pol.py: the oracle's QP: {res.status}")
        dU = res.x
        size = float(np.max(np.abs(dU)))
        info = {"iterations": float(it), "step": size, "kkt": kkt, "cost": cost,
                "converged": 1.0}
        if size <= tol:
            return U, info
        # dU minimises a convex model of the cost whose gradient at 0 is g (half the cost's):
        # g' dU < 0, and the batch of step lengths is one rollout
        Us = np.clip(U[None] + alphas[:, None] * dU[None], -1.0, 1.0)
        Xs = simulate(np.repeat(x0[None], len(alphas), axis=0), Us[:, :, None])
        trial = _cost(Xs[:, 1:], Us, Xr, Q, R)
        ok = np.nonzero(trial <= cost + 1e-4 * alphas * (2.0 * g @ dU))[0]
        if len(ok) == 0:  # no descent left even at rounding's scale
            info["converged"] = 0.0
            return U, info
        U, X, cost = Us[ok[0]], Xs[ok[0]], float(trial[ok[0]])
    info["converged"] = 0.0
    return U, info


def oracle_tracking(horizon: int = 100, steps_each: int = 200,
                    reference: tuple[float, ...] = TRACKING_REFERENCE, tol: float = 1e-6,
                    preview: bool = False) -> dict[str, float]:
    """The closed loop of :func:`tracking_errors` under the nonlinear MPC on the true
    oscillator (the oracle): at every step :func:`sqp_plan` from the measured state, warm
    started from the last plan shifted by one step, to convergence, on the same cost
    (:data:`TRACKING_Q`, :data:`TRACKING_R`, terminal weight Q), horizon, input bound,
    reference and sampling; its first input is applied to :func:`step`. The reference over
    the horizon is the current set point held, as the MPCs of :func:`tracking_errors` see it,
    or with ``preview`` the reference's own next ``horizon`` values (the last held past its
    end): what knowing the switches ahead is worth.

    Returns ``rms`` (x1 against the reference, as :func:`tracking_errors`), ``step_s`` (the
    median seconds of a step's SQP), ``iterations_median`` / ``iterations_max`` (SQP
    iterations a step), ``unconverged`` (steps that reached the iteration cap) and ``kkt_max``
    (the largest KKT residual at a returned plan)."""
    import time

    from threadpoolctl import threadpool_limits

    refs = np.repeat(reference, steps_each)
    x, plan = np.zeros(2), np.full(horizon, 0.8 * refs[0])
    errors, times, iters, kkts, unconverged = [], [], [], [], 0
    with threadpool_limits(1):
        for t, r in enumerate(refs):
            t0 = time.perf_counter()
            window = (refs[np.minimum(t + np.arange(horizon), len(refs) - 1)] if preview
                      else np.full(horizon, r))
            plan, info = sqp_plan(x, plan, window, tol=tol)
            times.append(time.perf_counter() - t0)
            iters.append(info["iterations"])
            kkts.append(info["kkt"])
            unconverged += info["converged"] == 0.0
            x = step(x, plan[:1])
            errors.append(x[0] - r)
            plan = np.append(plan[1:], plan[-1])
    return {"rms": float(np.sqrt(np.mean(np.square(errors)))),
            "step_s": float(np.median(times)),
            "iterations_median": float(np.median(iters)), "iterations_max": float(max(iters)),
            "unconverged": float(unconverged), "kkt_max": float(max(kkts))}


def _starts(levels: tuple[float, ...], steps_each: int) -> list[tuple[float, float, int]]:
    """(from, to, first step) of each transition of the reference from the origin."""
    full = (0.0,) + tuple(levels)
    return [(full[i], full[i + 1], i * steps_each) for i in range(len(levels))]


def preview_optimum(steps_each: int = 200, reference: tuple[float, ...] = TRACKING_REFERENCE,
                    R: float = TRACKING_R, starts: list[np.ndarray] | None = None
                    ) -> dict[str, float]:
    """The best any controller can do on the whole reference: the open-loop optimum of the
    tracking cost (:func:`plan_cost`, weight ``R`` on u - u_ss) over all its steps at once
    from the origin under |u| <= 1 (:func:`sqp_plan`), knowing every switch ahead. The
    problem is not convex, so it is solved from each start (input sequences (T,); by default
    the steady inputs, and the steady inputs shifted earlier by 0.25, 0.5 and 1 s) and the
    lowest cost kept. Returns its ``rms`` (x1 against the reference, as
    :func:`tracking_errors`), ``cost``, ``iterations`` and the number of ``starts``."""
    refs = np.repeat(reference, steps_each)
    if starts is None:
        ahead = np.arange(len(refs))
        starts = [0.8 * refs[np.minimum(ahead + k, len(refs) - 1)] for k in (0, 25, 50, 100)]
    best: tuple[np.ndarray, dict[str, float]] | None = None
    for U0 in starts:
        U, info = sqp_plan(np.zeros(2), U0, refs, R=R, max_iter=500)
        if best is None or info["cost"] < best[1]["cost"]:
            best = (U, info)
    assert best is not None
    U, info = best
    X = simulate(np.zeros((1, 2)), U[None, :, None])[0, 1:]
    return {"rms": float(np.sqrt(np.mean((X[:, 0] - refs) ** 2))), "cost": info["cost"],
            "iterations": info["iterations"], "starts": float(len(starts))}


def segment_optimum(steps_each: int = 200, reference: tuple[float, ...] = TRACKING_REFERENCE,
                    R: float = TRACKING_R) -> dict[str, float]:
    """The best a controller that sees only the current set point can do on each segment
    from rest: for each transition a -> b, the open-loop optimum of :func:`plan_cost` over
    the ``steps_each`` steps of b from the steady state (a, 0) (:func:`sqp_plan`, from the
    steady input and from the bang-bang start u = sign(b - a) until halfway, the lower cost
    kept). A controller without preview that sits at the steady state when a switch comes
    cannot beat it. Returns the ``rms`` over all segments and each segment's (``rms_i``)."""
    errors = []
    out: dict[str, float] = {}
    for i, (a, b, _) in enumerate(_starts(reference, steps_each)):
        refs, x0 = np.full(steps_each, b), np.array([a, 0.0])
        bang = np.where(np.arange(steps_each) < steps_each // 2, np.sign(b - a), 0.8 * b)
        plans = [sqp_plan(x0, U0, refs, R=R, max_iter=500) for U0 in (0.8 * refs, bang)]
        U, _ = min(plans, key=lambda p: p[1]["cost"])
        e = simulate(x0[None], U[None, :, None])[0, 1:, 0] - b
        out[f"rms_{i}"] = float(np.sqrt(np.mean(e**2)))
        errors.append(e)
    out["rms"] = float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))
    return out


def rise_bound(steps_each: int = 200, reference: tuple[float, ...] = TRACKING_REFERENCE
               ) -> dict[str, float]:
    """The input bound's own floor on the error, from rest at each switch: for each
    transition a -> b from the steady state (a, 0), the x1 farthest towards b that any input
    with |u| <= 1 reaches at each step t (the maximum over every bang-bang sequence with at
    most two switches, one batched rollout: maximising x1(t) has bang-bang solutions, the
    costate's input component never vanishing on an interval), so |x1(t) - b| >= the distance
    still left at t, whatever the controller. Returns ``rms`` (that floor over the whole
    reference), ``rise_i`` (the first step at which x1 can reach b, seconds) and ``rms_i``
    per segment. It ignores that x1 must also stop at b, so it is below
    :func:`segment_optimum`."""
    T = steps_each
    t1, t2 = np.triu_indices(T + 1)
    t = np.arange(T)
    out: dict[str, float] = {}
    gaps = []
    for i, (a, b, _) in enumerate(_starts(reference, steps_each)):
        s = np.sign(b - a)
        family = []
        for first in (s, -s):  # first, then -first from t1, then first again from t2
            family.append(np.where(t[None] < t1[:, None], first,
                                   np.where(t[None] < t2[:, None], -first, first)))
        U = np.concatenate(family)
        X = simulate(np.repeat([[a, 0.0]], len(U), axis=0), U[:, :, None])[:, 1:, 0]
        reach = (X * s).max(axis=0) * s  # the farthest x1 towards b at each step
        gap = np.maximum(0.0, (b - reach) * s)
        arrived = np.nonzero(gap == 0.0)[0]
        out[f"rise_{i}"] = float((arrived[0] + 1) * DT) if len(arrived) else float("inf")
        out[f"rms_{i}"] = float(np.sqrt(np.mean(gap**2)))
        gaps.append(gap)
    out["rms"] = float(np.sqrt(np.mean(np.concatenate(gaps) ** 2)))
    return out


def preview_tracking(kind: str, predictor: Any = None, horizon: int = 100,
                     steps_each: int = 200, reference: tuple[float, ...] = TRACKING_REFERENCE,
                     preview: bool = True) -> dict[str, float]:
    """The closed loop of :func:`tracking_errors`'s MPC ``kind`` (``lifted``, ``linear`` or
    ``local``: the same predictors) given the reference's next ``horizon`` values (the last
    held past its end), which the project's MPCs, taking one reference state, cannot be:
    the condensed QP of the affine predictor z+ = A z + B u + c (x1 = z_0; the lifted
    model's, the linearisation at the origin's, or the true step's linearised afresh at the
    state and the last input), weight Q_11 on x1 - r at every predicted step and R on
    u - 0.8 r (0.8 r the true steady input; the project's MPCs take their model's), |u| <= 1,
    on DAQP. With ``preview`` False the window is the current set point held: the check that
    this loop is the project's MPC. Returns ``rms`` (as :func:`tracking_errors`)."""
    import solvers
    from mpc_koopman.control.mpc.ltv import plan_matrices

    if kind not in ("lifted", "linear", "local"):
        raise ArgumentError(f"benchmarks/van_der_pol.py: kind {kind!r}: lifted, linear or local")
    N, R = horizon, TRACKING_R
    q = TRACKING_Q[0, 0]

    def rows(A: np.ndarray, B: np.ndarray, c: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x1's rows of the stacked predictions: Sx1 (N, nz), Su1 (N, N), w1 (N,)."""
        nz = len(A)
        Sx, Su, w = plan_matrices(np.repeat(A[None], N, axis=0), np.repeat(B[None], N, axis=0),
                                  np.repeat(c[None], N, axis=0))
        return Sx[::nz], Su[::nz], w[::nz]

    lift: Callable[[np.ndarray], np.ndarray] | None = None  # z = x unless lifted
    fixed = None
    if kind == "lifted":
        model = fit_predictor() if predictor is None else predictor
        lift = model.lift
        fixed = rows(model.A, model.B, model.c)
    elif kind == "linear":
        A0, B0 = local_linearisation()
        fixed = rows(A0, B0, np.zeros(2))
    refs = np.repeat(reference, steps_each)
    qp = solvers.get("daqp")
    x, u, errors = np.zeros(2), np.zeros(1), []
    for t, r in enumerate(refs):
        Sx1, Su1, w1 = fixed if fixed is not None else rows(*linearise(step, x, u))
        window = (refs[np.minimum(t + np.arange(N), len(refs) - 1)] if preview
                  else np.full(N, r))
        H = q * Su1.T @ Su1 + R * np.eye(N)
        z = x if lift is None else lift(x)
        g = q * Su1.T @ (Sx1 @ z + w1 - window) - R * 0.8 * window
        qp.setup(H, g, lb=-np.ones(N), ub=np.ones(N))
        res = qp.solve()
        if not res.status.ok:
            raise NumericalError(f"benchmarks/van_der_pol.py: the {kind} preview QP: "
                                 f"{res.status}")
        u = res.x[:1]
        x = step(x, u)
        errors.append(x[0] - r)
    return {"rms": float(np.sqrt(np.mean(np.square(errors))))}


def oracle_table(long_horizon: int = 300) -> dict[str, dict[str, float]]:
    """Every row of the oracle comparison in one process: the three MPCs of
    :func:`tracking_errors` (``lifted``, ``linear``, ``local``), the oracle
    (:func:`oracle_tracking`) at the same horizon and at ``long_horizon``, the floors without
    preview (:func:`segment_optimum`, :func:`rise_bound`); then with preview, the three MPCs
    (:func:`preview_tracking`), the oracle and the floor of every controller
    (:func:`preview_optimum`). Each row's ``ratio`` is its RMS over the L-MPC's
    (``local``), ``ratio_same_info`` over the L-MPC's given the same knowledge of the
    reference (``local, preview`` for the rows with preview)."""
    model = fit_predictor()
    base = tracking_errors(model)
    rows: dict[str, dict[str, float]] = {k: base[k] for k in ("lifted", "linear", "local")}
    rows["oracle"] = oracle_tracking()
    rows[f"oracle N={long_horizon}"] = oracle_tracking(horizon=long_horizon)
    rows["segment optimum"] = segment_optimum()
    rows["rise bound"] = rise_bound()
    seeing = {f"{k}, preview": preview_tracking(k, model) for k in ("lifted", "linear", "local")}
    seeing["oracle, preview"] = oracle_tracking(preview=True)
    seeing["preview optimum"] = preview_optimum()
    for row in rows.values():
        row["ratio"] = row["ratio_same_info"] = row["rms"] / base["local"]["rms"]
    for row in seeing.values():
        row["ratio"] = row["rms"] / base["local"]["rms"]
        row["ratio_same_info"] = row["rms"] / seeing["local, preview"]["rms"]
    return rows | seeing
