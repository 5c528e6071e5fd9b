"""``MPC.reset`` keeps the reference (mpc_koopman.control.mpc.engine.MPCEngine.reset): a
trial's first call towards the same goal computes nothing of the reference again, and every
answer after a reset is still a fresh controller's, bit for bit, whichever goal comes next;
a delayed model's history starts at the reference's rest (Remembering.control)."""

import numpy as np
import pytest

import solvers
from mpc_koopman.control.mpc import MPC
from mpc_koopman.control.mpc.lifted import LiftedMPC
from mpc_koopman.models.fit import fit_model
from tests.control.test_mpc import U_MAX, U_MIN, Q, R, _same_answers, lander_like, nx, states
from tests.models.test_delay import _ar2, _controller
from tests.tolerances import NAMES

GOAL, OTHER = np.full(nx, 0.1), np.full(nx, -0.05)
CASES = [pytest.param(n, b, id=f"{'state-bounds' if b else 'box'}-{n}")
         for b in (False, True) for n in NAMES
         if (not b or solvers.get(n).takes_rows) and not n.startswith("cvxpy-")]


def _mpc(name, bounds):
    kw = dict(x_min=-0.5 * np.ones(nx), x_max=0.5 * np.ones(nx)) if bounds else {}
    return MPC(lander_like(), Q, R, 15, U_MIN, U_MAX, solver=name, shortcut=False, **kw)


def _counted(mpc):
    """The number of times the controller's formulation takes a reference, as a list."""
    calls, take = [0], mpc.formulation.set_reference

    def counting(*args):
        calls[0] += 1
        take(*args)

    mpc.formulation.set_reference = counting
    return calls


@pytest.mark.parametrize("name, bounds", CASES)
def test_the_first_call_after_a_reset_takes_no_new_reference(name, bounds):
    used = _mpc(name, bounds)
    for x in states(0.3, n=3, seed=11):
        used.control(x, GOAL)
    used.reset()
    calls = _counted(used)
    fresh, same = _mpc(name, bounds), _same_answers(name)
    for x in states(0.3, n=3, seed=3):
        same(used.control(x, GOAL), fresh.control(x, GOAL))
    assert calls[0] == 0


@pytest.mark.parametrize("goal", [OTHER, np.zeros(nx)], ids=["another", "construction's"])
@pytest.mark.parametrize("name, bounds", CASES)
def test_another_goal_after_a_reset_is_a_fresh_controllers(name, bounds, goal):
    """(OSQP and PIQP answer in the last digit differently after an update of the same
    vectors: the state of construction is taken again first.)"""
    used = _mpc(name, bounds)
    for x in states(0.3, n=3, seed=11):
        used.control(x, GOAL)
    used.reset()
    fresh, same = _mpc(name, bounds), _same_answers(name)
    for x in states(0.3, n=3, seed=3):
        same(used.control(x, goal), fresh.control(x, goal))


@pytest.mark.parametrize("form", ["lifted", "ltv"])
def test_a_delayed_model_starts_at_the_references_rest(form):
    """At rest on the reference, a trial's first answer is the reference's steady input
    (about 0.67 at 0.5 here: 0.2 p = 0.15 u), fresh or reset: the history's past input is
    that steady input, not the one of the reference of construction (about 0), and the
    steady input is the one that holds the history at rest too."""
    ref = np.array([0.5])
    ctrl = _controller(form)
    for _ in range(2):
        u = ctrl.control(ref, ref)
        u_ss = ctrl._u_ss
        assert abs(float(u_ss[0]) - 0.2 * 0.5 / 0.15) < 0.05
        np.testing.assert_allclose(u, u_ss, atol=1e-6)
        ctrl.control(np.array([0.1]), ref)
        ctrl.reset()


@pytest.mark.parametrize("basis", ["linear", "poly:degree=2"])
def test_a_lifted_delayed_models_steady_input_holds_the_measured_state(basis):
    """On a lifted basis, the steady input holds the measured state still (about 0.67 at
    0.5), not the least-squares compromise over the features that the fit cannot hold."""
    model = fit_model(_ar2(0), "lifted", basis=basis, delays=2, stable="off")
    ctrl = LiftedMPC(model, Q=[[10.0]], R=[[0.1]], horizon=15, u_min=-1.0, u_max=1.0,
                     solver="daqp")
    ctrl.control(np.array([0.5]), np.array([0.5]))
    assert abs(float(ctrl._u_ss[0]) - 0.2 * 0.5 / 0.15) < 0.05
