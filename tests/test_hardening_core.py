"""Hardening of the core's entry points: check_scalar, spec strings, gates, shared control,
bases and EDMD refuse bad input with one line, and never pass NaN/inf on.

Every case run through :func:`run_case` is counted (tried, accepted, clean refusals,
tracebacks = unexpected exception types, hangs, non-finite or out-of-box outputs); the tally
is printed when the module ends (``pytest -s`` shows it) and every test asserts its own
cases, so a traceback, a hang or a bad output fails the test that met it.
"""

import math
import signal
import warnings
from collections import Counter
from contextlib import contextmanager
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpc_koopman import EDMD, LinearModel, LQRController, SharedController, basis, gating
from mpc_koopman.core.errors import (
    ArgumentError,
    DimensionError,
    NumericalError,
    RankDeficiencyWarning,
    UnknownNameError,
)
from mpc_koopman.core.registry import MAX_SPEC_LENGTH, Registry, parse_spec
from mpc_koopman.core.validation import check_dead_zones, check_scalar
from tests import tally

CLEAN = (ArgumentError, DimensionError, UnknownNameError)
TALLY = Counter()
HANG_SECONDS = 20  # far above any case here (all take milliseconds): only a real hang trips it
GATE_NAMES = gating.names(needs_state=False)
BASIS_NAMES = basis.names()
SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])


class _Hang(BaseException):
    """Raised by the alarm inside a case that ran past HANG_SECONDS."""


@contextmanager
def _deadline(seconds):
    def alarm(signum, frame):
        raise _Hang

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_case(call, *, ok=None, clean=CLEAN):
    """Run one case and count it; return ``("accepted", value)`` or ``("refused", exc)``.

    ``ok(value)`` checks an accepted output (finite, in the box...). A refusal must be one of
    ``clean`` with a one-line message; any other exception, a hang or a failed ``ok`` is
    counted and fails the test.
    """
    TALLY["tried"] += 1
    try:
        with _deadline(HANG_SECONDS):
            value = call()
    except _Hang:
        TALLY["hangs"] += 1
        raise AssertionError("hang") from None
    except clean as exc:
        message = str(exc)
        if "\n" in message or not message:
            TALLY["tracebacks"] += 1
            raise AssertionError(f"refusal not one line: {message!r}") from exc
        TALLY["refused"] += 1
        return "refused", exc
    except Exception:
        TALLY["tracebacks"] += 1
        raise
    if ok is not None and not ok(value):
        TALLY["bad outputs"] += 1
        raise AssertionError(f"bad output {value!r}")
    TALLY["accepted"] += 1
    return "accepted", value


@pytest.fixture(scope="module", autouse=True)
def _report_tally():
    yield
    tally.add(
        "core: gates, shared step, EDMD, bases, specs",
        accepted=TALLY["accepted"],
        refused=TALLY["refused"],
        traceback=TALLY["tracebacks"],
        hang=TALLY["hangs"],
        non_finite=TALLY["bad outputs"],
    )


def _refused(call, err, match):
    """Assert a refusal of exactly the kind ``err``, in one line matching ``match``
    (counted; another exception type counts as a traceback)."""
    with pytest.raises(err, match=match):
        kind, exc = run_case(call, clean=(err,))
        if kind == "refused":
            raise exc


# -- check_scalar --------------------------------------------------------------------------
def _id(value):
    """A short test id (pytest's own str() of an int of over 4300 digits raises)."""
    if isinstance(value, int) and abs(value) > 10**20:
        return f"int{value.bit_length()}bits"
    if isinstance(value, Fraction):
        return "fraction"
    return repr(value)[:40]


