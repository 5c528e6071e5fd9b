"""Faults of bases and EDMD: bad arguments and data refused naming the episode and field,
data of any scale fitted finite or refused, overflow named, a failed update keeps the model.

Every case is counted (:mod:`tests.cases`); the table closes the run.
"""

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpc_koopman import EDMD, basis
from mpc_koopman.core.errors import (
    ArgumentError,
    DimensionError,
    NumericalError,
    RankDeficiencyWarning,
    UnknownNameError,
)
from tests.cases import CLEAN, Cases

CASES = Cases("models: bases and EDMD")
run_case, _refused = CASES.run, CASES.refused
_report_cases = CASES.fixture()
BASIS_NAMES = basis.names()
SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])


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
