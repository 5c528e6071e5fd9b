"""The pilot cloned from demonstrations reproduces a known policy from its data; its history
never crosses an episode; it flies as the regression says; bad data are refused."""

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.pilots import Pilot, Traits
from mpc_koopman.pilots.cloned import ClonedPilot, histories

RNG = np.random.default_rng(11)
NX, NU, HISTORY = 4, 2, 2
K = RNG.normal(size=(HISTORY + 1, NX, NU))  # u(t) = c + sum_j x(t - j) K[j]
C = np.array([0.3, -0.7])


def known_policy(X, ids):
    H = histories(X, ids, HISTORY)
    return C + sum(H[:, j] @ K[j] for j in range(HISTORY + 1))


def episodes(n=5, length=80):
    """States of ``n`` closed-loop episodes of the known policy on a random stable plant."""
    A = np.eye(NX) + 0.05 * RNG.normal(size=(NX, NX))
    B = 0.1 * RNG.normal(size=(NX, NU))
    X, ids = [], []
    for e in range(n):
        x = RNG.normal(size=NX)
        past = [x] * (HISTORY + 1)
        for _ in range(length):
            X.append(x)
            ids.append(e)
            u = C + sum(past[j] @ K[j] for j in range(HISTORY + 1))
            x = np.tanh(A @ x + B @ u) + 0.1 * RNG.normal(size=NX)  # bounded, excited
            past = [x] + past[:-1]
    X, ids = np.array(X), np.array(ids)
    return X, known_policy(X, ids), ids


def test_the_known_linear_policy_is_reproduced_from_its_data():
    X, U, ids = episodes()
    clone = ClonedPilot.fit(X, U, ids, history=HISTORY, basis="linear", ridge=0.0)
    np.testing.assert_allclose(clone.weights[0], C, atol=1e-6)  # linear basis: [1, x]
    np.testing.assert_allclose(clone.weights[1:1 + NX], K[0], atol=1e-6)
    np.testing.assert_allclose(clone.weights[1 + NX:].reshape(HISTORY, NX, NU), K[1:],
                               atol=1e-6)
    np.testing.assert_allclose(clone.predict(X, ids), U, atol=1e-6)


def test_flown_on_the_recorded_states_the_clone_gives_the_recorded_inputs():
    X, U, ids = episodes(n=3)
    clone = ClonedPilot.fit(X, U, ids, history=HISTORY, basis="linear", ridge=0.0)
    pilot = Pilot(clone, Traits(saturation=100.0))  # no stick limit on the known inputs
    for e in range(3):
        pilot.start_trial(np.random.default_rng(e))
        rows = ids == e
        flown = np.array([pilot.act(x) for x in X[rows]])
        np.testing.assert_allclose(flown, U[rows], atol=1e-6)


def test_the_history_starts_again_at_every_episode():
    X = np.arange(12.0).reshape(6, 2)
    H = histories(X, np.array([0, 0, 0, 1, 1, 1]), 2)
    np.testing.assert_array_equal(H[3], [X[3], X[3], X[3]])  # nothing of episode 0
    np.testing.assert_array_equal(H[5], [X[5], X[4], X[3]])
    np.testing.assert_array_equal(H[1], [X[1], X[0], X[0]])


def test_a_richer_basis_and_ridge_fit_and_clip_to_the_box():
    X, U, ids = episodes(n=2)
    clone = ClonedPilot.fit(X, U, ids, history=1, basis="poly:degree=2", ridge=1e-3,
                            u_min=[-0.5, -0.5], u_max=[0.5, 0.5])
    out = clone(X)
    assert out.shape == (len(X), NU) and np.all(np.abs(out) <= 0.5)
    assert clone(X[0]).shape == (NU,)


@pytest.mark.parametrize("args, error, words", [
    ((np.zeros((5, 2)), np.zeros((4, 1)), np.zeros(5)), DimensionError, "share"),
    ((np.zeros((0, 2)), np.zeros((0, 1)), np.zeros(0)), DimensionError, "at least one row"),
    ((np.full((3, 2), np.nan), np.zeros((3, 1)), np.zeros(3)), ArgumentError, "finite"),
])
def test_bad_data_are_refused(args, error, words):
    with pytest.raises(error, match=words):
        ClonedPilot.fit(*args)


def test_bad_weights_and_options_are_refused():
    with pytest.raises(DimensionError, match="weights"):
        ClonedPilot(np.zeros((3, 1)), nx=4)
    with pytest.raises(ArgumentError, match="history"):
        ClonedPilot.fit(np.zeros((3, 2)), np.zeros((3, 1)), np.zeros(3), history=-1)
    with pytest.raises(ArgumentError, match="ridge"):
        ClonedPilot.fit(np.zeros((3, 2)), np.zeros((3, 1)), np.zeros(3), ridge=-1.0)
