"""Synthetic pilots: each trait's observable effect, determinism, learning, the population."""

import json
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.pilots import (
    DEAD_ZONE,
    Participant,
    Pilot,
    Population,
    Traits,
    delay_steps,
    make_population,
)


def policy(x):
    """A pure base policy: u = (-x0, 0.5 x1), so every state gives a distinct input."""
    return np.array([-x[0], 0.5 * x[1]])


def states(T=200, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, size=(T, 3))


def fly(traits, X, seed=0, trial=0):
    pilot = Pilot(policy, traits)
    pilot.start_trial(np.random.default_rng(seed), trial)
    return np.array([pilot.act(x) for x in X])


def base(X):
    return np.array([policy(x) for x in X])


def test_ideal_traits_reproduce_the_base_policy():
    X = states()
    np.testing.assert_array_equal(fly(Traits(), X), base(X))


@pytest.mark.parametrize("k", [1, 3])
def test_delay_shifts_the_output_by_k_steps(k):
    X = states()
    U = fly(Traits(delay=k), X)
    np.testing.assert_array_equal(U[:k], 0.0)  # stick at rest until the first reaction
    np.testing.assert_array_equal(U[k:], base(X)[:-k])


def test_dead_zone_zeroes_small_inputs_only():
    X = states() * 0.2  # inputs up to 0.2 in magnitude
    U, ref = fly(Traits(dead_zone=0.05), X), base(X)
    small = np.abs(ref) < 0.05
    assert small.any() and (~small).any()
    np.testing.assert_array_equal(U[small], 0.0)
    np.testing.assert_array_equal(U[~small], ref[~small])


def test_saturation_clips():
    X = states() * 3
    U, ref = fly(Traits(saturation=0.7), X), base(X)
    np.testing.assert_array_equal(U, np.clip(ref, -0.7, 0.7))
    assert (np.abs(ref) > 0.7).any()


def test_gain_scales():
    X = states() * 0.5
    np.testing.assert_allclose(fly(Traits(gain=0.6), X), 0.6 * base(X))


def test_sticky_repeats_the_last_output():
    X = states(2000)
    U = fly(Traits(sticky=1.0), X)
    np.testing.assert_array_equal(U, np.repeat(base(X)[:1], len(X), axis=0))
    U = fly(Traits(sticky=0.4), X)
    repeated = np.all(U[1:] == U[:-1], axis=1)
    assert repeated.mean() == pytest.approx(0.4, abs=0.04)
    # a step that is not a repeat is the base policy on the current state
    fresh = np.flatnonzero(~repeated) + 1
    np.testing.assert_array_equal(U[fresh], base(X)[fresh])


def test_bursts_flip_one_input_for_a_geometric_number_of_steps():
    X = states(20000)
    U, ref = fly(Traits(burst_rate=0.02, burst_length=8.0), X), base(X)
    flipped = U != ref
    np.testing.assert_array_equal(U[flipped], -ref[flipped])
    assert not np.any(flipped.all(axis=1))  # never both inputs at once
    runs = []
    for d in range(2):
        f = np.concatenate([[0], flipped[:, d].astype(int), [0]])
        starts, ends = np.flatnonzero(np.diff(f) == 1), np.flatnonzero(np.diff(f) == -1)
        runs.extend(ends - starts)
    # adjacent bursts can merge into one run, so the mean run is a little above 8
    assert 7.0 < np.mean(runs) < 10.0
    assert 0.05 < flipped.any(axis=1).mean() < 0.25


def test_remnant_has_the_stated_spread():
    X = states(5000)
    E = fly(Traits(noise=0.2, saturation=100.0), X) - base(X)
    np.testing.assert_allclose(E.std(axis=0), 0.2, rtol=0.05)
    assert abs(E.mean()) < 0.01


def test_same_seed_same_inputs_other_seed_other_inputs():
    t = Traits(
        delay=2,
        noise=0.1,
        sticky=0.2,
        burst_rate=0.01,
        burst_length=5,
        gain=0.8,
        dead_zone=0.05,
        saturation=0.9,
    )
    X = states(500)
    np.testing.assert_array_equal(fly(t, X, seed=5), fly(t, X, seed=5))
    assert not np.array_equal(fly(t, X, seed=5), fly(t, X, seed=6))


def test_pickle_mid_trial_continues_identically():
    t = Traits(delay=2, noise=0.1, sticky=0.2, burst_rate=0.05, burst_length=5)
    X = states(600)
    pilot = Pilot(policy, t, id="P07")
    pilot.start_trial(np.random.default_rng(1), 3)
    first = [pilot.act(x) for x in X[:300]]
    clone = pickle.loads(pickle.dumps(pilot))
    np.testing.assert_array_equal([pilot.act(x) for x in X[300:]], [clone.act(x) for x in X[300:]])
    assert clone.id == "P07" and len(first) == 300


def test_learning_reduces_noise_and_gain_error_over_trials():
    t = Traits(
        noise=0.3,
        sticky=0.4,
        burst_rate=0.01,
        gain=0.6,
        learning_trials=5.0,
        plateau=0.25,
        saturation=100.0,
    )
    assert t.residual(0) == 1.0
    assert t.residual(5) == pytest.approx(0.25 + 0.75 * np.exp(-1))
    late = t.at_trial(1000)
    assert late.noise == pytest.approx(0.075) and late.gain == pytest.approx(0.9)
    assert late.delay == t.delay and late.dead_zone == t.dead_zone
    noise = [t.at_trial(n).noise for n in range(20)]
    assert np.all(np.diff(noise) < 0)
    # observable: the pilot's error about the base policy shrinks with practice
    X = states(3000)
    err0 = np.abs(fly(t, X, trial=0) - base(X)).mean()
    err20 = np.abs(fly(t, X, trial=20) - base(X)).mean()
    assert err20 < 0.5 * err0
    # no learning at plateau 1
    assert Traits(noise=0.3, plateau=1.0).at_trial(50).noise == 0.3


