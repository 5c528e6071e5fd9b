"""``"qpsolvers:<name>"``: any solver that qpsolvers finds, through ``qpsolvers.solve_problem``.

qpsolvers has no persistent workspace, so every solve hands the whole problem over again;
the previous solution is passed as ``initvals`` (not to ProxQP, SCS, HiGHS, Clarabel and other
solvers that cannot use it). qpsolvers reports only found / not found, so a failure maps to
``Status.ERROR`` (infeasibility is not told apart, but for ProxQP's closest feasible answers,
below) and the iteration count is -1 (unknown).

Settings. The generic ones are translated for the solvers whose names of them
:func:`~solvers.wrapped.generic_names` knows. PIQP and ProxQP have no ``time_limit``: their
iteration caps, 250 and 100 outer iterations here, bound a solve, and ``time_limit`` sizes
that cap from the first solve on, as for the back ends ``piqp`` and ``proxqp``
(:meth:`~solvers.base.QPBackend._capped_solve`: a first run of one iteration measures the
pace; here each run starts afresh, qpsolvers keeping nothing). Any other solver refuses
``tol`` and ``max_iter`` and ignores ``time_limit`` (a caller such as the MPC discards a
solve that took longer). The native settings are tried on a
one-variable problem when the back end is built (HiGHS, which refuses a value only by a
status that qpsolvers ignores, on its options first), so a value the solver refuses is a
:class:`~solvers.errors.SettingError` then.

Four solvers need more than their defaults on hard problems (the state-bounded MPC of
``mpc-koopman bench mpc``: soft state bounds, an exact penalty of weight 1e3):

* ProxQP's test of primal infeasibility (its ``eps_primal_inf``, 1e-4, which qpsolvers'
  one-shot call cannot set) fires on such feasible problems, and ProxQP stops. It runs
  here with ``primal_infeasibility_solving``: it goes on, solving the closest feasible
  problem, and reports "solved closest primal feasible" when the test fired (qpsolvers: not
  found); such an answer is checked (below): ``SOLVED`` when it passes, ``INFEASIBLE`` when
  it violates a constraint by more than :data:`_INFEASIBLE` (the problem is infeasible),
  else ``SOLVED_INACCURATE``. (One that stalls at the iteration cap is an error.)
* HiGHS's QP solver rounds the entries below 1e-4 of its starting point (the phase-1
  vertex) to zero, so that an equality row with a right-hand side that small (the sparse
  MPC's dynamics rows, which carry the model's offset d) stays violated: a solve error.
  HiGHS's own power-of-two user scaling of the bounds (so of the solution) and of the
  objective, by 2**:data:`_HIGHS_SCALE` both (the Hessian unchanged), moves that threshold
  to 1e-4 / 2**14 = 6e-9 in the problem's units; the feasibility tolerances (HiGHS's
  defaults, ``tol`` or native values) are scaled with it so that they keep their meaning.
* SCS stops on residuals relative to the problem's data: the dual one to eps_rel times the
  largest of |P x|, |A'y| and |c| (there as large as the slack weight), the gap to eps_rel
  times |objective|. With a relative tolerance alone it reported "solved" (its own status,
  which qpsolvers passes on as found) with a dual residual that, on the late inputs (cost
  curvature 2 R, little effect on the states), is a large error in them; no threshold on its
  residuals, or on the check below, told those answers from the right ones (the error
  follows the problem's conditioning, not the residual). So SCS runs here with an absolute
  tolerance, eps_abs = 1e-8 and eps_rel = 1e-10 (docs/mpc.md has what that gave and cost).
  An answer that stops at the iteration cap is SCS's "solved (inaccurate)", not found: an
  error.
* OSQP stops on a dual residual relative to the largest of |P x|, |q| and |A'y| (there
  as large as the slack weight and more), so its answers can be far off. When its
  polishing then fails OSQP reports the ADMM iterate as solved, farther still from the
  solution (docs/mpc.md has the figures). Its answers are checked (below) and one that does
  not pass is ``SOLVED_INACCURATE``.

The check (:func:`_kkt_errors`, a small cost beside the solve): the largest violation of a
constraint, each relative to 1 + the larger of its bound and its row's value, and the dual
residual |P x + q + G'z + A'y + z_box|, the multipliers of the wrong sign and the
complementarity (multiplier times slack) relative to 1 + the largest term of the dual
residual (times 1 + the largest of |x|, |G x|, |h|, |A x|, |b| for the complementarity), of
the answer and the multipliers qpsolvers returns;
both within :data:`_CHECKED` is a verified solution (a polished OSQP answer passes it by
orders of magnitude, an ADMM iterate does not; docs/mpc.md).
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp

from solvers.base import QPBackend, Status, brief, dense, with_inf
from solvers.errors import SettingError
from solvers.wrapped import generic_names, setting_names

__all__ = ["QpsolversBackend"]

#: HiGHS's user scaling exponent of the bounds and of the objective (see the module docstring).
_HIGHS_SCALE = 14
# Tighter than the solvers' defaults so that every back end agrees with the reference; and
# iteration caps where the solver's own let a solve run for minutes.
_DEFAULTS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": True, "max_iter": 20000},
    # SCS: see the module docstring (a relative tolerance alone let some of the hard
    # problems' answers, reported solved, lie far off; docs/mpc.md)
    "scs": {"eps_abs": 1e-8, "eps_rel": 1e-10, "max_iters": 20000},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 100,
               "primal_infeasibility_solving": True},
    "highs": {"output_flag": False, "qp_iteration_limit": 10000,
              "user_bound_scale": _HIGHS_SCALE, "user_objective_scale": _HIGHS_SCALE},
}
#: Solvers whose answers reported found are checked (see the module docstring).
_CHECK = {"osqp"}
#: The largest relative primal and dual errors of a verified solution (:func:`_kkt_errors`).
_CHECKED = 1e-8
#: The relative primal error beyond which ProxQP's closest feasible answer means infeasible.
_INFEASIBLE = 1e-6
# Solvers given no initvals: those that warn when given initvals they cannot use, and
# ProxQP and SCS (SCS 3.4 with qpsolvers 4.13 takes them; docs/rollout.md), whose answers
# move within their tolerance when warm-started (a solve would then depend on the one before it,
# and a reset or a second instance answer otherwise).
_NO_WARM_START = {"highs", "clarabel", "cvxopt", "ecos", "quadprog", "proxqp", "scs"}


class QpsolversBackend(QPBackend):
    """qpsolvers dispatch to ``solver``; settings as the module docstring says."""

    # (a failure is "time_limit" when the solver had a time limit and the solve reached it)
    # ("inaccurate": an answer that fails the check; "infeasible": ProxQP's closest feasible)
    STATUS_MAP = {True: Status.SOLVED, False: Status.ERROR, "time_limit": Status.TIME_LIMIT,
                  "inaccurate": Status.SOLVED_INACCURATE, "infeasible": Status.INFEASIBLE}
    takes_primal_warm_start = True
    updates_exactly = True  # (the vectors are read at each solve)

    def __init__(self, solver: str, **settings: Any) -> None:
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.holds_dense = solver not in qpsolvers.sparse_solvers
        self._to = dense if self.holds_dense else sp.csc_matrix  # the matrices' form
        self.generic_names = generic_names(solver) or ((), None, None)
        super().__init__(**settings)
        tols, iter_name, time_name = self.generic_names
        if (self.tol is not None and not tols) or (self.max_iter is not None and not iter_name):
            raise SettingError(f"{self.name}: no translation of tol or max_iter is known for "
                               "this solver; pass its own setting instead")
        self._kwargs = {**_DEFAULTS.get(solver, {}), **self._translated()}
        if solver == "highs":
            self._kwargs = _highs_scaled_tolerances(self._kwargs)
        self._timed = self.time_limit is not None and time_name is not None
        # PIQP and ProxQP: time_limit sizes the iteration cap (their own defaults: 250, 100)
        self._capped = self.time_limit is not None and time_name is None and bool(iter_name)
        self._cap = self._kwargs.get(iter_name, 250)
        self._closest = None  # ProxQP's status of a closest feasible answer
        if solver == "proxqp":
            from proxsuite import proxqp

            self._closest = proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE

    def native_settings(self) -> frozenset[str] | None:
        return setting_names(self.solver)

    def _check_values(self, native):
        if not native:
            return
        if self.solver == "highs":  # HiGHS refuses by a status, which qpsolvers ignores
            import highspy

            scratch = highspy.Highs()
            scratch.setOptionValue("output_flag", False)
            for key, value in native.items():
                if scratch.setOptionValue(key, value) != highspy.HighsStatus.kOk:
                    raise SettingError(f"{self.name}: setting {key} = {brief(value)} refused "
                                       "by the solver")
        # the problem the settings are tried on: min 0.5 z^2 subject to -1 <= z <= 1
        probe = qpsolvers.Problem(self._to(np.eye(1)), np.zeros(1), lb=-np.ones(1), ub=np.ones(1))
        try:  # (whether it solves the probe is not asked: max_iter=1 is a fine setting)
            with warnings.catch_warnings():  # a solver's notices are not its refusals
                warnings.simplefilter("ignore")
                qpsolvers.solve_problem(probe, self.solver, **native)
        except Exception as exc:  # whatever the solver raises about its settings
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise SettingError(f"{self.name}: the settings {sorted(native)} refused by the "
                               f"solver ({first})") from exc

    def _setup(self, P, q, A, l, u, lb, ub):
        self._P, self._q = self._to(P), np.array(q, dtype=float)
        self._eq = l == u
        # Inequality rows l <= A z <= u as G z <= h over the finite sides; fixed pattern.
        self._lo, self._up = ~self._eq & (l > -1e30), ~self._eq & (u < 1e30)
        A = sp.csr_matrix(A)
        self._A_eq = self._to(A[self._eq])
        self._G = self._to(sp.vstack([A[self._up], -A[self._lo]]))
        if self.solver in _CHECK or self.solver == "proxqp":  # for _kkt_errors
            self._GT, self._AT = self._to(self._G.T), self._to(self._A_eq.T)
            self._finite_lb, self._finite_ub = lb > -1e30, ub < 1e30  # (a fixed pattern)
        self._x0 = None

    def _update(self, q, l, u, lb, ub):  # (the bounds are read from _kept at each solve)
        if q is not None:
            self._q = np.array(q, dtype=float)

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        if self.solver not in _NO_WARM_START:
            self._x0 = None if x is None else np.array(x, dtype=float)

    def _solve(self):
        has_eq, has_in = bool(self._eq.any()), self._G.shape[0] > 0
        l, u, lb, ub = (self._kept[key] for key in ("l", "u", "lb", "ub"))
        h = np.concatenate([u[self._up], -l[self._lo]])
        b, lb, ub = l[self._eq], with_inf(lb), with_inf(ub)
        problem = qpsolvers.Problem(
            self._P, self._q,
            self._G if has_in else None, h if has_in else None,
            self._A_eq if has_eq else None, b if has_eq else None,
            lb, ub,
        )
        t0 = time.perf_counter()
        if self._capped:
            iter_name = self.generic_names[1]

            def run(cap):
                sol = self._call(problem, {**self._kwargs, iter_name: cap})
                info = None if sol is None else sol.extras.get("info")
                status = getattr(info, "status", None)
                stopped = status is not None and status.name.endswith("MAX_ITER_REACHED")
                # ProxQP's cap counts its outer iterations (iter_ext), PIQP's all (iter)
                counted = getattr(info, "iter_ext", getattr(info, "iter", cap))
                return sol, "max_iter" if stopped else "ran", -1, counted

            sol, stop, _ = self._capped_solve(run, "max_iter")
            if stop == "time_limit":
                return None if sol is None else sol.x, "time_limit", -1
        else:
            sol = self._call(problem, self._kwargs)
        if sol is None:  # the solver raised
            return None, False, -1
        raw = bool(sol.found) and sol.x is not None
        closest = (not raw and self._closest is not None and sol.x is not None
                   and getattr(sol.extras.get("info"), "status", None) == self._closest)
        if (raw and self.solver in _CHECK) or closest:
            primal, dual = _kkt_errors(self, sol, h, b, lb, ub)
            if closest and primal > _INFEASIBLE:  # the problem is infeasible
                raw = "infeasible"
            else:
                raw = True if max(primal, dual) <= _CHECKED else "inaccurate"
        if self.solver not in _NO_WARM_START:
            self._x0 = sol.x if raw is True or raw == "inaccurate" else None
        if raw is False and self._timed and time.perf_counter() - t0 >= self.time_limit:
            return sol.x, "time_limit", -1
        return sol.x, raw, -1


    def _call(self, problem, kwargs):
        """qpsolvers' solution of ``problem`` under the settings ``kwargs``, or None when the
        solver raised (a third-party solver may raise anything; that is a status)."""
        try:
            with warnings.catch_warnings():  # (qpsolvers' "... exited with status": a status)
                warnings.simplefilter("ignore")
                return qpsolvers.solve_problem(problem, self.solver, initvals=self._x0,
                                               **kwargs)
        except Exception:
            return None


def _highs_scaled_tolerances(kwargs):
    """``kwargs`` with HiGHS's primal and dual feasibility tolerances (its defaults unless
    given) multiplied by 2**``user_bound_scale`` and 2**``user_objective_scale``: the
    factors by which the user scaling multiplies the solution and the multipliers, so that
    the tolerances keep their meaning in the problem's units."""
    import highspy

    defaults = highspy.HighsOptions()
    out = dict(kwargs)
    for name, exponent in (("primal_feasibility_tolerance", "user_bound_scale"),
                           ("dual_feasibility_tolerance", "user_objective_scale")):
        value = kwargs.get(name, getattr(defaults, name))
        out[name] = float(value) * 2.0 ** int(kwargs.get(exponent, 0))
    return out


