import control
import numpy as np
import pytest

from mpc_koopman import LinearModel, LQRController, NotStabilizableError, lqr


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
    assert ctrl.status == "optimal"
    x = x_ref + 0.01 * rng.standard_normal(4)
    np.testing.assert_allclose(ctrl.control(x, x_ref), u_ss - ctrl.K @ (x - x_ref), atol=1e-12)
    far = x_ref + 100.0
    u = ctrl.control(far, x_ref)
    assert np.all(np.abs(u) <= 1) and ctrl.status == "clipped"


def test_controller_checks():
    m = LinearModel(np.eye(2), np.eye(2))
    with pytest.raises(TypeError, match="model must be a LinearModel"):
        LQRController("m", np.eye(2), np.eye(2))
    with pytest.raises(ValueError, match="u_min must be <= u_max"):
        LQRController(m, np.eye(2), np.eye(2), u_min=1, u_max=0)