@pytest.mark.parametrize(
    "value, kwargs, match",
    [
        (2**64, {"integer": True}, r"`x == 18446744073709551616`, must fit in 64 bits"),
        (2**63, {"integer": True}, "must fit in 64 bits"),
        (-(2**63) - 1, {"integer": True}, "must fit in 64 bits"),
        (10**400, {}, r"`x == an integer of 1329 bits`, must be finite"),
        (10**5000, {"integer": True}, "an integer of 16610 bits"),
        (Fraction(10**400, 3), {}, "must be finite"),
        (Fraction(10**5000, 3), {}, "too long to print"),
        (math.nan, {}, r"`x == nan`, must be finite"),
        (-math.inf, {}, r"`x == -inf`, must be finite"),
        (np.float32("nan"), {}, "must be finite"),
        (True, {}, "x must be a real number, got bool"),
        (np.bool_(True), {"integer": True}, "x must be an integer, got bool"),
        ("3", {}, "x must be a real number, got str"),
        (None, {}, "got NoneType"),
        (1j, {}, "got complex"),
        (2.5, {"integer": True}, "x must be an integer, got float"),
        (np.float64(-1.0), {"low": 0.0}, r"`x == -1.0`, must be >= 0"),
        (0, {"low": 0, "low_inclusive": False}, r"`x == 0`, must be > 0"),
        (np.int64(7), {"high": 5, "integer": True}, r"`x == 7`, must be <= 5"),
        (2**64, {"high": 1.0}, r"`x == 18446744073709551616`, must be <= 1"),
    ],
    ids=_id,
)
def test_check_scalar_refuses_with_one_line_naming_the_argument(value, kwargs, match):
    _refused(lambda: check_scalar(value, "x", **kwargs), ArgumentError, match)


@pytest.mark.parametrize(
    "value, kwargs",
    [
        (np.float64(3.5), {}),
        (np.int64(3), {"integer": True}),
        (np.uint8(3), {"integer": True, "low": 1}),
        (2**64, {}),  # a real number that a float holds
        (2**63 - 1, {"integer": True}),
        (-(2**63), {"integer": True}),
        (Fraction(1, 3), {"low": 0, "high": 1}),
        (1e308, {}),
    ],
    ids=_id,
)
def test_check_scalar_accepts_numbers_of_every_kind_unchanged(value, kwargs):
    assert check_scalar(value, "x", **kwargs) is value


@SETTINGS
@given(
    value=st.one_of(
        st.integers(),
        st.floats(),
        st.fractions(),
        st.booleans(),
        st.text(max_size=5),
        st.none(),
        st.complex_numbers(),
    ),
    integer=st.booleans(),
    low=st.one_of(st.none(), st.integers(-5, 5), st.floats(-5, 5)),
    high=st.one_of(st.none(), st.integers(-5, 5), st.floats(-5, 5)),
)
def test_check_scalar_returns_or_refuses_cleanly(value, integer, low, high):
    kind, out = run_case(
        lambda: check_scalar(value, "x", low=low, high=high, integer=integer),
        clean=ArgumentError,
    )
    if kind == "accepted":
        assert out is value and math.isfinite(value)
        assert (low is None or value >= low) and (high is None or value <= high)
    else:
        assert "x" in str(out)


