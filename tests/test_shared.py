import numpy as np
import pytest

import solvers
from mpc_koopman import LinearModel, LQRController, RiccatiError, SharedController, gating
from mpc_koopman.shared import step_lqr_batch


class Scripted:
    """A controller whose output (or failure) is set by the test."""

    u_min, u_max = np.array([-1.0, -1.0]), np.array([1.0, 1.0])

    def __init__(self, out):
        self.out, self.status = out, "optimal"

    def control(self, x, x_ref):
        if isinstance(self.out, Exception):
            raise self.out
        return self.out


@pytest.fixture
def lqr_ctrl():
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.0, 0.0], [0.1, 0.05]])
    return LQRController(LinearModel(A, B), np.eye(2), np.eye(2), u_min=-1, u_max=1)


@pytest.mark.parametrize(
    "spec", ["half-plane", "magnitude:delta=0.2", "replace", "blend", "user-only", "autonomy"]
)
def test_step_applies_the_gate(spec, lqr_ctrl):
    sc = SharedController(lqr_ctrl, gating.get(spec), x_ref=[0.0, 0.0])
    x, uu = np.array([0.5, -0.2]), np.array([0.3, -0.9])
    u, info = sc.step(x, uu)
    u_opt = lqr_ctrl.control(x, np.zeros(2))
    np.testing.assert_allclose(info["u_opt"], u_opt)
    np.testing.assert_allclose(u, np.clip(gating.get(spec)(uu, u_opt), -1, 1))
    np.testing.assert_array_equal(info["agree"], np.sign(uu) == np.sign(u_opt))
    assert info["fallback"] is None and info["status"] in ("optimal", "clipped")


@pytest.mark.parametrize(
    "x, out, reason",
    [
        ([np.nan, 0.0], np.zeros(2), "non-finite state"),
        ([0.0, 0.0], np.array([np.nan, 0.0]), "non-finite input"),
        ([0.0, 0.0], RiccatiError("no solution"), "controller failed: RiccatiError"),
        ([0.0, 0.0], np.linalg.LinAlgError("singular"), "controller failed: LinAlgError"),
        ([0.0, 0.0], solvers.SolverError("boom"), "controller failed: SolverError"),
    ],
)
@pytest.mark.parametrize("on_failure", ["user", "zero"])
def test_failures_never_send_nan(x, out, reason, on_failure):
    sc = SharedController(Scripted(out), gating.HalfPlane(), [0.0, 0.0], on_failure=on_failure)
    u, info = sc.step(x, [0.4, 2.0])
    assert np.all(np.isfinite(u))
    assert reason in info["fallback"] and info["agree"] is None
    np.testing.assert_array_equal(u, [0.4, 1.0] if on_failure == "user" else [0.0, 0.0])


def test_non_finite_user_input_reads_as_zero():
    sc = SharedController(Scripted(np.array([0.5, 0.5])), gating.UserOnly(), [0.0, 0.0])
    u, info = sc.step([0.0, 0.0], [np.nan, 0.3])
    np.testing.assert_array_equal(u, [0.0, 0.3])
    assert info["user_fault"]


def test_argument_checks(lqr_ctrl):
    with pytest.raises(TypeError, match="control"):
        SharedController(object(), gating.HalfPlane(), [0, 0])
    with pytest.raises(TypeError, match="gate must be callable"):
        SharedController(lqr_ctrl, 3, [0, 0])
    with pytest.raises(ValueError, match="on_failure must be"):
        SharedController(lqr_ctrl, gating.HalfPlane(), [0, 0], on_failure="panic")


def test_non_finite_gate_output_falls_back():
    sc = SharedController(Scripted(np.array([0.5, 0.5])), lambda uu, uo: uu * np.nan, [0.0, 0.0])
    u, info = sc.step([0.0, 0.0], [0.3, 0.2])
    np.testing.assert_array_equal(u, [0.3, 0.2])
    assert info["fallback"] == "gate returned a non-finite input" and info["agree"] is None


def test_user_input_of_the_wrong_shape_is_refused(lqr_ctrl):
    sc = SharedController(lqr_ctrl, gating.HalfPlane(), [0.0, 0.0])
    with pytest.raises(ValueError, match=r"u_user must have the controller's input shape \(2,\)"):
        sc.step([0.1, 0.0], [0.3, 0.2, 0.1])


GATES = ["half-plane", "magnitude:delta=0.2", "replace", "blend:alpha=0.3", "user-only", "autonomy"]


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


