"""A gate says what it did: for every registered gate (the state gates bound to a model and
a safe set), each input's decision is one of ``DECISIONS`` and matches what happened to it,
through :meth:`Gate.decide` and through :attr:`SharedController.decision`; and the safety
filter, a gate, follows the shared step's checks (shape, box, a non-finite state)."""

import numpy as np
import pytest

from mpc_koopman import LinearModel, LQRController, SharedController, gating
from mpc_koopman.shared.gates import DECISIONS, Gate, explain_by_value
from solvers import Status

DT = 0.1
X_REF = np.zeros(2)
BOX = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
SAFE_SET = (np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([1.0, 1.0]))  # |x_0| <= 1


def plant():
    A = np.array([[1.0, DT], [0.0, 1.0]])
    B = np.array([[0.0, 0.0], [DT, 0.05]])
    return LinearModel(A, B, dt=DT)


def gate(name):
    """The registered gate ``name``, a state gate bound to the plant and its safe set."""
    g = gating.get(name)
    return g.bind(plant(), SAFE_SET, *BOX) if g.needs_state else g


def rows(seed=0, k=64):
    """User inputs, u* and states (k rows each): signs agreeing and not, values on either
    side of u* +- delta, states near and far from the edge of the safe set."""
    rng = np.random.default_rng(seed)
    U_user = rng.uniform(-1, 1, (k, 2))
    U_opt = rng.uniform(-1, 1, (k, 2))
    U_opt[: k // 4] = U_user[: k // 4]  # some equal
    X = rng.uniform(-1.2, 1.2, (k, 2))
    return U_user, U_opt, X


def check_words(name, U_user, U_opt, U, decisions):
    """Each decision names what happened to its input."""
    g = gating.get(name)
    assert decisions.shape == U.shape and set(decisions.ravel().tolist()) <= set(DECISIONS)
    for word, uu, uo, u in zip(decisions.ravel(), U_user.ravel(), U_opt.ravel(), U.ravel()):
        if word == "passed":
            assert u == uu
        elif word == "replaced":
            assert u == uo
        elif word == "blocked":
            assert u == 0.0 and uu != 0.0
        elif word == "blended":
            assert min(uu, uo) <= u <= max(uu, uo) and uu != uo
        elif word == "limited":
            assert u != uu and abs(u - uo) == pytest.approx(g.delta)
        elif word == "filtered":
            assert g.needs_state and u != uu
        else:  # "changed": none of the above
            assert u not in (uu, uo, 0.0)


@pytest.mark.parametrize("name", gating.names())
def test_decide_says_what_happened(name):
    g, (U_user, U_opt, X) = gate(name), rows()
    if g.needs_state:
        U, decisions = g.decide(U_user, U_opt, X)
        np.testing.assert_array_equal(U, g.apply(U_user, U_opt, X)[0])
    else:
        U, decisions = g.decide(U_user, U_opt)
        np.testing.assert_array_equal(U, g.apply(U_user, U_opt)[0])
    check_words(name, U_user, U_opt, U, decisions)


@pytest.mark.parametrize("name", gating.names())
def test_shared_controller_records_the_gate_decision(name):
    """One step: the SharedController's ``decision`` is the gate's for the inputs it got."""
    lqr = LQRController(plant(), np.eye(2), np.eye(2), *BOX)
    shared = SharedController(lqr, gating.get(name), X_REF, safe_set=SAFE_SET)
    assert shared.decision is None
    U_user, _, X = rows(seed=1, k=8)
    for x, u_user in zip(X, U_user):
        u, info = shared.step(x, u_user)
        U, decisions = _decide(shared.gate, u_user[None], info["u_opt"][None], x[None])
        np.testing.assert_array_equal(u, np.clip(U[0], *BOX))
        assert shared.decision == tuple(decisions[0].tolist())
        check_words(name, u_user[None], info["u_opt"][None], U, decisions)
    shared.step_batch(X, U_user)
    assert shared.decision is None  # (the decision of a step, not of a batch)


def _decide(g, u_user, u_opt, x):
    return g.decide(u_user, u_opt, x) if g.needs_state else g.decide(u_user, u_opt)


def test_no_decision_where_the_gate_output_is_not_applied():
    lqr = LQRController(plant(), np.eye(2), np.eye(2), *BOX)
    shared = SharedController(lqr, gating.HalfPlane(), X_REF)
    shared.step([0.1, 0.0], [0.2, 0.3])
    assert shared.decision is not None
    _, info = shared.step([np.nan, 0.0], [0.2, 0.3])
    assert info["fallback"] == "non-finite state" and shared.decision is None


def test_a_users_gate_is_explained_by_its_output():
    class Half(Gate):
        name = "half"

        def rule(self, u_user, u_opt, agree):
            return 0.5 * u_user

    U, decisions = Half().decide(np.array([[0.4, 0.0]]), np.array([[0.3, 0.3]]))
    assert decisions.tolist() == [["changed", "passed"]]
    plain = SharedController(LQRController(plant(), np.eye(2), np.eye(2), *BOX),
                             lambda uu, uo: uo, X_REF)
    u, info = plain.step([0.1, 0.0], [0.2, 0.3])
    assert plain.decision == ("replaced", "replaced")
    assert explain_by_value(np.array([1.0]), np.array([2.0]), np.array([0.0])).tolist() == [
        "blocked"]


@pytest.mark.parametrize("name", gating.names(needs_state=True))
def test_safety_filter_through_the_shared_step(name):
    """The state gates as the shared step uses them: an input (nu,) in the box, finite,
    for any state; a safe input passes, an unsafe one is filtered; a non-finite state
    falls back to the user's input."""
    lqr = LQRController(plant(), np.eye(2), np.eye(2), *BOX)
    shared = SharedController(lqr, gating.get(name), X_REF, safe_set=SAFE_SET)
    u, info = shared.step([0.0, 0.0], [0.1, 0.0])
    assert shared.decision == ("passed", "passed")
    np.testing.assert_array_equal(u, [0.1, 0.0])
    u, info = shared.step([0.95, 0.5], [0.0, 1.0])  # heading out of the safe set
    assert u.shape == (2,) and np.isfinite(u).all()
    assert np.all(BOX[0] <= u) and np.all(u <= BOX[1])
    assert "filtered" in shared.decision
    u, info = shared.step([np.nan, 0.0], [0.3, 0.2])
    np.testing.assert_array_equal(u, [0.3, 0.2])
    assert info["status"] == Status.NON_FINITE and shared.decision is None