# -- spec strings --------------------------------------------------------------------------
BAD_GATE_SPECS = [
    ("", ArgumentError, "gate spec must be a non-empty string, got ''"),
    ("   ", ArgumentError, "non-empty string"),
    (3, ArgumentError, "gate spec must be a non-empty string, got 3"),
    (None, ArgumentError, "got None"),
    (b"half-plane", ArgumentError, "non-empty string"),
    (["half-plane"], ArgumentError, "non-empty string"),
    ("x" * (MAX_SPEC_LENGTH + 1), ArgumentError, f"at most {MAX_SPEC_LENGTH} characters"),
    (":delta=1", ArgumentError, "gate spec ':delta=1' has no name"),
    ("halfplane", UnknownNameError, "did you mean 'half-plane'"),
    ("nope", UnknownNameError, "unknown gate 'nope'.*known: autonomy, blend"),
    ("half-plane:foo=1", ArgumentError, "unknown option 'foo'; it takes dead_low, dead_high, nu"),
    ("magnitude:delta", ArgumentError, "bad option 'delta'.*expected key=value"),
    ("magnitude:=3", ArgumentError, "expected key=value"),
    ("magnitude:1x=3", ArgumentError, "bad option name '1x'"),
    ("magnitude:delta=1,delta=2", ArgumentError, "option 'delta' given twice"),
    ("magnitude:delta=abc", ArgumentError, "delta must be a real number, got str"),
    ("magnitude:delta=-1", ArgumentError, r"`delta == -1`, must be >= 0"),
    ("magnitude:delta=nan", ArgumentError, r"`delta == nan`, must be finite"),
    ("magnitude:delta=inf", ArgumentError, r"`delta == inf`, must be finite"),
    ("magnitude:delta=1e999", ArgumentError, "must be finite"),
    ("magnitude:delta=true", ArgumentError, "got bool"),
    ("magnitude:delta=[1]", ArgumentError, "got list"),
    ("blend:alpha=2", ArgumentError, r"`alpha == 2`, must be <= 1"),
    ("blend:alpha=(", ArgumentError, "alpha must be a real number, got str"),
    ("half-plane:dead_low=1", ArgumentError, "give both dead_low and dead_high, or neither"),
    ("half-plane:dead_low=1,dead_high=2", DimensionError, "dead_low must be a vector.*scalar"),
    ("half-plane:dead_low=[nan,0],dead_high=[1,1]", ArgumentError, "dead_low must not .*NaN"),
    ("half-plane:dead_low=[0,0],dead_high=[1]", DimensionError, r"dead_high must have 2 entries"),
    ("half-plane:dead_low=[1,0],dead_high=[0,1]", ArgumentError, "dead_low must be <= dead_high"),
    ("half-plane:dead_low=[a,b],dead_high=[0,1]", ArgumentError, "dead_low must be a numeric"),
    ("half-plane:dead_low=[[0]],dead_high=[[1]]", DimensionError, r"shape \(1, 1\)"),
    ("half-plane:dead_low=[1e999],dead_high=[1e999]", None, None),  # [inf, inf]: valid
    ("replace:nu=0", ArgumentError, r"`nu == 0`, must be >= 1"),
    ("replace:nu=2.0", ArgumentError, "nu must be an integer"),
    ("replace:nu=2,dead_low=[0],dead_high=[1]", DimensionError, r"one per input, nu = 2"),
    ("user-only:nu=99999999999999999999", ArgumentError, "must fit in 64 bits"),
]


@pytest.mark.parametrize("spec, err, match", BAD_GATE_SPECS, ids=lambda v: repr(v)[:40])
def test_every_bad_gate_spec_is_one_clean_line(spec, err, match):
    if err is None:
        kind, gate = run_case(lambda: gating.get(spec))
        assert kind == "accepted" and isinstance(gate, gating.Gate)
    else:
        _refused(lambda: gating.get(spec), err, match)


BAD_BASIS_SPECS = [
    ("poly:degree=abc", ArgumentError, "degree must be an integer, got str"),
    ("poly:degree=-1", ArgumentError, r"`degree == -1`, must be >= 1"),
    ("poly:degree=0", ArgumentError, r"`degree == 0`, must be >= 1"),
    ("poly:degree=2.5", ArgumentError, "degree must be an integer, got float"),
    ("poly:degree=4000", ArgumentError, r"`degree == 4000`, must be <= 3999"),
    ("poly:degree=18446744073709551616", ArgumentError, "must fit in 64 bits"),
    ("poly:order=2", ArgumentError, "bad options for basis 'poly': unknown option 'order'"),
    ("poly:degree=50,dim=8", ArgumentError, "1916797311 features, more than MAX_FEATURES"),
    ("poly:dim=0", ArgumentError, r"`dim == 0`, must be >= 1"),
    ("linear:dim=4000", ArgumentError, "4001 features, more than MAX_FEATURES = 4000"),
    ("rbf:n_centers=0", ArgumentError, r"`n_centers == 0`, must be >= 1"),
    ("rbf:n_centers=3999", ArgumentError, r"`n_centers == 3999`, must be <= 3998"),
    ("rbf:n_centers=3998,dim=8", ArgumentError, "4007 features"),
    ("rbf:kind=cubic", ArgumentError, "kind must be one of"),
    ("rbf:kind=[1]", ArgumentError, "kind must be one of"),
    ("rbf:width=0", ArgumentError, r"`width == 0`, must be >= 1e-100"),
    ("rbf:width=1e200", ArgumentError, r"`width == 1e\+200`, must be <= 1e\+100"),
    ("rbf:width=nan", ArgumentError, "must be finite"),
    ("rbf:seed=-1", ArgumentError, r"`seed == -1`, must be >= 0"),
    ("rbf:seed=abc", ArgumentError, "seed must be an integer"),
    ("rbf:centers=[1,2]", DimensionError, "centers must be 2-dimensional"),
    ("rbf:centers=[[]]", DimensionError, r"centers must have shape \(k, d\), k, d >= 1"),
    ("rbf:centers=[[nan]]", ArgumentError, "centers must be finite"),
    ("rbf:centers=[[0,0]],dim=3", DimensionError, r"centers must have shape \(k, 3\)"),
    ("polu:degree=2", UnknownNameError, "did you mean 'poly'"),
    ("", ArgumentError, "basis spec must be a non-empty string"),
]


