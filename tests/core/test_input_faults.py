"""Faults at the core's entry points: check_scalar and spec strings (gates, bases, any
registry) refuse bad input with one line naming it; random specs build or are refused.

Every case is counted (:mod:`tests.cases`); the table closes the run.
"""

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpc_koopman import basis, gating
from mpc_koopman.core.errors import (
    ArgumentError,
    DimensionError,
    UnknownNameError,
)
from mpc_koopman.core.registry import MAX_SPEC_LENGTH, Registry, parse_spec
from mpc_koopman.core.validation import check_scalar
from tests.cases import Cases

CASES = Cases("core: check_scalar and specs")
run_case, _refused = CASES.run, CASES.refused
_report_cases = CASES.fixture()
GATE_NAMES = gating.names(needs_state=False)
BASIS_NAMES = basis.names()
SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])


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


