"""Faults of gates and the shared step: finite, in-box outputs for any finite input, clean
refusals of non-finite inputs and of shape and box faults, for every gate, LQR, MPC and wild
controllers.

Every case is counted (:mod:`tests.cases`); the table closes the run.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpc_koopman import LinearModel, LQRController, SharedController, gating
from mpc_koopman.core.errors import (
    ArgumentError,
    DimensionError,
)
from mpc_koopman.core.validation import check_dead_zones
from tests.cases import Cases

CASES = Cases("shared: gates and the shared step")
run_case, _refused = CASES.run, CASES.refused
_report_cases = CASES.fixture()
GATE_NAMES = gating.names(needs_state=False)
SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])


# -- gates ---------------------------------------------------------------------------------
FINITE = st.floats(allow_nan=False, allow_infinity=False)  # the whole float range
ALL_GATES = [f"{name}" for name in GATE_NAMES]


def _dead_zones(nu):
    low = st.floats(-2, 2) | st.just(-math.inf)
    high = st.floats(-2, 2) | st.just(math.inf)
    return st.lists(st.tuples(low, high), min_size=nu, max_size=nu).map(
        lambda z: {"dead_low": [a for a, _ in z], "dead_high": [max(a, b) for a, b in z]}
    )


@st.composite
def gate_case(draw, name):
    nu = draw(st.integers(1, 4))
    zones = draw(st.none() | _dead_zones(nu))
    options = {}
    if name == "magnitude":
        options["delta"] = draw(st.floats(0, 1e300))
    if name == "blend":
        options["alpha"] = draw(st.floats(0, 1))
    gate = gating.get(name, **options, **(zones or {}))
    vec = st.lists(FINITE, min_size=nu, max_size=nu).map(np.array)
    return gate, nu, draw(vec), draw(vec)


def _between(u, uu, uo):
    lo = np.minimum(np.minimum(uu, uo), 0.0)
    hi = np.maximum(np.maximum(uu, uo), 0.0)
    return np.all(u >= lo) and np.all(u <= hi)


@pytest.mark.parametrize("name", GATE_NAMES)
@SETTINGS
@given(data=st.data())
def test_every_gate_on_finite_inputs_gives_finite_output_of_shape_nu(name, data):
    gate, nu, uu, uo = data.draw(gate_case(name))

    def ok(u):
        return u.shape == (nu,) and np.isfinite(u).all() and _between(u, uu, uo)

    run_case(lambda: gate(uu, uo), ok=ok)
    # the study's array form (many trials at once) keeps the same promise
    run_case(lambda: gate.apply(uu[None], uo[None])[0][0], ok=ok)


@pytest.mark.parametrize("name", GATE_NAMES)
@SETTINGS
@given(data=st.data(), box=st.tuples(st.floats(-1e6, 0), st.floats(0, 1e6)))
def test_every_gate_stays_in_a_box_that_holds_its_inputs(name, data, box):
    gate, nu, _, _ = data.draw(gate_case(name))
    inside = st.lists(st.floats(*box), min_size=nu, max_size=nu).map(np.array)
    uu, uo = data.draw(inside), data.draw(inside)
    run_case(
        lambda: gate(uu, uo),
        ok=lambda u: u.shape == (nu,) and np.all(u >= box[0]) and np.all(u <= box[1]),
    )


@pytest.mark.parametrize("name", GATE_NAMES)
@SETTINGS
@given(data=st.data(), bad=st.sampled_from([math.nan, math.inf, -math.inf]), which=st.booleans())
def test_every_gate_refuses_non_finite_inputs(name, data, bad, which):
    gate, nu, uu, uo = data.draw(gate_case(name))
    (uu if which else uo)[data.draw(st.integers(0, nu - 1))] = bad
    kind, exc = run_case(lambda: gate(uu, uo))
    assert kind == "refused" and isinstance(exc, ArgumentError)
    assert f"{'u_user' if which else 'u_opt'} must be finite" in str(exc)


@pytest.mark.parametrize("name", GATE_NAMES)
def test_gate_shape_faults_are_refused(name):
    gate = gating.get(name, dead_low=[-np.inf, -0.5], dead_high=[0.0, 0.5])
    _refused(lambda: gate([1.0], [1.0]), DimensionError, r"must have shape \(2,\), got \(1,\)")
    _refused(lambda: gate([1.0, 2.0], [1.0]), DimensionError, "same shape")
    _refused(lambda: gate([[1.0, 2.0]], [[1.0, 2.0]]), DimensionError, "1-dimensional")
    _refused(lambda: gate(["a", "b"], [1.0, 2.0]), ArgumentError, "u_user must be a numeric")
    _refused(lambda: gate.check_nu(3), DimensionError, r"dead_low must have 3 entries")
    sized = gating.get(name, nu=2)
    _refused(lambda: sized([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]), DimensionError, r"shape \(2,\)")
    _refused(lambda: sized.check_nu(1), DimensionError, "built for nu = 2 inputs, not 1")


def test_blend_stays_finite_at_the_float_limit():
    top = np.finfo(float).max
    gate = gating.Blend(0.3)
    u = gate([top, -top], [top, -top])
    np.testing.assert_array_equal(u, [top, -top])
    u, _ = gate.apply(np.array([[top, -top]]), np.array([[top, -top]]))
    np.testing.assert_array_equal(u[0], [top, -top])


@pytest.mark.parametrize(
    "args, err, match",
    [
        (([0, 0], None, None), ArgumentError, "give both"),
        ((0.5, 1.0, None), DimensionError, "dead_low must be a vector"),
        (([0, 0], [1, 1], 3), DimensionError, r"dead_low must have 3 entries \(one per input, nu"),
        (([0, 0, 0], [1, 1, 1], 2), DimensionError, r"must have 2 entries.*got 3"),
        (([0, 0], [1], None), DimensionError, r"dead_high must have 2 entries \(as many as"),
        (([0, np.nan], [1, 1], None), ArgumentError, "dead_low must not contain NaN"),
        (({"a": 1}, [1], None), ArgumentError, "dead_low must be a numeric array"),
        (([10**400], [1], None), ArgumentError, "beyond the float range"),
    ],
)
def test_check_dead_zones(args, err, match):
    _refused(lambda: check_dead_zones(*args), err, match)


# -- shared control ------------------------------------------------------------------------
def _lqr(nx=4, nu=2, seed=0, u_min=-1.0, u_max=1.0):
    rng = np.random.default_rng(seed)
    A = np.eye(nx) + 0.1 * rng.normal(size=(nx, nx))
    model = LinearModel(A, 0.2 * rng.normal(size=(nx, nu)), c=0.01 * rng.normal(size=nx))
    return LQRController(model, np.eye(nx), np.eye(nu), u_min=u_min, u_max=u_max)


class Wild:
    """A controller (no model) whose u* is drawn by the test: huge, NaN, or a failure."""

    u_min, u_max = np.array([-1.0, -2.0]), np.array([1.0, 0.5])

    def __init__(self):
        self.out = np.zeros(2)

    def control(self, x, x_ref):
        if isinstance(self.out, Exception):
            raise self.out
        return self.out


HUGE = st.floats(allow_nan=False, allow_infinity=False) | st.sampled_from([1e300, -1e300])
ANY = st.floats() | st.sampled_from([math.nan, math.inf, -math.inf])


@pytest.mark.parametrize("name", GATE_NAMES)
@pytest.mark.parametrize("on_failure", ["user", "zero"])
@pytest.mark.parametrize("dead", [False, True], ids=["raw", "dead-zones"])
@SETTINGS
@given(
    x=st.lists(HUGE, min_size=4, max_size=4),
    uu=st.lists(HUGE, min_size=2, max_size=2),
    bad_x=st.lists(ANY, min_size=4, max_size=4),
    bad_u=st.lists(ANY, min_size=2, max_size=2),
)
def test_the_lqr_shared_step_never_emits_non_finite_or_out_of_box(
    name, on_failure, dead, x, uu, bad_x, bad_u
):
    zones = {"dead_low": [-np.inf, -0.5], "dead_high": [0.0, 0.5]} if dead else {}
    sc = SharedController(
        _lqr(), gating.get(name, **zones), np.zeros(4), u_max=[1.0, 0.25], on_failure=on_failure
    )
    lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 0.25])

    def ok(out):
        u = out[0]
        return u.shape == (2,) and np.isfinite(u).all() and np.all(u >= lo) and np.all(u <= hi)

    for state, user in ((x, uu), (bad_x, uu), (x, bad_u), (bad_x, bad_u)):
        run_case(lambda s=state, v=user: sc.step(s, v), ok=ok)
    # k systems at once, row by row the same promise
    run_case(
        lambda: sc.step_batch(np.array([x, bad_x, x, bad_x]), np.array([uu, uu, bad_u, bad_u])),
        ok=lambda out: all(ok((u,)) for u in out[0]),
    )


@pytest.mark.parametrize("name", GATE_NAMES)
@SETTINGS
@given(
    x=st.lists(ANY, min_size=3, max_size=3),
    uu=st.lists(ANY, min_size=2, max_size=2),
    u_opt=st.one_of(
        st.lists(ANY, min_size=2, max_size=2).map(np.array),
        st.sampled_from(
            [ArithmeticError("x"), np.linalg.LinAlgError("y"), FloatingPointError("z")]
        ),
    ),
)
def test_a_wild_controllers_shared_step_never_emits_non_finite_or_out_of_box(name, x, uu, u_opt):
    ctrl = Wild()
    ctrl.out = u_opt
    sc = SharedController(ctrl, gating.get(name), np.zeros(3))

    def ok(out):
        u = out[0]
        return np.isfinite(u).all() and np.all(u >= Wild.u_min) and np.all(u <= Wild.u_max)

    run_case(lambda: sc.step(x, uu), ok=ok)


@pytest.fixture(scope="module")
def mpc_controller():
    from mpc_koopman import MPC

    rng = np.random.default_rng(5)
    A = np.eye(4) + 0.1 * rng.normal(size=(4, 4))
    model = LinearModel(A, 0.2 * rng.normal(size=(4, 2)))
    return MPC(model, np.eye(4), np.eye(2), 5, -1.0, [1.0, 0.5], solver="daqp")


@pytest.mark.parametrize("name", GATE_NAMES)
@settings(
    deadline=None,
    max_examples=40,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    x=st.lists(HUGE, min_size=4, max_size=4),
    uu=st.lists(ANY, min_size=2, max_size=2),
)
def test_the_mpc_shared_step_never_emits_non_finite_or_out_of_box(mpc_controller, name, x, uu):
    sc = SharedController(mpc_controller, gating.get(name), np.zeros(4))

    def ok(out):
        u = out[0]
        return np.isfinite(u).all() and np.all(u >= -1.0) and np.all(u <= [1.0, 0.5])

    run_case(lambda: sc.step(x, uu), ok=ok)


def _three(u_user, u_opt):
    return np.ones(3)


@pytest.mark.parametrize(
    "build, err, match",
    [
        (lambda: SharedController(_lqr(nu=1), _three, [0.0] * 4), None, None),
        (
            lambda: SharedController(_lqr(), gating.HalfPlane(), [0.0] * 4, u_min=1, u_max=-1),
            ArgumentError,
            r"u_min must be <= u_max",
        ),
        (
            lambda: SharedController(_lqr(), gating.HalfPlane(), [0.0] * 4, u_min=np.nan),
            ArgumentError,
            "u_min must not contain NaN",
        ),
        (
            lambda: SharedController(
                _lqr(), gating.HalfPlane(), [0.0] * 4, u_min=np.inf, u_max=np.inf
            ),
            ArgumentError,
            "holds no finite input",
        ),
        (
            lambda: SharedController(_lqr(), gating.HalfPlane(), [0.0] * 4, u_max=[1, 1, 1]),
            DimensionError,
            r"u_max must have shape \(2,\), got \(3,\)",
        ),
        (
            lambda: SharedController(_lqr(), gating.HalfPlane(), [0.0] * 4, u_max=[[1, 1]]),
            DimensionError,
            "u_max must be a vector",
        ),
        (
            lambda: SharedController(
                _lqr(), gating.HalfPlane(dead_low=[-np.inf], dead_high=[0.0]), [0.0] * 4
            ),
            DimensionError,
            r"dead_low must have 2 entries \(one per input, nu = 2\), got 1",
        ),
        (
            lambda: SharedController(
                _lqr(), gating.HalfPlane(dead_low=[0, 0, 0], dead_high=[1, 1, 1]), [0.0] * 4
            ),
            DimensionError,
            r"dead_low must have 2 entries .*got 3",
        ),
        (
            lambda: SharedController(_lqr(), gating.HalfPlane(nu=3), [0.0] * 4),
            DimensionError,
            "built for nu = 3 inputs, not 2",
        ),
        (
            lambda: SharedController(_lqr(), gating.HalfPlane(), [0.0] * 3),
            DimensionError,
            r"x_ref must have shape \(4,\)",
        ),
        (
            lambda: SharedController(_lqr(), gating.HalfPlane(), [0.0, 0.0, np.nan, 0.0]),
            ArgumentError,
            "x_ref must be finite",
        ),
        (
            lambda: SharedController(_lqr(), gating.HalfPlane(), [0.0] * 4, on_failure="panic"),
            ArgumentError,
            "on_failure must be 'user' or 'zero'",
        ),
    ],
)
def test_shared_controller_construction_refuses_shape_and_box_faults(build, err, match):
    if err is None:
        kind, sc = run_case(build)
        assert kind == "accepted"
        # a plain callable gate returning 3 values on a 1-input system is refused on use
        _refused(
            lambda: sc.step([0.1] * 4, [0.2]),
            DimensionError,
            r"the gate returned shape \(3,\), expected \(1,\)",
        )
    else:
        _refused(build, err, match)


def test_shared_step_refuses_shape_faults_met_on_the_way():
    sc = SharedController(_lqr(), gating.HalfPlane(), [0.0] * 4)
    _refused(
        lambda: sc.step([0.1] * 4, [0.2]),
        DimensionError,
        r"u_user must have the controller's input shape \(2,\), got \(1,\)",
    )
    _refused(
        lambda: sc.step([0.1] * 3, [0.2, 0.1]),
        DimensionError,
        r"x must have shape \(4,\) as x_ref, got \(3,\)",
    )
    _refused(lambda: sc.step(["a"] * 4, [0.2, 0.1]), ArgumentError, "x must be a numeric array")
    _refused(lambda: sc.step([0.1] * 4, "ab"), ArgumentError, "u_user must be a numeric array")
    ctrl = Wild()
    ctrl.out = np.zeros(3)
    wild = SharedController(ctrl, gating.HalfPlane(), [0.0] * 3)
    _refused(
        lambda: wild.step([0.0] * 3, [0.1, 0.1]),
        DimensionError,
        r"the controller returned u\* of shape \(3,\), expected \(2,\)",
    )
    words = SharedController(_lqr(), lambda a, b: "ab", [0.0] * 4)
    _refused(
        lambda: words.step([0.1] * 4, [0.2, 0.1]),
        ArgumentError,
        "the gate must return a numeric array",
    )
    wide = SharedController(_lqr(), lambda a, b: np.ones((1, 2)), [0.0] * 4)
    _refused(lambda: wide.step([0.1] * 4, [0.2, 0.1]), DimensionError, r"shape \(1, 2\)")


class _Wide(gating.Gate):
    """A user's gate whose rule returns one value too many per system."""

    name = "wide"

    def rule(self, u_user, u_opt, agree):
        return np.hstack([u_user, np.zeros((len(u_user), 1))])


def test_a_gate_subclass_returning_another_shape_is_refused():
    sc = SharedController(_lqr(), _Wide(), [0.0] * 4)
    _refused(
        lambda: sc.step([0.1] * 4, [0.2, 0.1]),
        DimensionError,
        r"the gate returned shape \(3,\), expected \(2,\)",
    )


class Bare:
    """A controller that tells nothing of nu: it is learnt on the first step."""

    def control(self, x, x_ref):
        return np.full(2, 0.5)


def test_nu_learnt_on_the_first_step_checks_the_gate_and_bounds_then():
    zones = gating.HalfPlane(dead_low=[0.0], dead_high=[1.0])
    sc = SharedController(Bare(), zones, [0.0])
    _refused(lambda: sc.step([0.0], [0.1, 0.2]), DimensionError, "dead_low must have 2 entries")
    sc = SharedController(Bare(), gating.HalfPlane(), [0.0], u_min=-0.3, u_max=0.3)
    kind, (u, info) = run_case(lambda: sc.step([0.0], [2.0, -2.0]))
    np.testing.assert_array_equal(u, [0.3, 0.0])
    _refused(lambda: sc.step([0.0], [0.1]), DimensionError, r"input shape \(2,\), got \(1,\)")