@pytest.mark.parametrize("spec, err, match", BAD_BASIS_SPECS, ids=lambda v: repr(v)[:40])
def test_every_bad_basis_spec_is_one_clean_line(spec, err, match):
    _refused(lambda: basis.get(spec), err, match)


def test_spec_values_read_inf_and_nan_and_keep_other_text():
    assert parse_spec("half-plane:dead_low=[-inf, -0.5],dead_high=(0, +0.5)") == (
        "half-plane",
        {"dead_low": [-math.inf, -0.5], "dead_high": (0, 0.5)},
    )
    assert parse_spec("rbf:kind=gauss,seed=-3,x=1+2")[1] == {
        "kind": "gauss",
        "seed": -3,
        "x": "1+2",
    }
    assert math.isnan(parse_spec("blend:alpha=NaN")[1]["alpha"])
    gate = gating.get("half-plane:dead_low=[-inf,-0.5],dead_high=[0,0.5]")
    np.testing.assert_array_equal(gate.dead_low, [-np.inf, -0.5])


def test_a_registry_checks_options_against_any_factorys_signature():
    reg = Registry("thing")
    reg.register("needs", lambda size, scale=1.0: (size, scale))
    reg.register("open", lambda **kw: kw)
    reg.register("builtin", dict)  # no signature to read: the factory checks for itself
    _refused(lambda: reg.get("needs"), ArgumentError, "thing 'needs': option 'size' is required")
    _refused(
        lambda: reg.get("needs:size=1,x=2"),
        ArgumentError,
        "unknown option 'x'; it takes size, scale",
    )
    assert reg.get("needs:size=2") == (2, 1.0)
    assert reg.get("open:x=1,y=[inf]") == {"x": 1, "y": [math.inf]}
    assert reg.get("builtin:a=1") == {"a": 1}


def _gate_options():
    opts = {"dead_low", "dead_high", "nu", "delta", "alpha", "foo", "_x"}
    return st.sampled_from(sorted(opts))


def _basis_options():
    opts = {"degree", "dim", "n_centers", "kind", "width", "seed", "centers", "foo"}
    return st.sampled_from(sorted(opts))


VALUE_TEXT = st.one_of(
    st.integers(-(2**70), 2**70).map(str),
    st.floats().map(repr),
    st.sampled_from(["inf", "-inf", "nan", "true", "none", "[]", "[[]]", "(", "[1,", "gauss"]),
    st.lists(st.floats(-3, 3) | st.just(math.inf) | st.just(math.nan), max_size=3).map(str),
    st.lists(st.lists(st.floats(-3, 3), min_size=1, max_size=3), max_size=3).map(str),
    st.text(max_size=8),
)


def _spec(names, options):
    pair = st.tuples(options, VALUE_TEXT).map(lambda kv: f"{kv[0]}={kv[1]}")
    return st.tuples(names, st.lists(pair, max_size=3)).map(
        lambda t: t[0] + (":" + ",".join(t[1]) if t[1] else "")
    )


@SETTINGS
@given(spec=st.one_of(st.text(max_size=40), _spec(st.sampled_from(GATE_NAMES), _gate_options())))
def test_random_gate_specs_build_a_gate_or_are_refused_in_one_line(spec):
    kind, out = run_case(lambda: gating.get(spec))
    assert kind == "refused" or isinstance(out, gating.Gate)