@pytest.mark.parametrize("spec", GATES)
@pytest.mark.parametrize("dead", [False, True], ids=["raw-signs", "dead-zones"])
@pytest.mark.parametrize("on_failure", ["user", "zero"])
def test_lqr_batch_step_equals_the_step_row_by_row(spec, dead, on_failure):
    """The study's array form of the shared step (many trials at once) against the step."""
    ctrls, X, U, x_ref = _lqr_batch_case(sum(map(ord, spec)) + dead)
    zones = {"dead_low": [-np.inf, -0.5], "dead_high": [0.0, 0.5]} if dead else {}
    shared = [
        SharedController(c, gating.get(spec, **zones), x_ref, on_failure=on_failure) for c in ctrls
    ]
    rows = [shared[i % 3] for i in range(len(X))]
    law = [np.array(a) for a in zip(*(sc.lqr_law() for sc in rows))]
    zero = np.array([sc.on_failure == "zero" for sc in rows])
    u, u_opt = step_lqr_batch(X, U, law, [(rows[0].gate, slice(None))], zero)
    for i, sc in enumerate(rows):
        want, info = sc.step(X[i], U[i])
        np.testing.assert_allclose(u[i], want, rtol=1e-12, atol=1e-12)
        if info["u_opt"] is None:
            assert np.isnan(u_opt[i]).all()
        else:
            np.testing.assert_allclose(u_opt[i], info["u_opt"], rtol=1e-12, atol=1e-12)


def test_lqr_batch_step_with_a_gate_per_group_of_rows():
    ctrls, X, U, x_ref = _lqr_batch_case(1)
    half, blend = gating.get("half-plane"), gating.get("blend:alpha=0.3")
    rows = [SharedController(ctrls[0], half if i % 2 else blend, x_ref) for i in range(len(X))]
    law = [np.array(a) for a in zip(*(sc.lqr_law() for sc in rows))]
    odd = np.arange(1, len(X), 2)
    gates = [(half, odd), (blend, odd - 1)]
    u, _ = step_lqr_batch(X, U, law, gates, np.zeros(len(X), dtype=bool))
    for i, sc in enumerate(rows):
        np.testing.assert_allclose(u[i], sc.step(X[i], U[i])[0], rtol=1e-12, atol=1e-12)


def test_lqr_law_only_for_a_clipped_lqr_and_a_gate(lqr_ctrl):
    assert SharedController(lqr_ctrl, gating.get("replace"), [0.0, 0.0]).lqr_law() is not None
    assert SharedController(Scripted(np.zeros(2)), gating.get("replace"), [0, 0]).lqr_law() is None
    assert SharedController(lqr_ctrl, lambda a, b: a, [0.0, 0.0]).lqr_law() is None


class _Broken(gating.Gate):
    """A user's gate whose rule fails (NaN) where the signs differ."""

    name = "broken"

    @staticmethod
    def _rule(user, opt, agree):
        return user if agree else float("nan")


class _OwnStep(gating.Gate):
    """A user's gate with its own apply_list: the array form would not be its rule."""

    name = "own-step"

    @staticmethod
    def _rule(user, opt, agree):
        return user

    def apply_list(self, u_user, u_opt):
        return [0.5 * (a + b) for a, b in zip(u_user, u_opt)], [True] * len(u_user)


def test_a_gates_failure_falls_back_and_keeps_u_opt_in_both_forms():
    ctrls, X, U, x_ref = _lqr_batch_case(3)
    rows = [SharedController(ctrls[i % 3], _Broken(), x_ref) for i in range(len(X))]
    law = [np.array(a) for a in zip(*(sc.lqr_law() for sc in rows))]
    u, u_opt = step_lqr_batch(X, U, law, [(rows[0].gate, slice(None))], np.zeros(len(X), bool))
    fell_back = 0
    for i, sc in enumerate(rows):
        want, info = sc.step(X[i], U[i])
        np.testing.assert_allclose(u[i], want, rtol=1e-12, atol=1e-12)
        if info["u_opt"] is not None:
            np.testing.assert_allclose(u_opt[i], info["u_opt"], rtol=1e-12, atol=1e-12)
        fell_back += info["fallback"] == "gate returned a non-finite input"
    assert fell_back > 0


def test_only_a_gate_whose_rule_is_its_step_has_an_array_form(lqr_ctrl):
    assert SharedController(lqr_ctrl, _Broken(), [0.0, 0.0]).lqr_law() is not None
    own = SharedController(lqr_ctrl, _OwnStep(), [0.0, 0.0])
    assert not own.gate_has_array_form() and own.lqr_law() is None
