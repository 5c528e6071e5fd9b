import numpy as np
import pytest

import solvers
from mpc_koopman import (
    LinearModel,
    LQRController,
    NumericalError,
    RiccatiError,
    SharedController,
    Status,
    gating,
)
from mpc_koopman.control.lqr import AffineLaw
from mpc_koopman.core.errors import DimensionError
from mpc_koopman.shared.controller import arbitrate, control_batch, propose

DEAD = {"dead_low": [-np.inf, -0.5], "dead_high": [0.0, 0.5]}


class Scripted:
    """A controller whose output (or failure) is set by the test; it counts its calls."""

    u_min, u_max = np.array([-1.0, -1.0]), np.array([1.0, 1.0])

    def __init__(self, out):
        self.out, self.status, self.calls = out, Status.SOLVED, 0

    def control(self, x, x_ref):
        self.calls += 1
        if isinstance(self.out, Exception):
            raise self.out
        return self.out


@pytest.fixture
def lqr_ctrl():
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.0, 0.0], [0.1, 0.05]])
    return LQRController(LinearModel(A, B), np.eye(2), np.eye(2), u_min=-1, u_max=1)


@pytest.mark.parametrize("spec", gating.names(needs_state=False))
def test_step_applies_the_gate(spec, lqr_ctrl):
    sc = SharedController(lqr_ctrl, gating.get(spec), x_ref=[0.0, 0.0])
    x, uu = np.array([0.5, -0.2]), np.array([0.3, -0.9])
    u, info = sc.step(x, uu)
    u_opt = lqr_ctrl.control(x, np.zeros(2))
    np.testing.assert_array_equal(info["u_opt"], u_opt)
    np.testing.assert_array_equal(u, np.clip(gating.get(spec)(uu, u_opt), -1, 1))
    np.testing.assert_array_equal(info["agree"], np.sign(uu) == np.sign(u_opt))
    assert info["fallback"] is None and info["status"] in (Status.SOLVED, Status.CLIPPED)


@pytest.mark.parametrize(
    "x, out, reason, status",
    [
        ([np.nan, 0.0], np.zeros(2), "non-finite state", Status.NON_FINITE),
        ([0.0, 0.0], np.array([np.nan, 0.0]), "non-finite input", Status.NON_FINITE),
        ([0.0, 0.0], RiccatiError("no solution"), "failed: RiccatiError", Status.ERROR),
        ([0.0, 0.0], NumericalError("diverged"), "failed: NumericalError", Status.ERROR),
        ([0.0, 0.0], np.linalg.LinAlgError("singular"), "failed: LinAlgError", Status.ERROR),
        ([0.0, 0.0], OverflowError("big"), "controller failed: OverflowError", Status.ERROR),
        ([0.0, 0.0], FloatingPointError("fp"), "failed: FloatingPointError", Status.ERROR),
        ([0.0, 0.0], ZeroDivisionError("0"), "failed: ZeroDivisionError", Status.ERROR),
    ],
)
@pytest.mark.parametrize("on_failure", ["user", "zero"])
def test_failures_never_send_nan(x, out, reason, status, on_failure):
    sc = SharedController(Scripted(out), gating.HalfPlane(), [0.0, 0.0], on_failure=on_failure)
    u, info = sc.step(x, [0.4, 2.0])
    assert reason in info["fallback"] and info["agree"] is None and info["u_opt"] is None
    assert info["status"] == status
    np.testing.assert_array_equal(u, [0.4, 1.0] if on_failure == "user" else [0.0, 0.0])