@SETTINGS
@given(spec=st.one_of(st.text(max_size=40), _spec(st.sampled_from(BASIS_NAMES), _basis_options())))
def test_random_basis_specs_build_a_basis_or_are_refused_in_one_line(spec):
    kind, out = run_case(lambda: basis.get(spec))
    if kind == "accepted":
        assert isinstance(out, basis.Basis)
        if out.dim is not None:  # a basis built for a known dimension is within the limit
            assert out.n_features <= basis.MAX_FEATURES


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


# -- bases ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", BASIS_NAMES)
@pytest.mark.parametrize("d", [1, 2, 3, 5, 8])
def test_the_feature_formula_equals_the_built_basis(name, d):
    b = basis.get(name, **({"n_centers": 3} if name == "rbf" else {}))
    n = b.check_dimension(d)
    assert n == b.n_features_for(d)
    Z = np.random.default_rng(d).normal(size=(10, d))
    fitted = b.fit(Z)
    assert fitted.n_features == n == fitted.transform(Z).shape[1]


@st.composite
def basis_case(draw, name):
    """A basis of registry ``name`` with random valid options, and data (n, d) for it."""
    d = draw(st.integers(1, 4))
    options = {}
    if name in ("poly", "polynomial"):
        options["degree"] = draw(st.integers(1, 4))
    if name == "rbf":
        options["kind"] = draw(st.sampled_from(basis.RBF.KINDS))
        options["width"] = draw(st.floats(1e-3, 1e3))
        options["n_centers"] = draw(st.integers(1, 6))
    b = basis.get(name, **options)
    Z = draw(
        st.lists(
            st.lists(st.floats(-1e3, 1e3), min_size=d, max_size=d), min_size=6, max_size=12
        ).map(np.array)
    )
    return b, d, Z


@pytest.mark.parametrize("name", BASIS_NAMES)
@SETTINGS
@given(data=st.data())
def test_every_basis_lifts_finite_data_to_finite_features_of_the_counted_size(name, data):
    b, d, Z = data.draw(basis_case(name))
    m = b.check_dimension(d)
    b.fit(Z)
    run_case(lambda: b.transform(Z), ok=lambda P: P.shape == (len(Z), m) and np.isfinite(P).all())
    run_case(lambda: b.jacobian(Z[0]), ok=lambda J: J.shape == (m, d) and np.isfinite(J).all())
    bad = Z.copy()
    bad[data.draw(st.integers(0, len(Z) - 1)), data.draw(st.integers(0, d - 1))] = data.draw(
        st.sampled_from([math.nan, math.inf, -math.inf])
    )
    _refused(lambda: b.transform(bad), ArgumentError, "Z must be finite, found")
    _refused(lambda: b.jacobian(bad[0] * np.nan), ArgumentError, "z must be finite")
    _refused(lambda: b.jacobian(Z[:2]), DimensionError, rf"z must have shape \({d},\)")
    _refused(lambda: b.transform(Z[:, :0]), DimensionError, rf"Z must have shape \(n, {d}\)")


@pytest.mark.parametrize("name", BASIS_NAMES)
@pytest.mark.parametrize(
    "d, match",
    [
        (0, r"`d == 0`, must be >= 1"),
        (2.5, "d must be an integer"),
        (True, "got bool"),
        (2**64, "must fit in 64 bits"),
        (basis.MAX_FEATURES, "more than MAX_FEATURES = 4000"),
    ],
)
def test_check_dimension_refuses(name, d, match):
    _refused(lambda: basis.get(name).check_dimension(d), ArgumentError, match)


@pytest.mark.parametrize(
    "make",
    [
        lambda: basis.get("poly:degree=50").check_dimension(8),
        lambda: basis.Polynomial(50, dim=8),
        lambda: basis.get("poly:degree=50").fit(np.zeros((3, 8))),
        lambda: basis.Polynomial(3999).check_dimension(2**62),
        lambda: basis.RBF(n_centers=3998).fit(np.zeros((4000, 8))),
        lambda: basis.RBF(centers=np.zeros((3997, 3))),
        lambda: EDMD("poly:degree=50").fit([(np.zeros((4, 6)), np.zeros((3, 2)))]),
        lambda: EDMD(basis.Polynomial(12)).partial_fit([(np.zeros((4, 6)), np.zeros((3, 2)))]),
    ],
)
def test_bases_above_the_limit_are_refused_before_any_enumeration(make):
    _refused(make, ArgumentError, "more than MAX_FEATURES = 4000")


