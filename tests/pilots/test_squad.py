"""The vectorised pilots (:class:`mpc_koopman.pilots.Squad`) against a step-by-step reference
of the traits, and their independence from the company a trial keeps."""

import math
from collections import deque

import numpy as np
import pytest

from mpc_koopman.pilots import Pilot, Squad, Traits, make_population

CHUNK = 256


def linear_policy(x):
    """A policy without transcendental functions (numpy and math agree to the bit on it)."""
    x = np.asarray(x, dtype=float)
    return np.stack([-0.8 * x[..., 0] + 0.3 * x[..., 1], 0.5 * x[..., 2] - x[..., 3]], axis=-1)


linear_policy.batch = linear_policy


def reference_inputs(traits, rng, X):
    """The traits applied one step at a time, on Python floats (the definition in the
    pilots module docstring), for the states X (T, nx)."""
    nu = 2
    seen, last, left, dim = deque(maxlen=traits.delay + 1), None, 0, 0
    out = []
    for k, x in enumerate(X):
        if k % CHUNK == 0:
            uni = rng.random((CHUNK, 4)).tolist()
            nrm = rng.standard_normal((CHUNK, nu)).tolist()
        a, n = uni[k % CHUNK], nrm[k % CHUNK]
        seen.append(x)
        if left == 0 and a[1] < traits.burst_rate:
            q = 1.0 / traits.burst_length
            left = 1 if q >= 1.0 else 1 + int(math.log1p(-a[2]) / math.log1p(-q))
            dim = min(int(a[3] * nu), nu - 1)
        in_burst = left > 0
        left -= in_burst
        if last is not None and a[0] < traits.sticky:
            out.append(list(last))
            continue
        if len(seen) <= traits.delay:
            u = [0.0] * nu
        else:
            u = [traits.gain * v for v in linear_policy(seen[0]).tolist()]
        if in_burst:
            u[dim] = -u[dim]
        u = [v + traits.noise * m for v, m in zip(u, n)]
        u = [
            0.0 if abs(v) < traits.dead_zone else min(max(v, -traits.saturation), traits.saturation)
            for v in u
        ]
        last = u
        out.append(u)
    return np.array(out)


TRAITS = [
    Traits(),
    Traits(
        delay=3,
        noise=0.2,
        sticky=0.3,
        burst_rate=0.1,
        burst_length=12.0,
        gain=0.7,
        dead_zone=0.05,
        saturation=0.8,
    ),
    Traits(burst_rate=0.5, burst_length=300.0),  # bursts longer than a chunk of draws
    Traits(delay=7, burst_rate=1.0, burst_length=1.0, sticky=1.0),
]


@pytest.mark.parametrize("traits", TRAITS, ids=range(len(TRAITS)))
def test_squad_equals_the_step_by_step_reference(traits):
    X = np.random.default_rng(0).uniform(-1, 1, size=(700, 4))  # crosses two chunk borders
    squad = Squad(linear_policy, capacity=1)
    squad.start(0, traits, np.random.default_rng(5))
    got = np.array([squad.act(x[None])[0] for x in X])
    np.testing.assert_array_equal(got, reference_inputs(traits, np.random.default_rng(5), X))


def test_a_trial_flies_the_same_in_any_slot_and_company():
    """Five trials stepped together, with slots moved as trials end, give each trial what it
    gives alone."""
    people = make_population(3, n=5).individuals
    traits = [p.traits.at_trial(2) for p in people]
    X = np.random.default_rng(1).uniform(-1, 1, size=(400, 5, 4))
    alone = []
    for i, t in enumerate(traits):
        squad = Squad(linear_policy, 1)
        squad.start(0, t, np.random.default_rng(i))
        alone.append([squad.act(X[k, i][None])[0] for k in range(400)])
    squad = Squad(linear_policy, capacity=8)
    order = list(range(5))  # slot -> trial
    for slot, i in enumerate(order):
        squad.start(slot, traits[i], np.random.default_rng(i))
    together = {i: [] for i in range(5)}
    for k in range(400):
        if k == 150:  # trial in slot 1 leaves; the last slot's trial moves into it
            order[1] = order.pop()
            squad.move(len(order), 1)
        u = squad.act(X[k, order])
        for slot, i in enumerate(order):
            together[i].append(u[slot])
    for i in range(5):
        n = len(together[i])
        np.testing.assert_array_equal(np.array(together[i]), np.array(alone[i])[:n])


def test_pilot_is_a_squad_of_one():
    t = Traits(delay=2, noise=0.1, sticky=0.2)
    X = np.random.default_rng(2).uniform(-1, 1, size=(50, 4))
    pilot = Pilot(linear_policy, t)
    pilot.start_trial(np.random.default_rng(9), trial_index=0)
    np.testing.assert_array_equal(
        [pilot.act(x) for x in X], reference_inputs(t, np.random.default_rng(9), X)
    )


def test_a_longer_delay_joining_keeps_the_others_history():
    squad = Squad(linear_policy, capacity=2)
    short = Traits(delay=1)
    squad.start(0, short, np.random.default_rng(0))
    X = np.random.default_rng(3).uniform(-1, 1, size=(30, 4))
    for x in X[:10]:
        squad.act(x[None])
    squad.start(1, Traits(delay=6), np.random.default_rng(1))  # the ring grows
    got = [squad.act(np.stack([x, x]))[0] for x in X[10:]]
    np.testing.assert_array_equal(got, reference_inputs(short, np.random.default_rng(0), X)[10:])


def test_a_slot_that_joins_later_draws_its_own_numbers():
    """A trial started in a slot beyond those acting for a few steps still gets its draws
    when it joins (the chunk countdown covered only the slots acting)."""
    t = Traits(noise=0.3, sticky=0.2, burst_rate=0.2, burst_length=5.0)
    X = np.random.default_rng(6).uniform(-1, 1, size=(40, 4))
    squad = Squad(linear_policy, capacity=2)
    squad.start(0, t, np.random.default_rng(0))
    squad.start(1, t, np.random.default_rng(1))
    for x in X[:5]:
        squad.act(x[None])  # only slot 0 acts
    got = [squad.act(np.stack([x, x]))[1] for x in X[:20]]
    np.testing.assert_array_equal(got, reference_inputs(t, np.random.default_rng(1), X[:20]))


def test_a_policy_undefined_at_the_origin_gives_zeros_before_the_delay():
    """Before the delay has passed the input is 0 whatever the policy would say of the states
    the ring holds (they are the trial's first state, not zeros)."""

    def inverse(x):
        x = np.asarray(x, dtype=float)
        return np.stack([1.0 / x[..., 0], 1.0 / x[..., 1]], axis=-1)

    inverse.batch = inverse
    squad = Squad(inverse, capacity=1)
    squad.start(0, Traits(delay=3), np.random.default_rng(0))
    u = [squad.act(np.array([[0.5, 2.0, 0.0, 0.0]]))[0] for _ in range(5)]
    np.testing.assert_array_equal(u[:3], np.zeros((3, 2)))
    np.testing.assert_allclose(u[3], [1.0, 0.5])