@pytest.mark.parametrize(
    "error",
    [
        NotImplementedError("todo"),
        RecursionError("deep"),
        TypeError("bad call"),
        RuntimeError("bug"),
        solvers.SolverError("misused"),
        KeyError("k"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_a_programming_error_of_the_controller_is_not_a_fallback(error):
    sc = SharedController(Scripted(error), gating.HalfPlane(), [0.0, 0.0])
    with pytest.raises(type(error), match=str(error.args[0])):
        sc.step([0.0, 0.0], [0.4, 0.2])
    with pytest.raises(type(error), match=str(error.args[0])):
        sc.step_batch(np.zeros((3, 2)), np.zeros((3, 2)))


def test_non_finite_user_input_reads_as_zero():
    sc = SharedController(Scripted(np.array([0.5, 0.5])), gating.UserOnly(), [0.0, 0.0])
    u, info = sc.step([0.0, 0.0], [np.nan, 0.3])
    np.testing.assert_array_equal(u, [0.0, 0.3])
    assert info["user_fault"] and info["fallback"] is None


def test_argument_checks(lqr_ctrl):
    with pytest.raises(TypeError, match="control"):
        SharedController(object(), gating.HalfPlane(), [0, 0])
    with pytest.raises(TypeError, match="gate must be callable"):
        SharedController(lqr_ctrl, 3, [0, 0])
    with pytest.raises(ValueError, match="on_failure must be"):
        SharedController(lqr_ctrl, gating.HalfPlane(), [0, 0], on_failure="panic")


def test_non_finite_gate_output_falls_back_and_keeps_u_opt():
    sc = SharedController(Scripted(np.array([0.5, 0.5])), lambda uu, uo: uu * np.nan, [0.0, 0.0])
    u, info = sc.step([0.0, 0.0], [0.3, 0.2])
    np.testing.assert_array_equal(u, [0.3, 0.2])
    assert info["fallback"] == "gate returned a non-finite input" and info["agree"] is None
    np.testing.assert_array_equal(info["u_opt"], [0.5, 0.5])
    assert info["status"] == Status.SOLVED


def test_user_input_of_the_wrong_shape_is_refused(lqr_ctrl):
    sc = SharedController(lqr_ctrl, gating.HalfPlane(), [0.0, 0.0])
    with pytest.raises(ValueError, match=r"u_user must have the controller's input shape \(2,\)"):
        sc.step([0.1, 0.0], [0.3, 0.2, 0.1])


@pytest.mark.parametrize(
    "X, U, match",
    [
        (np.zeros(2), np.zeros((1, 2)), r"X must be 2-dimensional, got shape \(2,\)"),
        (np.zeros((3, 2)), np.zeros((2, 2)), r"X and U_user must have as many rows"),
        (np.zeros((3, 2)), np.zeros((3, 1)), r"U_user must have the controller's input shape"),
        (np.zeros((3, 3)), np.zeros((3, 2)), r"X must have shape \(k, 2\) as x_ref, got \(3, 3\)"),
    ],
)
def test_batch_inputs_of_the_wrong_shape_are_refused(lqr_ctrl, X, U, match):
    sc = SharedController(lqr_ctrl, gating.HalfPlane(), [0.0, 0.0])
    with pytest.raises(DimensionError, match=match):
        sc.step_batch(X, U)


def _lqr_batch_case(seed):
    """Three LQR systems of 4 states and 2 inputs, states and inputs with a few bad rows."""
    rng = np.random.default_rng(seed)
    ctrls = []
    for _ in range(3):
        A = np.eye(4) + 0.1 * rng.normal(size=(4, 4))
        model = LinearModel(A, 0.2 * rng.normal(size=(4, 2)), c=0.01 * rng.normal(size=4))
        ctrls.append(LQRController(model, np.eye(4), np.eye(2), u_min=-1, u_max=[1.0, 0.5]))
    X = rng.normal(size=(24, 4))
    U = rng.uniform(-1.2, 1.2, size=(24, 2))
    X[3, 1], X[7, 0] = np.nan, np.inf  # non-finite states: fall back
    U[5, 0] = np.nan  # a glitching input: read as 0
    return ctrls, X, U, rng.normal(size=4)


class _Broken(gating.Gate):
    """A user's gate that defines only its rule, which fails (NaN) where the signs differ."""

    name = "broken"

    def rule(self, u_user, u_opt, agree):
        return np.where(agree, u_user, np.nan)


def _gate(spec, zones):
    return _Broken(**zones) if spec == "broken" else gating.get(spec, **zones)


@pytest.mark.parametrize("spec", [*gating.names(needs_state=False), "broken"])
@pytest.mark.parametrize("dead", [False, True], ids=["raw-signs", "dead-zones"])
@pytest.mark.parametrize("on_failure", ["user", "zero"])
def test_the_batch_step_equals_the_step_row_by_row(spec, dead, on_failure):
    """step_batch (k systems at once, one product) gives each row what step gives it alone,
    to the bit, fallbacks included; a user's gate that defines only its rule as well."""
    ctrls, X, U, x_ref = _lqr_batch_case(sum(map(ord, spec)) + dead)
    gate = _gate(spec, DEAD if dead else {})
    sc = SharedController(ctrls[0], gate, x_ref, on_failure=on_failure)
    u, info = sc.step_batch(X, U)
    for i in range(len(X)):
        want, one = sc.step(X[i], U[i])
        np.testing.assert_array_equal(u[i], want)
        assert info["fallback"][i] == one["fallback"]
        if one["u_opt"] is None:  # (else the status is that of the whole batch)
            assert info["status"][i] == one["status"]
        assert info["user_fault"][i] == one["user_fault"]
        if one["u_opt"] is None:
            assert np.isnan(info["u_opt"][i]).all()
        else:
            np.testing.assert_array_equal(info["u_opt"][i], one["u_opt"])
        if one["agree"] is not None:
            np.testing.assert_array_equal(info["agree"][i], one["agree"])
    assert info["fallback"][3] == "non-finite state" and info["user_fault"][5]


def test_the_stacked_laws_of_many_controllers_equal_each_controllers_own():
    """The rollout engine's path: the affine laws of several controllers stacked row by row,
    then one arbitration with a fallback and a box per row, to the bit."""
    ctrls, X, U, x_ref = _lqr_batch_case(1)
    rows = [SharedController(ctrls[i % 3], gating.get("half-plane"), x_ref,
                             on_failure="zero" if i % 2 else "user") for i in range(len(X))]
    laws = [sc.controller.affine_law(sc.x_ref) for sc in rows]
    rows_of = [np.concatenate([getattr(law, f) for law in laws]) for f in ("u0", "u_min", "u_max")]
    stacked = AffineLaw(rows_of[0], np.stack([law.K for law in laws]), *rows_of[1:])
    U_opt, ok, error = propose(stacked, X, 2, finite_only=False)
    zero = np.array([sc.on_failure == "zero" for sc in rows])
    box = [np.array([getattr(sc, b) for sc in rows]) for b in ("u_min", "u_max")]
    u, agree, used, fault = arbitrate(rows[0].gate, U, U_opt, ok, zero, *box)
    assert error is None and not ok[3] and not ok[7] and fault[5] and not used[3]
    for i, sc in enumerate(rows):
        want, info = sc.step(X[i], U[i])
        np.testing.assert_array_equal(u[i], want)
        if info["u_opt"] is not None:
            np.testing.assert_array_equal(U_opt[i], info["u_opt"])


def test_a_controller_without_control_batch_is_asked_row_by_row():
    ctrl = Scripted(np.array([0.5, -0.5]))
    U = control_batch(ctrl, np.zeros((4, 2)), np.zeros(2))
    assert ctrl.calls == 4 and U.shape == (4, 2)
    sc = SharedController(ctrl, gating.get("replace"), [0.0, 0.0])
    X = np.zeros((3, 2))
    X[1, 0] = np.nan  # not handed to the controller
    u, info = sc.step_batch(X, np.full((3, 2), 0.25))
    assert ctrl.calls == 6
    np.testing.assert_array_equal(u, [[0.25, -0.5], [0.25, 0.25], [0.25, -0.5]])
    assert info["fallback"] == [None, "non-finite state", None]


def test_a_numerical_error_fails_every_row_of_a_batch():
    sc = SharedController(Scripted(OverflowError("big")), gating.HalfPlane(), [0.0, 0.0])
    u, info = sc.step_batch(np.zeros((2, 2)), [[0.3, 2.0], [-0.2, 0.1]])
    np.testing.assert_array_equal(u, [[0.3, 1.0], [-0.2, 0.1]])
    assert info["status"] == [Status.ERROR] * 2
    assert info["fallback"] == ["controller failed: OverflowError: big"] * 2


def test_a_controller_of_another_shape_is_refused_in_a_batch(lqr_ctrl):
    class Wide(Scripted):
        def control_batch(self, X, x_ref):
            return np.zeros((len(X), 3))

    sc = SharedController(Wide(np.zeros(2)), gating.HalfPlane(), [0.0, 0.0])
    with pytest.raises(DimensionError, match=r"the controller returned u\* of shape \(3,\)"):
        sc.step_batch(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(DimensionError, match=r"u\* of shape \(1, 2\), expected \(2,\)"):
        propose(lambda X: np.zeros((1, 2)), np.zeros((3, 2)), 2)


@pytest.mark.parametrize("name", gating.names(needs_state=False))
def test_a_subclass_defining_only_its_rule_gets_the_batch_path_and_the_same_answers(name):
    """A user's subclass of each registered gate that only (re)defines ``rule``: one call of
    its rule serves all k systems of a batch, and the answers are the gate's, to the bit."""
    base = gating.get(name, **DEAD)
    calls = []

    def rule(self, u_user, u_opt, agree):
        calls.append(len(u_user))
        return type(base).rule(self, u_user, u_opt, agree)

    own = type(f"Own{type(base).__name__}", (type(base),), {"rule": rule})(**base.params())
    ctrls, X, U, x_ref = _lqr_batch_case(7)
    want, info = SharedController(ctrls[0], base, x_ref).step_batch(X, U)
    got, own_info = SharedController(ctrls[0], own, x_ref).step_batch(X, U)
    assert calls == [len(X)]
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(own_info["agree"], info["agree"])
