"""The state gates (safety filter, sampled filter): their battery, generated from the gate
registry, and property tests of the safety filter's promise."""

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpc_koopman import SharedController, gating
from mpc_koopman.control.lqr import LQRController
from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.shared.safety import hold_violation

STATE_GATES = gating.names(needs_state=True)
DT = 0.1
# a double integrator: position and velocity, the input an acceleration in [-1, 1]
MODEL = LinearModel(np.array([[1.0, DT], [0.0, 1.0]]), np.array([[0.5 * DT**2], [DT]]))
LO, HI = np.array([-1.0]), np.array([1.0])
# safe: |position| <= 1, |velocity| <= 1
SAFE = (np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), np.ones(4))
SMALL = {"sampled-filter": {"n": 400}}


def bound(name, **options):
    gate = gating.get(name, horizon=15, **{**SMALL.get(name, {}), **options})
    return gate.bind(MODEL, SAFE, LO, HI)


def viable(x):
    """A state from which full braking keeps the double integrator in the safe set."""
    p, v = x
    stop = p + np.sign(v) * v * v / 2.0  # where it stops under |u| = 1
    return abs(v) <= 1.0 and abs(p) <= 1.0 and abs(stop) <= 0.95


@pytest.mark.parametrize("name", STATE_GATES)
def test_the_unbound_gate_is_a_value_and_refuses_to_run(name):
    gate = gating.get(name)
    assert gating.get(gate.spec) == gate and hash(gating.get(gate.spec)) == hash(gate)
    assert pickle.loads(pickle.dumps(gate)) == gate
    with pytest.raises(ArgumentError, match="not bound"):
        gate.apply(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 2)))
    with pytest.raises(ArgumentError, match="needs the states"):
        gate(np.zeros(1), np.zeros(1))


@pytest.mark.parametrize("name", STATE_GATES)
def test_a_bound_gate_equals_only_itself_and_refuses_bad_states(name):
    a, b = bound(name), bound(name)
    assert a == a and a != b and a != gating.get(name, horizon=15, **SMALL.get(name, {}))
    with pytest.raises(DimensionError, match="needs the states"):
        a.apply(np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 3)))
    with pytest.raises(DimensionError):
        gating.get(name).bind(MODEL, (np.ones((2, 3)), np.ones(2)), LO, HI)
    with pytest.raises(ArgumentError, match="u_min must be <= u_max"):
        gating.get(name).bind(MODEL, SAFE, HI, LO)


@pytest.mark.parametrize("name", STATE_GATES)
@settings(max_examples=60, deadline=None)
@given(p=st.floats(-1.5, 1.5), v=st.floats(-1.5, 1.5), u=st.floats(-3.0, 3.0))
def test_safe_inputs_pass_exactly_and_every_output_is_finite_in_the_box(name, p, v, u):
    gate = bound(name)
    X, U = np.array([[p, v]]), np.array([[u]])
    out, _ = gate.apply(U, np.zeros((1, 1)), X)
    assert np.isfinite(out).all() and LO <= out[0, 0] <= HI
    safe = hold_violation(MODEL.A, MODEL.B, MODEL.c, *SAFE, X, U, 15)[0] <= 0 and abs(u) <= 1
    if safe:
        assert out[0, 0] == u  # exactly, not to a tolerance


@settings(max_examples=80, deadline=None)
@given(p=st.floats(-1.0, 1.0), v=st.floats(-1.0, 1.0), u=st.floats(-1.0, 1.0))
def test_the_safety_filters_plan_stays_safe_whenever_a_safe_plan_exists(p, v, u):
    x = np.array([p, v])
    if not viable(x):
        return
    gate = bound("safety-filter")
    out, _ = gate.apply(np.array([[u]]), np.zeros((1, 1)), x[None])
    if gate.last_plan is None:  # the user's input was safe and passed
        return
    states, worst = x, -np.inf
    for w in gate.last_plan:
        states = MODEL.A @ states + MODEL.B @ w
        worst = max(worst, float((SAFE[0] @ states - SAFE[1]).max()))
    assert worst <= 1e-5
    assert out[0, 0] == gate.last_plan[0, 0]


def test_the_filter_intervenes_as_little_as_the_sampled_filter_on_the_same_states():
    rng = np.random.default_rng(4)
    qp, sampled = bound("safety-filter"), bound("sampled-filter", n=4000)
    X = np.column_stack([rng.uniform(0.3, 0.9, 40), rng.uniform(0.2, 0.9, 40)])
    X = X[[viable(x) for x in X]]
    U = np.ones((len(X), 1))  # pushing toward the edge: unsafe from most of these states
    a, _ = qp.apply(U, np.zeros_like(U), X)
    b, _ = sampled.apply(U, np.zeros_like(U), X)
    assert (np.abs(a - U) <= np.abs(b - U) + 1e-6).all()
    assert (a < 1.0).any()  # it did intervene


def test_shared_control_binds_the_gate_to_its_controller_and_safe_set():
    lqr = LQRController(MODEL, np.eye(2), np.eye(1), LO, HI)
    shared = SharedController(lqr, gating.get("safety-filter:horizon=15"), [0.0, 0.0],
                              safe_set=SAFE)
    assert shared.gate.bound
    u, info = shared.step([0.8, 0.8], [1.0])  # heading out at full push: filtered
    assert u[0] < 1.0 and info["fallback"] is None
    u, _ = shared.step([0.0, 0.0], [0.3])  # safe: passes
    assert u[0] == 0.3
    U, _ = shared.step_batch([[0.8, 0.8], [0.0, 0.0]], [[1.0], [0.3]])
    assert U[0, 0] < 1.0 and U[1, 0] == 0.3
    with pytest.raises(ArgumentError, match="needs a safe_set"):
        SharedController(lqr, gating.get("safety-filter"), [0.0, 0.0])


def test_the_registry_lists_the_state_gates_apart():
    assert gating.names(needs_state=True) == ["safety-filter", "sampled-filter"]
    assert not set(gating.names(needs_state=True)) & set(gating.names(needs_state=False))
    assert sorted(gating.names()) == sorted(gating.names(True) + gating.names(False))


def test_the_study_and_the_participant_program_fly_the_safety_filter(tmp_path):
    """--gate safety-filter end to end: a small study (the lander's safe set from its task)
    and the headless participant program; every trial's applied input finite, in the box."""
    from mpc_koopman.cli import main
    from mpc_koopman.study.analysis import load_trials

    out = tmp_path / "study"
    assert main(["study", "--participants", "2", "--trials", "1", "--observed", "2",
                 "--general", "1", "--max-training", "2", "--gate", "safety-filter",
                 "--no-progress", "--out", str(out)]) == 0
    records, bad = load_trials(out)
    shared = [r for r in records if r.phase == "paradigm" and r.paradigm != "user"]
    assert shared and not bad
    for r in shared:
        assert r.extra["gate"].startswith("safety-filter")
        assert np.isfinite(r.U_applied).all() and np.abs(r.U_applied).max() <= 1.0
    assert main(["play", "--headless", "--frames", "60", "--gate", "safety-filter",
                 "--out", str(tmp_path / "play")]) == 0
    played, _ = load_trials(tmp_path / "play")
    assert played and played[0].extra["gate"].startswith("safety-filter")
