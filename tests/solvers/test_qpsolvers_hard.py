"""The qpsolvers back ends on the hard problem of ``mpc-koopman bench mpc``'s state-bounded
case, where three of them failed: the lunar lander's learned model, horizon 30, inputs in
[-1, 1], a soft state box (exact penalty, slack weight 1e3), the sparse form. Through
qpsolvers, ProxQP stopped at a spurious primal infeasibility (an error), HiGHS at a solve
error (its starting point rounded to zero below 1e-4, the dynamics rows' offsets 1e-5), and
OSQP reported the ADMM iterate of a failed polishing as solved, up to 0.15 off, directly as
through qpsolvers (solvers/qpsolvers_backend.py and osqp_backend.py say what each back end
does about it). Tolerances:
tests/tolerances.py."""

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

import solvers
from solvers import Status
from tests.tolerances import NAMES, REFERENCE, REFERENCE_OPTIONS, tol

# The model pilot_model(lunar_lander, seed=0) learned, x(t+1) = A x + B u + c, its goal and
# steady input there (as `bench mpc` has them, to the bit), and that case's problem.
A = np.array([
    [9.9995750761619961e-01, 1.4173726154567062e-05, -3.3711957550961692e-03,
     1.9888180514281172e-02, 3.5533230307527864e-05, 2.7444796577022396e-03],
    [-8.8760146079694968e-05, 9.9996400959748177e-01, 1.4988498121649456e-04,
     1.4125210882729036e-04, 2.0056642577645917e-02, -5.4470429328301725e-04],
    [-7.2518248286749517e-05, 2.1226502962802016e-06, 9.9923850710698070e-01,
     5.7576987734097088e-04, -3.9538839998865966e-06, 1.7019760606806936e-02],
    [-1.6120959697322750e-03, 7.0475897692909913e-04, -1.6732292859069137e-01,
     9.9176052572758255e-01, 1.8050174041948986e-03, 5.0959806889809667e-02],
    [-5.6523610908871475e-03, -1.9985871664110057e-03, 2.6758670878393696e-02,
     5.1906550699159235e-03, 1.0028117782514807e+00, -2.5458161079800992e-02],
    [-3.6259124143452753e-03, 1.0613251480588550e-04, -3.8074644650888695e-02,
     2.8788493867047304e-02, -1.9769419999852948e-04, 8.5098803034034820e-01],
])
B = np.array([
    [1.4700188774348943e-04, 1.4398340189185159e-04],
    [3.7460076755740025e-03, -5.5071061166297113e-05],
    [2.2785419247072416e-04, -1.1990499150724518e-03],
    [6.2282219994872377e-03, 1.3611528115023301e-02],
    [1.8839708387482026e-01, -4.8944263340122028e-03],
    [1.1392709623497062e-02, -5.9952495753623242e-02],
])
C = np.array([0.0003652575151029828, 0.0007173937092195289, 0.0006692677431270459,
              0.013377102189087227, 0.0496066268815108, 0.0334633871565056])
X_REF = np.array([10.0, 6.0, 0.0, 0.0, 0.0, 0.0])
U_SS = np.array([0.09929988637300605, -0.023981832007805196])
X_MIN = np.array([0.5, 4.5, -0.4, -3.0, -2.0, -1.5])  # LANDER_BOX
X_MAX = np.array([19.5, 13.3, 0.4, 3.0, 2.0, 1.5])
Q = np.diag([10.0, 10.0, 5.0, 1.0, 1.0, 1.0])
R = 0.1 * np.eye(2)
N, SLACK_WEIGHT = 30, 1e3

# States of the benchmark's closed loops (10 random starts in the box, 5 calls each) where a
# back end failed, by what failed there.
STARTS = {
    "proxqp-infeasible": [12.249574769324301, 7.887019790270031, 0.4051804792518717,
                          2.825683265387458, 0.5300404848943272, 0.3706265310252001],
    "highs-solve-error": [16.671338315791292, 4.898739594430119, 0.1870796871945498,
                          -2.0210375032113026, 1.859222620525588, 0.02626354216261511],
    "osqp-unpolished": [6.194525920210311, 8.219647546539395, -0.3773442630836297,
                        -2.2543003410026157, 0.6824976587745213, 0.4415685347227503],
    "all-three": [17.953864752605497, 8.572475401390006, 0.3415146131590043,
                  0.9798682052117059, -1.8614383937534527, 0.5441195274479645],
}
# (SCS reported answers up to 1e-3 off solved on two of these states at eps_rel = 1e-7,
# relative to the slack weight 1e3: solvers/qpsolvers_backend.py)
HARD = ["qpsolvers:proxqp", "qpsolvers:highs", "qpsolvers:osqp", "osqp", "qpsolvers:scs"]
#: those that must solve the problems (OSQP may answer SOLVED_INACCURATE: ADMM's accuracy)
MUST_SOLVE = {"qpsolvers:proxqp", "qpsolvers:highs"}


