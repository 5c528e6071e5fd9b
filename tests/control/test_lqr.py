import control
import numpy as np
import pytest

from mpc_koopman import LinearModel, LQRController, NotStabilizableError, Status, lqr
from mpc_koopman.core.errors import ArgumentError, DimensionError


def random_stabilizable(seed, nx, nu):
    rng = np.random.default_rng(seed)
    A = np.eye(nx) + 0.2 * rng.standard_normal((nx, nx))  # often unstable
    B = rng.standard_normal((nx, nu))
    Q = np.diag(rng.uniform(0.1, 5, nx))
    R = np.diag(rng.uniform(0.1, 2, nu))
    return A, B, Q, R


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("nx, nu", [(2, 1), (4, 2), (6, 2)])
def test_lqr_equals_dlqr(seed, nx, nu):
    A, B, Q, R = random_stabilizable(seed, nx, nu)
    K, P = lqr(A, B, Q, R)
    Kc, Pc, _ = control.dlqr(A, B, Q, R)
    np.testing.assert_allclose(K, Kc, atol=1e-6, rtol=1e-6)
    np.testing.assert_allclose(P, Pc, atol=1e-6 * max(1, abs(Pc).max()), rtol=1e-6)
    assert max(abs(np.linalg.eigvals(A - B @ K))) < 1


def test_scalar_known_value():
    K, P = lqr([[1.0]], [[1.0]], [[1.0]], [[1.0]])
    golden = (1 + np.sqrt(5)) / 2  # P solves P^2 - P - 1 = 0
    np.testing.assert_allclose(P, [[golden]], rtol=1e-12)
    np.testing.assert_allclose(K, [[golden / (1 + golden)]], rtol=1e-12)


def test_unstabilizable_pair_raises():
    A = np.diag([1.2, 0.5])
    B = np.array([[0.0], [1.0]])  # the unstable mode 1.2 is not actuated
    with pytest.raises(NotStabilizableError, match="eigenvalue 1.2 cannot be reached"):
        lqr(A, B, np.eye(2), np.eye(1))


@pytest.mark.parametrize(
    "Q, R, match",
    [
        (np.array([[1.0, 1.0], [0.0, 1.0]]), np.eye(1), "Q must be symmetric"),
        (np.diag([1.0, -1.0]), np.eye(1), "Q must be positive semi-definite"),
        (np.eye(2), np.zeros((1, 1)), "R must be positive definite"),
        (np.eye(3), np.eye(1), r"Q must have shape \(2, 2\)"),
    ],
)
def test_weight_checks(Q, R, match):
    with pytest.raises(ValueError, match=match):
        lqr(np.eye(2), np.ones((2, 1)), Q, R)


def test_controller_uses_steady_input_and_clips(rng):
    A, B, Q, R = random_stabilizable(3, 4, 2)
    x_ref = rng.standard_normal(4)
    u_ss = np.array([0.3, -0.2])
    c = x_ref - A @ x_ref - B @ u_ss  # an affine term (gravity-like) holding x_ref with u_ss
    ctrl = LQRController(LinearModel(A, B, c), Q, R, u_min=-1, u_max=1)
    np.testing.assert_allclose(ctrl.control(x_ref, x_ref), u_ss, atol=1e-10)
    assert ctrl.status is Status.SOLVED
    x = x_ref + 0.01 * rng.standard_normal(4)
    np.testing.assert_allclose(ctrl.control(x, x_ref), u_ss - ctrl.K @ (x - x_ref), atol=1e-12)
    far = x_ref + 100.0
    u = ctrl.control(far, x_ref)
    assert np.all(np.abs(u) <= 1) and ctrl.status is Status.CLIPPED
    ctrl.reset()
    assert ctrl.status is None


def test_controller_checks():
    m = LinearModel(np.eye(2), np.eye(2))
    with pytest.raises(TypeError, match="model must be a LinearModel"):
        LQRController("m", np.eye(2), np.eye(2))
    with pytest.raises(ValueError, match="u_min must be <= u_max"):
        LQRController(m, np.eye(2), np.eye(2), u_min=1, u_max=0)


def _controller(u_min=-1.0, u_max=1.0):
    A, B, Q, R = random_stabilizable(5, 4, 2)
    return LQRController(LinearModel(A, B, 0.01 * np.ones(4)), Q, R, u_min=u_min, u_max=u_max)


def test_the_batch_is_one_product_giving_each_row_its_own_input(rng):
    """control_batch (k states, one einsum) equals control row by row, to the bit, and the
    law stacked for k controllers (the rollout engine's) gives the same rows."""
    ctrl, x_ref = _controller(), rng.standard_normal(4)
    X = 3.0 * rng.standard_normal((50, 4))
    U = ctrl.control_batch(X, x_ref)
    assert ctrl.status is Status.CLIPPED  # some rows are
    for x, u in zip(X, U):
        np.testing.assert_array_equal(ctrl.control(x, x_ref), u)
    law = ctrl.affine_law(x_ref)
    stacked = type(law)(np.repeat(law.u0, 50, axis=0), np.repeat(law.K[None], 50, axis=0),
                        np.repeat(law.u_min, 50, axis=0), np.repeat(law.u_max, 50, axis=0))
    np.testing.assert_array_equal(stacked(X), U)
    np.testing.assert_allclose(law.u0[0], ctrl.steady_input(x_ref) + ctrl.K @ x_ref)


def test_a_state_whose_product_overflows_gets_the_saturated_input():
    """K x beyond the floats: the law's input saturated, or OverflowError on an open side."""
    model = LinearModel([[2.0]], [[0.01]])
    ctrl = LQRController(model, [[1.0]], [[1.0]], u_min=-1.0, u_max=1.0)
    assert ctrl.K[0, 0] > 100.0  # so that K x overflows for x = -1e307
    np.testing.assert_array_equal(ctrl.control_batch([[-1e307], [1e307]], [0.0]), [[1], [-1]])
    open_box = LQRController(model, [[1.0]], [[1.0]], u_min=-1.0)
    with pytest.raises(OverflowError, match="is infinite and the box"):
        open_box.control([-1e307], [0.0])


@pytest.mark.parametrize(
    "call, err, match",
    [
        (lambda c: c.control_batch(np.zeros(4), np.zeros(4)), DimensionError,
         r"X must have shape \(k, 4\), got \(4,\)"),
        (lambda c: c.control_batch(np.zeros((2, 3)), np.zeros(4)), DimensionError,
         r"X must have shape \(k, 4\)"),
        (lambda c: c.control_batch([[0, 0, np.nan, 0]], np.zeros(4)), ArgumentError,
         "X must be finite"),
        (lambda c: c.control(np.zeros(4), np.full(4, 1.7e308)), ArgumentError,
         "x_ref is too large"),
        (lambda c: c.affine_law(np.zeros(3)), DimensionError, r"x_ref must have shape \(4,\)"),
        # no reference yet: None is refused like any other non-vector, not taken for the cache
        (lambda c: c.affine_law(None), DimensionError, r"x_ref must have shape \(4,\)"),
        (lambda c: c.control(np.zeros(4), None), DimensionError, r"x_ref must have shape"),
    ],
)
def test_batch_and_law_refusals(call, err, match):
    with pytest.raises(err, match=match):
        call(_controller())
