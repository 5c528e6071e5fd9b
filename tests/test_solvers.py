"""The QP back ends of :mod:`solvers` on problems with analytic answers."""

import numpy as np
import pytest
import scipy.sparse as sp

import solvers
from solvers import Status
from solvers.base import map_status

NAMES = solvers.available()
BACKENDS = [pytest.param(n, id=n) for n in NAMES]
# Agreement with the analytic solution: ADMM (OSQP, SCS) looser, the rest tight.
TOL = {"osqp": 1e-3, "cvxpy-osqp": 1e-4, "qpsolvers:osqp": 1e-4, "qpsolvers:scs": 1e-4,
       "qpsolvers:proxqp": 1e-4}
# qpsolvers says found / not found only, so infeasibility comes back as an error; ProxQP
# runs into its iteration limit on an infeasible problem with its default settings.
REPORTS_INFEASIBLE = {n for n in NAMES if not n.startswith("qpsolvers:")} - {"proxqp"}


def tol(name):
    return TOL.get(name, 1e-6)


def box_qp(rng, n=6):
    """min 0.5 |z|^2 + q'z, lb <= z <= ub: z* = clip(-q, lb, ub)."""
    q = 3 * rng.standard_normal(n)
    return np.eye(n), q, -np.ones(n), np.ones(n)


def eq_qp(rng, n=5):
    """min 0.5 |z|^2 + q'z s.t. sum(z) = 1: z* = -q + lam, lam = (1 + sum q) / n."""
    q = rng.standard_normal(n)
    return np.eye(n), q, np.ones((1, n)), (1 + q.sum()) / n - q


def test_available_lists_the_installed_back_ends():
    assert {"cvxpy-osqp", "cvxpy-clarabel", "osqp", "daqp"} <= set(NAMES)
    assert all(isinstance(n, str) for n in NAMES)


@pytest.mark.parametrize("name", BACKENDS)
def test_box_qp_matches_the_analytic_solution(name, rng):
    P, q, lb, ub = box_qp(rng)
    qp = solvers.get(name)
    qp.setup(P, q, lb=lb, ub=ub)
    res = qp.solve()
    assert res.status is Status.SOLVED
    np.testing.assert_allclose(res.x, np.clip(-q, lb, ub), atol=tol(name))
    assert res.solve_time >= 0.0


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("sparse", [False, True], ids=["dense", "sparse"])
def test_equality_row(name, sparse, rng):
    P, q, A, z_star = eq_qp(rng)
    if sparse:
        P, A = sp.csc_matrix(P), sp.csc_matrix(A)
    qp = solvers.get(name)
    qp.setup(P, q, A, np.ones(1), np.ones(1))
    res = qp.solve()
    assert res.status.ok
    np.testing.assert_allclose(res.x, z_star, atol=tol(name))


@pytest.mark.parametrize("name", BACKENDS)
def test_update_equals_a_fresh_setup_and_warm_equals_cold(name, rng):
    P, q, lb, ub = box_qp(rng)
    q2 = 3 * rng.standard_normal(len(q))
    qp = solvers.get(name)
    qp.setup(P, q, lb=lb, ub=ub)
    first = qp.solve()
    qp.update(q=q2, lb=lb - 0.5, ub=ub + 0.5)
    qp.warm_start(x=first.x)
    warm = qp.solve()
    cold = solvers.get(name)
    cold.setup(P, q2, lb=lb - 0.5, ub=ub + 0.5)
    np.testing.assert_allclose(warm.x, cold.solve().x, atol=tol(name))
    np.testing.assert_allclose(warm.x, np.clip(-q2, lb - 0.5, ub + 0.5), atol=tol(name))


@pytest.mark.parametrize("name", BACKENDS)
def test_infeasible_is_a_status_not_an_exception(name):
    # z >= 1 and z <= -1 as two rows
    qp = solvers.get(name)
    qp.setup(np.eye(1), np.zeros(1), np.ones((2, 1)), np.array([1.0, -np.inf]),
             np.array([np.inf, -1.0]))
    res = qp.solve()
    assert not res.status.ok
    if name in REPORTS_INFEASIBLE:
        assert res.status is Status.INFEASIBLE


@pytest.mark.parametrize("name", BACKENDS)
def test_every_back_end_has_a_status_map(name):
    qp = solvers.get(name)
    assert Status.SOLVED in qp.STATUS_MAP.values()
    assert map_status(qp.STATUS_MAP, object()) is Status.ERROR


def test_unknown_name_lists_the_installed_ones():
    with pytest.raises(solvers.SolverNotFound, match=r"'nope' is not available.*Installed: "):
        solvers.get("nope")


def test_missing_qpsolvers_solver_says_how_to_install():
    with pytest.raises(solvers.SolverNotFound, match=r"pip install qpsolvers"):
        solvers.get("qpsolvers:not-a-solver")


def test_missing_package_says_how_to_install(monkeypatch):
    import solvers.registry as reg

    monkeypatch.setattr(reg, "_installed", lambda packages: "daqp" not in packages)
    with pytest.raises(solvers.SolverNotFound, match=r"`pip install daqp`"):
        solvers.get("daqp")


def test_name_must_be_a_string():
    with pytest.raises(TypeError, match="solver name must be a str"):
        solvers.get(3)


def test_solve_and_update_before_setup_raise():
    qp = solvers.get("daqp")
    with pytest.raises(solvers.SolverError, match=r"solve\(\) before setup\(\)"):
        qp.solve()
    with pytest.raises(solvers.SolverError, match=r"update\(\) before setup\(\)"):
        qp.update(q=np.zeros(2))


@pytest.mark.parametrize("bad, match", [
    (dict(P=np.eye(3)), r"P must have shape \(2, 2\)"),
    (dict(A=np.ones((1, 3))), r"A must have shape \(m, 2\)"),
    (dict(A=np.ones((1, 2)), l=np.zeros(2)), r"l must have shape \(1,\)"),
    (dict(lb=np.zeros(3)), r"lb must have shape \(2,\)"),
])
def test_setup_checks_shapes(bad, match):
    args = dict(P=np.eye(2), q=np.zeros(2), A=None, l=None, u=None, lb=None, ub=None) | bad
    with pytest.raises(solvers.SolverError, match=match):
        solvers.get("osqp").setup(**args)


def test_exceptions_subclass_the_builtins():
    assert issubclass(solvers.SolverNotFound, LookupError)
    assert issubclass(solvers.SolverError, RuntimeError)


def test_importing_solvers_imports_no_solver():
    import subprocess
    import sys

    code = ("import sys, solvers; heavy = {'cvxpy', 'osqp', 'daqp', 'proxsuite', 'piqp', "
            "'qpsolvers'} & set(sys.modules); print(sorted(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_solvers_does_not_import_mpc_koopman():
    import pathlib

    for path in pathlib.Path(solvers.__file__).parent.glob("*.py"):
        lines = [ln.split("#")[0] for ln in path.read_text().splitlines()]
        offending = [ln for ln in lines if ln.lstrip().startswith(("import mpc_koopman",
                                                                    "from mpc_koopman"))]
        assert not offending, path