def lander_qp(x0):
    """The sparse MPC QP (P, q, A, l, u, lb, ub) from ``x0``, written out independently of
    mpc_koopman (its layout, mpc_koopman/mpc/sparse.py): z = (e_1..e_N, v_0..v_{N-1},
    s_1..s_N), e = x - X_REF, v = u - U_SS; cost sum e'Qe (P_dare at N) + v'Rv + 1e3 s + s^2;
    the dynamics e_{t+1} = A e_t + B v_t + d as equality rows, the soft box as two one-sided
    row blocks, the input box and s >= 0 as simple bounds."""
    nx, nu = B.shape
    ns = N * nx
    terminal = scipy.linalg.solve_discrete_are(A, B, Q, R)
    d = A @ X_REF + B @ U_SS + C - X_REF
    P = 2.0 * sp.block_diag([sp.kron(sp.eye(N - 1), Q), sp.csc_matrix(terminal),
                             sp.kron(sp.eye(N), R), sp.eye(ns)], format="csc")
    q = np.concatenate([np.zeros(N * (nx + nu)), np.full(ns, SLACK_WEIGHT)])
    dynamics = sp.hstack([sp.eye(N * nx) - sp.kron(sp.eye(N, k=-1), A), -sp.kron(sp.eye(N), B),
                          sp.csc_matrix((N * nx, ns))])
    no_u = sp.csc_matrix((ns, N * nu))
    rows = sp.vstack([dynamics, sp.hstack([sp.eye(ns), no_u, sp.eye(ns)]),
                      sp.hstack([sp.eye(ns), no_u, -sp.eye(ns)])], format="csc")
    b = np.tile(d, N)
    b[:nx] += A @ (np.asarray(x0) - X_REF)
    inf = np.full(ns, np.inf)
    l = np.concatenate([b, np.tile(X_MIN - X_REF, N), -inf])
    u = np.concatenate([b, inf, np.tile(X_MAX - X_REF, N)])
    lb = np.concatenate([-inf, np.tile(-1.0 - U_SS, N), np.zeros(ns)])
    ub = np.concatenate([inf, np.tile(1.0 - U_SS, N), inf])
    return P, q, rows, l, u, lb, ub


@pytest.fixture(scope="module")
def references():
    """The reference's solution of each problem of STARTS."""
    out = {}
    for case, x0 in STARTS.items():
        ref = solvers.get(REFERENCE, **REFERENCE_OPTIONS)
        ref.setup(*lander_qp(x0))
        res = ref.solve()
        assert res.status is Status.SOLVED
        out[case] = res.x
    return out


@pytest.mark.parametrize("case", STARTS)
@pytest.mark.parametrize("name", [pytest.param(n, id=n, marks=pytest.mark.skipif(
    n not in NAMES, reason=f"{n} is not installed")) for n in HARD])
def test_the_hard_state_bounded_problem_is_solved_or_not_claimed(name, case, references):
    qp = solvers.get(name)
    qp.setup(*lander_qp(STARTS[case]))
    res = qp.solve()
    if name in MUST_SOLVE:
        assert res.status is Status.SOLVED
    assert res.status.ok
    if res.status is Status.SOLVED:  # a solved answer is right, to the tolerance table
        np.testing.assert_allclose(res.x, references[case], atol=tol(name, reference=True))


@pytest.mark.skipif("qpsolvers:proxqp" not in NAMES, reason="ProxQP is not installed")
def test_proxqp_tells_an_infeasible_problem_apart():
    """ProxQP's closest feasible answer of an infeasible problem (z >= 1 and z <= -1; a zero
    row whose bounds exclude 0) is INFEASIBLE, and of the problem made feasible SOLVED."""
    qp = solvers.get("qpsolvers:proxqp")
    qp.setup(np.eye(1), np.zeros(1), np.ones((2, 1)), np.array([1.0, -np.inf]),
             np.array([np.inf, -1.0]))
    assert qp.solve().status is Status.INFEASIBLE
    P, q, rows = np.eye(2), np.array([1.0, -1.0]), np.array([[0.0, 0.0], [1.0, 1.0]])
    qp = solvers.get("qpsolvers:proxqp")
    qp.setup(P, q, rows, np.array([0.5, -5.0]), np.array([1.0, 5.0]), -np.ones(2), np.ones(2))
    assert qp.solve().status is Status.INFEASIBLE
    qp.update(l=np.array([-1.0, -5.0]))
    res = qp.solve()
    assert res.status is Status.SOLVED
    np.testing.assert_allclose(res.x, [-1.0, 1.0], atol=tol("qpsolvers:proxqp"))


@pytest.mark.skipif("qpsolvers:proxqp" not in NAMES, reason="ProxQP is not installed")
@pytest.mark.parametrize("big", [1e3, 1e6, 1e10])
def test_a_large_bound_elsewhere_does_not_hide_infeasibility(big):
    """z_0 >= 1 and z_0 <= -1, and a row z_1 <= ``big`` that is never active: the violation
    of 1 is measured against its own rows, not against ``big`` (which called it solved)."""
    qp = solvers.get("qpsolvers:proxqp")
    qp.setup(np.eye(2), np.zeros(2), np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
             np.array([1.0, -np.inf, -np.inf]), np.array([np.inf, -1.0, big]))
    assert qp.solve().status is Status.INFEASIBLE
