import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mpc_koopman import gating
from mpc_koopman.errors import UnknownNameError

vec = arrays(float, 2, elements=st.floats(-1, 1, allow_nan=False))
LANDER_DEAD = {"dead_low": [-np.inf, -0.5], "dead_high": [0.0, 0.5]}

ALL = ["half-plane", "magnitude:delta=0.3", "replace", "blend:alpha=0.4", "user-only", "autonomy"]


@pytest.mark.parametrize("spec", ALL)
@pytest.mark.parametrize("dead", [False, True], ids=["raw", "actuator-aware"])
@settings(max_examples=200, deadline=None)
@given(uu=vec, uo=vec)
def test_every_gate_stays_between_its_inputs(spec, dead, uu, uo):
    gate = gating.get(spec, **(LANDER_DEAD if dead else {}))
    out = gate(uu, uo)
    assert out.shape == (2,) and np.all(np.isfinite(out))
    lo, hi = np.minimum(np.minimum(uu, uo), 0), np.maximum(np.maximum(uu, uo), 0)
    assert np.all(out >= lo - 1e-12) and np.all(out <= hi + 1e-12)


@settings(max_examples=300, deadline=None)
@given(uu=vec, uo=vec)
def test_half_plane_promise(uu, uo):
    out = gating.HalfPlane()(uu, uo)
    same = np.sign(uu) == np.sign(uo)
    np.testing.assert_array_equal(out[same], uu[same])
    np.testing.assert_array_equal(out[~same], 0.0)


@settings(max_examples=300, deadline=None)
@given(uu=vec, uo=vec, delta=st.floats(0, 2))
def test_magnitude_promise(uu, uo, delta):
    out = gating.Magnitude(delta)(uu, uo)
    assert np.all(np.abs(out - uo) <= delta + 1e-12)
    inside = np.abs(uu - uo) < delta - 1e-9  # strictly inside, clear of round-off
    np.testing.assert_array_equal(out[inside], uu[inside])  # a close user is not touched


@settings(max_examples=300, deadline=None)
@given(uu=vec, uo=vec)
def test_replace_promise(uu, uo):
    out = gating.Replace()(uu, uo)
    same = np.sign(uu) == np.sign(uo)
    np.testing.assert_array_equal(out[same], uu[same])
    np.testing.assert_array_equal(out[~same], uo[~same])


@settings(max_examples=200, deadline=None)
@given(uu=vec, uo=vec, alpha=st.floats(0, 1))
def test_blend_promise(uu, uo, alpha):
    np.testing.assert_allclose(gating.Blend(alpha)(uu, uo), alpha * uo + (1 - alpha) * uu)


@given(uu=vec, uo=vec)
def test_baselines(uu, uo):
    np.testing.assert_array_equal(gating.UserOnly()(uu, uo), uu)
    np.testing.assert_array_equal(gating.Autonomy()(uu, uo), uo)


@pytest.mark.parametrize(
    "u_user, u_opt, raw, aware",
    [
        # main engine: both "off" (<= 0) agree only when aware
        ([-0.8, 0.0], [-0.3, 0.0], [-0.8, 0.0], [-0.8, 0.0]),
        ([0.0, 0.0], [-0.3, 0.0], [0.0, 0.0], [0.0, 0.0]),
        ([-0.2, 0.0], [0.6, 0.0], [0.0, 0.0], [0.0, 0.0]),
        # side engines: u* = 0.3 fires nothing, so a user's 0.8 (fires) is blocked when aware
        ([0.0, 0.8], [0.0, 0.3], [0.0, 0.8], [0.0, 0.0]),
        # both inside the side dead zone, opposite raw signs: aware counts them as agreeing
        ([0.0, -0.4], [0.0, 0.3], [0.0, 0.0], [0.0, -0.4]),
    ],
)
def test_actuator_aware_half_plane(u_user, u_opt, raw, aware):
    np.testing.assert_array_equal(gating.HalfPlane()(u_user, u_opt), raw)
    np.testing.assert_array_equal(gating.HalfPlane(**LANDER_DEAD)(u_user, u_opt), aware)


def test_agreement_and_spec_round_trip():
    g = gating.get("magnitude:delta=0.25")
    assert isinstance(g, gating.Magnitude) and g.delta == 0.25
    assert gating.get(g.spec).delta == 0.25
    np.testing.assert_array_equal(g.agreement([0.5, -0.5], [0.1, 0.2]), [True, False])
    assert set(gating.names()) == {
        "half-plane",
        "magnitude",
        "replace",
        "blend",
        "user-only",
        "autonomy",
    }


@pytest.mark.parametrize(
    "call, err, match",
    [
        (lambda: gating.get("halfplane"), UnknownNameError, "did you mean 'half-plane'"),
        (lambda: gating.Magnitude(-0.1), ValueError, "`delta == -0.1`, must be >= 0"),
        (lambda: gating.Blend(1.5), ValueError, "`alpha == 1.5`, must be <= 1"),
        (lambda: gating.HalfPlane(dead_low=[0, 0]), ValueError, "give both dead_low and dead_high"),
        (
            lambda: gating.HalfPlane(dead_low=[1], dead_high=[0]),
            ValueError,
            "dead_low must be <= dead_high",
        ),
        (lambda: gating.HalfPlane()([1, 2], [1]), ValueError, "same shape"),
        (lambda: gating.get("magnitude:delta"), ValueError, "expected key=value"),
    ],
)
def test_errors(call, err, match):
    with pytest.raises(err, match=match):
        call()


class _Negating(gating.Gate):
    """A user's gate that defines only the per-value rule: its array form comes from it."""

    name = "negating"

    @staticmethod
    def _rule(user, opt, agree):
        return opt if agree else -user


@pytest.mark.parametrize("spec", [*ALL, "negating"])
@pytest.mark.parametrize("dead", [False, True], ids=["raw", "actuator-aware"])
@settings(max_examples=60, deadline=None)
@given(
    uu=arrays(float, (5, 2), elements=st.floats(-2, 2)),
    uo=arrays(float, (5, 2), elements=st.floats(-2, 2)),
)
def test_the_array_form_equals_the_rule_row_by_row(spec, dead, uu, uo):
    """apply_array (the study's many trials at once) gives each row what apply gives it."""
    zones = {"dead_low": [-np.inf, -0.5], "dead_high": [0.0, 0.5]} if dead else {}
    gate = _Negating(**zones) if spec == "negating" else gating.get(spec, **zones)
    u, agree = gate.apply_array(uu, uo)
    for i in range(len(uu)):
        want, want_agree = gate.apply(uu[i], uo[i])
        np.testing.assert_allclose(u[i], want, rtol=1e-15, atol=0)
        np.testing.assert_array_equal(agree[i], want_agree)


def test_the_array_form_reads_nan_as_sign_zero_like_the_rule():
    gate = gating.get("replace")
    uu, uo = np.array([[np.nan, 0.3]]), np.array([[0.0, -0.2]])
    u, agree = gate.apply_array(uu, uo)
    want_u, want_agree = gate.apply(uu[0], uo[0])
    np.testing.assert_array_equal(agree[0], want_agree)
    np.testing.assert_array_equal(u[0], want_u)