@settings(max_examples=30, deadline=None)
@given(
    dz=st.floats(0.0, 0.3),
    sat=st.floats(0.1, 2.0),
    noise=st.floats(0.0, 0.5),
    sticky=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_outputs_respect_dead_zone_and_saturation(dz, sat, noise, sticky, seed):
    t = Traits(
        delay=1,
        noise=noise,
        sticky=sticky,
        burst_rate=0.1,
        burst_length=3,
        dead_zone=dz,
        saturation=sat,
    )
    U = np.abs(fly(t, states(60) * 2, seed=seed))
    assert np.all(U <= sat)
    assert np.all((U == 0) | (U >= min(dz, sat)))


def test_errors():
    with pytest.raises(RuntimeError, match="start_trial"):
        Pilot(policy).act(np.zeros(3))
    with pytest.raises(ArgumentError, match="Generator"):
        Pilot(policy).start_trial(np.random.RandomState(0))
    with pytest.raises(ArgumentError, match="sticky == 1.5"):
        Traits(sticky=1.5)
    with pytest.raises(ArgumentError, match="dead_zone == 1.0"):
        Traits(dead_zone=1.0)
    with pytest.raises(ArgumentError, match="delay must be an integer"):
        Traits(delay=2.5)
    with pytest.raises(ArgumentError, match="unknown trait"):
        Traits.from_dict({"delay": 1, "tremor": 0.1})
    with pytest.raises(ArgumentError, match="group must be one of"):
        Participant("X1", "novice", 0.1, Traits())


def test_delay_steps_pacing():
    assert delay_steps(0.3) == 3  # 0.02 s steps at 0.2x real time: 0.1 s wall per step
    assert delay_steps(0.3, dt=0.02, speed=1.0) == 15  # real time
    assert delay_steps(0.0) == 0


# ---------------------------------------------------------------- population
def test_population_shape_and_ids():
    pop = make_population(11)
    assert len(pop) == 20
    assert pop.ids == [f"P{i:02d}" for i in range(1, 17)] + ["G1", "G2", "G3", "E1"]
    assert len(pop.individuals) == 16 and len(pop.general) == 3 and pop.expert.id == "E1"
    assert pop["G2"].group == "general"
    with pytest.raises(KeyError, match="no participant"):
        pop["P99"]


def test_population_is_a_function_of_the_seed():
    a, b, c = make_population(11), make_population(11), make_population(12)
    assert a.to_dict() == b.to_dict()
    assert a.to_dict()["participants"] != c.to_dict()["participants"]


def test_population_traits_are_diverse_and_ordered_by_group():
    pop = make_population(11)
    ind = pop.individuals
    for name in ("noise", "sticky", "burst_rate", "gain", "learning_trials"):
        values = [p.traits.to_dict()[name] for p in ind]
        assert np.std(values) > 0.1 * np.mean(values), name
    assert len({p.traits.delay for p in ind}) >= 2
    skills = sorted(p.skill for p in ind)
    assert skills[0] < 0.2 and skills[-1] > 0.8  # stratified: the range is covered
    e = pop.expert.traits
    for g in pop.general:
        assert g.skill < min(skills)
        assert g.traits.noise > e.noise and g.traits.delay > e.delay
        assert g.traits.burst_rate > e.burst_rate and g.traits.gain < e.gain
    assert all(p.traits.dead_zone == DEAD_ZONE for p in pop)
    # pacing: 0.2-0.4 s human delays at 0.2x real time are 2-4 steps
    assert all(1 <= p.traits.delay <= 5 for p in pop)


def test_population_round_trip_and_pilots():
    pop = make_population(3, n=4, n_general=2)
    d = json.loads(json.dumps(pop.to_dict()))
    again = Population.from_dict(d)
    assert again.to_dict() == pop.to_dict() and again.ids == [
        "P01",
        "P02",
        "P03",
        "P04",
        "G1",
        "G2",
        "E1",
    ]
    pilot = again["P02"].pilot(policy)
    assert pilot.id == "P02" and pilot.traits == pop["P02"].traits
    with pytest.raises(ArgumentError, match="unique"):
        Population([pop["P01"], pop["P01"]])


def test_documented_burst_coverage_of_the_calibrated_ranges():
    # docs/pilots.md: one input reversed about 45 % of steps at skill 0, about 17 % at skill 1
    from mpc_koopman.pilots import population_spec

    spec = population_spec("calibrated")
    _NOVICE, _SKILLED = spec.novice, spec.skilled
    X = states(20000)
    for ends, want in ((_NOVICE, 0.45), (_SKILLED, 0.17)):
        t = Traits(burst_rate=ends["burst_rate"], burst_length=ends["burst_length"])
        flipped = (fly(t, X) != base(X)).any(axis=1).mean()
        assert flipped == pytest.approx(want, abs=0.04)
    assert _NOVICE["gain"] < _SKILLED["gain"] == 1.0
    assert _NOVICE["plateau"] > _SKILLED["plateau"]  # novices keep more of their deficit
