import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mpc_koopman import gating
from mpc_koopman.core.errors import ArgumentError, DimensionError, UnknownNameError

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
    assert set(gating.names(needs_state=False)) == {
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
    """A user's gate that defines only its rule (on arrays (k, nu))."""

    name = "negating"

    def rule(self, u_user, u_opt, agree):
        return np.where(agree, u_opt, -u_user)


class _Scaled(gating.Gate):
    """A user's gate with a parameter of its own, kept under its name."""

    name = "scaled"

    def __init__(self, gain=1.0, dead_low=None, dead_high=None, nu=None):
        super().__init__(dead_low, dead_high, nu)
        self.gain = gain

    def rule(self, u_user, u_opt, agree):
        return self.gain * np.where(agree, u_user, 0.0)


def _variants(name):
    """The gate ``name`` with its defaults, dead zones, a size and another option value."""
    option = {"magnitude": {"delta": 0.25}, "blend": {"alpha": 0.125}}.get(name, {})
    return [
        gating.get(name),
        gating.get(name, **LANDER_DEAD),
        gating.get(name, nu=2),
        gating.get(name, **option, dead_low=[-np.inf, -0.25], dead_high=[1e300, 0.5]),
    ]


@pytest.mark.parametrize("name", gating.names(needs_state=False))
def test_every_gate_is_a_value_its_spec_and_a_pickle_give_back(name):
    gates = _variants(name)
    for gate in gates:
        again = gating.get(gate.spec)
        assert again == gate and hash(again) == hash(gate) and again.spec == gate.spec
        assert pickle.loads(pickle.dumps(gate)) == gate
        assert repr(gate).startswith(type(gate).__name__ + "(")
        if gate.dead_zone is not None:
            assert "dead_low=" in gate.spec and "dead_high=" in repr(gate)
    assert len(set(gates)) == len(gates)  # each variant differs from the others
    assert gates[0] != gates[0].spec and gates[0] == gating.get(name)


def test_the_spec_names_the_dead_zones_as_written():
    gate = gating.get("half-plane:dead_low=[-inf,-0.5],dead_high=[0,0.5]")
    assert gate.spec == "half-plane:dead_low=[-inf,-0.5],dead_high=[0,0.5]"
    assert repr(gate) == "HalfPlane(dead_low=[-inf,-0.5], dead_high=[0,0.5])"
    assert gating.get("magnitude:delta=0.1,nu=2").spec == "magnitude:delta=0.1,nu=2"
    assert gating.DeadZone([0, 1], [2, 3]) == gating.DeadZone([0.0, 1.0], [2.0, 3.0])
    assert repr(gating.DeadZone([-np.inf], [0.5])) == "DeadZone(low=[-inf], high=[0.5])"


def test_a_users_gate_is_a_value_through_its_init_parameters():
    assert _Scaled(2.0) == _Scaled(2.0) and hash(_Scaled(2.0)) == hash(_Scaled(2.0))
    assert _Scaled(2.0) != _Scaled(3.0) and _Scaled(2.0).spec == "scaled:gain=2"
    assert _Negating(**LANDER_DEAD) != _Negating() and _Negating().spec == "negating"
    assert _Negating() != gating.HalfPlane()  # same parameters, another class


GATES = [*(pytest.param(name, id=name) for name in gating.names(needs_state=False)),
         "negating", "scaled"]


def _gate(name, zones):
    if name == "negating":
        return _Negating(**zones)
    if name == "scaled":
        return _Scaled(0.5, **zones)
    return gating.get(name, **zones)


@pytest.mark.parametrize("name", GATES)
@pytest.mark.parametrize("dead", [False, True], ids=["raw", "actuator-aware"])
@settings(max_examples=60, deadline=None)
@given(
    uu=arrays(float, (5, 2), elements=st.floats(-2, 2)),
    uo=arrays(float, (5, 2), elements=st.floats(-2, 2)),
)
def test_the_rule_on_rows_equals_one_system_at_a_time(name, dead, uu, uo):
    """apply on (k, nu) (many systems at once) gives each row what the gate gives it alone,
    a user's gate that defines only its rule as well as the built-in ones."""
    gate = _gate(name, LANDER_DEAD if dead else {})
    u, agree = gate.apply(uu, uo)
    assert u.shape == agree.shape == (5, 2)
    for i in range(len(uu)):
        np.testing.assert_array_equal(u[i], gate(uu[i], uo[i]))
        np.testing.assert_array_equal(agree[i], gate.agreement(uu[i], uo[i]))


@pytest.mark.parametrize("name", gating.names(needs_state=False))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_gate_called_directly_refuses_non_finite_inputs(name, bad):
    gate = gating.get(name, **LANDER_DEAD)
    with pytest.raises(ArgumentError, match=r"u_user must be finite"):
        gate([bad, 0.3], [0.5, 0.2])
    with pytest.raises(ArgumentError, match=r"u_opt must be finite"):
        gate([0.1, 0.3], [0.5, bad])


def test_dead_zones_give_effective_signs_and_what_the_actuators_do():
    zone = gating.DeadZone(*LANDER_DEAD.values())
    U = np.array([[-0.8, 0.3], [0.2, -0.6], [0.0, 0.5]])
    np.testing.assert_array_equal(zone.signs(U), [[0, 0], [1, -1], [0, 0]])
    np.testing.assert_array_equal(zone.actuated(U), [[0, 0], [0.2, -0.6], [0, 0]])
    with pytest.raises(ArgumentError, match="a DeadZone needs both bounds"):
        gating.DeadZone(None, None)
    with pytest.raises(DimensionError, match=r"dead_low must have 3 entries"):
        gating.HalfPlane(**LANDER_DEAD).check_nu(3)