# -- EDMD ----------------------------------------------------------------------------------
def _episodes(rng, n=3, T=30, nx=3, nu=1, scale=1.0):
    eps = []
    for _ in range(n):
        X = np.zeros((T + 1, nx))
        U = rng.uniform(-1, 1, (T, nu))
        X[0] = rng.normal(size=nx)
        for t in range(T):
            X[t + 1] = 0.9 * X[t] + 0.1 * np.roll(X[t], 1) + 0.2 * U[t].sum()
        eps.append((X * scale, U * scale))
    return eps


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        ({"ridge": -1}, ArgumentError, r"`ridge == -1`, must be >= 0"),
        ({"ridge": math.nan}, ArgumentError, r"`ridge == nan`, must be finite"),
        ({"ridge": math.inf}, ArgumentError, "must be finite"),
        ({"ridge": "0.1"}, ArgumentError, "ridge must be a real number, got str"),
        ({"dt": 0}, ArgumentError, r"`dt == 0`, must be > 0"),
        ({"dt": math.nan}, ArgumentError, r"`dt == nan`, must be finite"),
        ({"rcond": math.nan}, ArgumentError, r"`rcond == nan`, must be finite"),
        ({"rcond": -1e-3}, ArgumentError, r"must be >= 0"),
        ({"rcond": 1.0}, ArgumentError, r"`rcond == 1.0`, must be < 1"),
        ({"rcond": True}, ArgumentError, "got bool"),
        ({"basis": "poly:degree=abc"}, ArgumentError, "degree must be an integer"),
        ({"basis": "nope"}, UnknownNameError, "unknown basis 'nope'"),
        ({"basis": 3}, TypeError, "basis must be a Basis or a spec string, got int"),
    ],
)
def test_edmd_refuses_bad_arguments_at_construction(kwargs, err, match):
    with pytest.raises(err, match=match):
        kind, exc = run_case(lambda: EDMD(**kwargs), clean=(*CLEAN, TypeError))
        if kind == "refused":
            raise exc


def test_edmd_checks_its_arguments_again_at_fit(rng):
    edmd = EDMD("linear")
    edmd.rcond = math.nan
    _refused(lambda: edmd.fit(_episodes(rng)), ArgumentError, r"`rcond == nan`")
    _refused(lambda: edmd.partial_fit(_episodes(rng)), ArgumentError, r"`rcond == nan`")


@pytest.mark.parametrize("field, col", [("X", 2), ("U", 0)])
@pytest.mark.parametrize(
    "bad, match",
    [
        (math.nan, "a non-finite value nan"),
        (math.inf, "a non-finite value inf"),
        (-math.inf, "a non-finite value -inf"),
        (1e154, r"a value 1e\+154 .*beyond DATA_LIMIT = 1e\+100 in magnitude; scale the data"),
    ],
)
def test_edmd_refuses_bad_data_naming_the_episode_and_field(rng, field, col, bad, match):
    eps = _episodes(rng)
    eps[1][0 if field == "X" else 1][4, col] = bad
    _refused(lambda: EDMD("linear").fit(eps), ArgumentError, rf"episodes\[1\]: {field} has {match}")
    _refused(
        lambda: EDMD("linear", ridge=0.1).partial_fit(eps),
        ArgumentError,
        rf"episodes\[1\]: {field} has",
    )


@pytest.mark.parametrize(
    "spec",
    ["linear", "poly:degree=2", "poly:degree=4", "rbf:n_centers=5", "rbf:n_centers=5,kind=gauss"],
)
@SETTINGS
@given(exponent=st.integers(-100, 100), seed=st.integers(0, 2**32 - 1), ridge=st.booleans())
def test_edmd_on_data_of_any_scale_fits_finite_or_refuses_cleanly(spec, exponent, seed, ridge):
    eps = _episodes(np.random.default_rng(seed), scale=10.0**exponent)
    edmd = EDMD(spec, ridge=1e-6 if ridge else 0.0)

    def fit():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RankDeficiencyWarning)  # at extreme scales
            return edmd.fit(eps)

    kind, out = run_case(fit, ok=lambda model: np.isfinite(model.K).all())
    if kind == "refused":
        assert "episodes[" in str(out) or "not finite" in str(out)
        assert isinstance(out, ArgumentError)