def _kkt_errors(backend, sol, h, b, lb, ub):
    """(primal, dual) relative errors of qpsolvers' solution ``sol`` (x and its multipliers
    y, z, z_box) of the problem ``backend`` handed over with the vectors ``h``, ``b``,
    ``lb``, ``ub`` (+-inf where open), as the module docstring says; the dual error is inf
    when the multipliers are missing."""
    x, q = sol.x, backend._q
    Px, Gx, Ax = backend._P @ x, backend._G @ x, backend._A_eq @ x
    fl, fu = backend._finite_lb, backend._finite_ub
    slack, x_lb, ub_x = h - Gx, x[fl] - lb[fl], ub[fu] - x[fu]
    # each row's violation relative to its own size (a large bound of another row, inactive,
    # must not hide it: one relative to the largest entry called an infeasible problem solved)
    violation = np.concatenate([-slack, np.abs(Ax - b), -x_lb, -ub_x])
    size = 1.0 + np.maximum(np.abs(np.concatenate([h, b, lb[fl], ub[fu]])),
                            np.abs(np.concatenate([Gx, Ax, x[fl], x[fu]])))
    primal = float(max(0.0, (violation / size).max(initial=0.0)))
    scale_p = 1.0 + np.abs(np.concatenate([x, Gx, h, Ax, b])).max()
    z, y, z_box = sol.z, sol.y, sol.z_box
    if any(v is None for v in (z, y, z_box)) or (len(z), len(y), len(z_box)) != (
            len(h), len(b), len(x)):
        return primal, np.inf
    GTz, ATy = backend._GT @ z, backend._AT @ y
    residual = Px + q + GTz + ATy + z_box
    scale_d = 1.0 + np.abs(np.concatenate([Px, q, GTz, ATy, z_box])).max()
    upper, lower = np.maximum(z_box, 0.0), np.maximum(-z_box, 0.0)  # (at ub, at lb)
    # multipliers of the wrong sign: z < 0, or of a bound that is open
    sign = np.concatenate([-z, upper[~fu], lower[~fl]]).max(initial=0.0)
    comp = np.concatenate([np.maximum(z, 0.0) * np.abs(slack), upper[fu] * np.abs(ub_x),
                           lower[fl] * np.abs(x_lb)]).max(initial=0.0)
    dual = max(np.abs(residual).max(), sign, comp / scale_p) / scale_d
    return primal, float(dual)
