"""Constrained finite-horizon MPC on an affine linear model, with any back end of :mod:`solvers`.

At each call, for state x and reference x_ref (u_ss: the model's steady input at x_ref)::

    minimise    sum_{t=0}^{N-1} (x_t - x_ref)' Q (x_t - x_ref) + (u_t - u_ss)' R (u_t - u_ss)
                + (x_N - x_ref)' P (x_N - x_ref)  [+ slack_weight * sum(s) + sum(s**2)]
    subject to  x_0 = x,  x_{t+1} = A x_t + B u_t + c,  u_min <= u_t <= u_max,
                x_min - s_t <= x_t <= x_max + s_t, s_t >= 0   (t = 1..N; s = 0 when hard)
                |u_t - u_{t-1}| <= du_max                      (u_{-1}: the last input given)

One engine (:class:`~mpc_koopman.control.mpc.engine.MPCEngine`: the back end, the warm start,
the fallback, the bounds, the time budget, the statuses) runs one formulation of the
registry (:data:`~mpc_koopman.control.mpc.formulation.FORMULATIONS`): :class:`MPC` the
condensed, sparse or cvxpy form of an affine model, :class:`~.lifted.LiftedMPC` those of a
lifted model, :class:`~.ltv.RelinearizedMPC` the time-varying form of a nonlinear one. What
``control`` returns is always finite and inside the box, and a :class:`solvers.Status` says
how it was found. docs/mpc.md: the forms, the protocol, statuses, errors, timings, how to add
a formulation.
"""

from mpc_koopman.control.mpc.controller import BOX_TOL, FORMS, MPC, STATE_LIMIT, UnknownSolverError
from mpc_koopman.control.mpc.formulation import (
    FORMULATIONS,
    MAX_HORIZON,
    MAX_QP_BYTES,
    check_horizon,
    check_size,
    formulation_names,
    register_formulation,
)
from mpc_koopman.control.mpc.lifted import LiftedMPC
from mpc_koopman.control.mpc.ltv import RelinearizedMPC

__all__ = ["MPC", "LiftedMPC", "RelinearizedMPC", "check_size", "check_horizon",
           "STATE_LIMIT", "MAX_QP_BYTES", "MAX_HORIZON", "BOX_TOL", "FORMS", "FORMULATIONS",
           "formulation_names", "register_formulation", "UnknownSolverError"]