def test_edmd_names_the_episode_whose_lift_or_sums_overflow(rng):
    eps = _episodes(rng)
    eps[2] = (eps[2][0] * 1e90, eps[2][1])
    _refused(
        lambda: EDMD("poly:degree=4").fit(eps),
        ArgumentError,
        r"episodes\[2\]: row 0 of \(X, U\) lifts to a non-finite feature under basis "
        r"'poly:degree=4'",
    )
    eps[2] = (eps[2][0] * 1e-30, eps[2][1])  # |z| ~ 1e60: features finite, their squares not
    _refused(
        lambda: EDMD("poly:degree=3").fit(eps),
        ArgumentError,
        r"episodes\[2\]: the sums of lifted products over its rows overflow",
    )


def test_a_failed_partial_fit_keeps_the_model_it_had(rng):
    edmd = EDMD("poly:degree=4", ridge=1e-3)
    good = _episodes(rng)
    model = edmd.fit(good)
    bad = _episodes(rng)
    bad[1] = (bad[1][0] * 1e90, bad[1][1])
    _refused(lambda: edmd.partial_fit([good[0], *bad]), ArgumentError, r"episodes\[2\]")
    assert edmd._model is model
    more = _episodes(rng)
    np.testing.assert_allclose(
        edmd.partial_fit(more).K,
        EDMD("poly:degree=4", ridge=1e-3).fit(good + more).K,
        rtol=1e-6,
        atol=1e-8,
    )


def test_a_recursion_whose_solution_overflows_is_refused_and_keeps_nothing(rng):
    eps = _episodes(rng)
    eps[0] = (eps[0][0] * 1e90, eps[0][1])  # lifted features 1e180: finite, their products not
    edmd = EDMD("poly:degree=2", ridge=1.0)
    _refused(
        lambda: edmd.partial_fit(eps),
        ArgumentError,
        r"episodes\[0\]: the recursive least-squares products overflow under basis 'poly:degree=2'",
    )
    assert edmd._rls is None and not hasattr(edmd, "_model")


@pytest.mark.parametrize("name", BASIS_NAMES)
def test_predict_and_rollout_refuse_non_finite_inputs(rng, name):
    model = EDMD(basis.get(name, **({"n_centers": 5} if name == "rbf" else {}))).fit(_episodes(rng))
    x, u = np.zeros(3), np.zeros(1)
    for bad in (math.nan, math.inf):
        xb, ub = x.copy(), u.copy()
        xb[1], ub[0] = bad, bad
        _refused(
            lambda xb=xb: model.predict(xb, u),
            ArgumentError,
            rf"x must be finite, found {bad} at index \(1,\)",
        )
        _refused(lambda ub=ub: model.predict(x, ub), ArgumentError, "u must be finite")
        _refused(
            lambda xb=xb: model.rollout(xb, np.zeros((3, 1))), ArgumentError, "x0 must be finite"
        )
        _refused(
            lambda ub=ub: model.rollout(x, np.array([[0.0], ub])),
            ArgumentError,
            r"U must be finite, found .* at index \(1, 0\)",
        )
        _refused(lambda xb=xb: model.linearize(xb), ArgumentError, "x0 must be finite")
    _refused(
        lambda: model.rollout(np.zeros(2), np.zeros((3, 1))),
        DimensionError,
        r"x0 must have shape \(3,\)",
    )


def test_a_diverging_rollout_is_a_named_error_not_inf():
    X = 3.0 ** np.arange(12.0)[:, None]
    model = EDMD("linear").fit([(X, np.zeros((11, 1))), (X * -2, np.ones((11, 1)))])
    _refused(
        lambda: model.rollout(np.ones(1), np.zeros((1000, 1))),
        NumericalError,
        r"rollout: the state leaves the float range at step \d+ of 1000",
    )
    _refused(lambda: model.predict([1e308], [0.0]), NumericalError, "not finite")
    assert np.isfinite(model.rollout(np.ones(1), np.zeros((10, 1)))).all()
