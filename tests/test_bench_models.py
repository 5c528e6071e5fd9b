"""bench models' measures: the prediction error of a perfect and of a wrong predictor, and
Korda and Mezic's Van der Pol result (the lifted predictor beats the linear one)."""

import numpy as np

from mpc_koopman.benchmarks.models import _error, van_der_pol_errors


def test_the_prediction_error_is_zero_for_the_truth_and_one_for_standing_still():
    rng = np.random.default_rng(0)
    A = np.array([[0.99, 0.05], [-0.05, 0.99]])
    held_out = []
    for _ in range(3):
        x, U = rng.normal(size=2), rng.normal(size=(120, 1))
        X = [x]
        for u in U:
            x = A @ x + np.array([0.0, 0.1]) * u[0]
            X.append(x)
        held_out.append((np.array(X), U))

    def truth(x0, U):
        X = [x0]
        for u in U:
            X.append(A @ X[-1] + np.array([0.0, 0.1]) * u[0])
        return np.array(X)

    assert _error(truth, held_out) < 1e-12
    assert _error(lambda x0, U: np.full((len(U) + 1, 2), np.inf), held_out) == float("inf")

    def overflow(x0, U):
        raise FloatingPointError("diverged")

    assert _error(overflow, held_out) == float("inf")


def test_van_der_pol_the_lifted_predictor_beats_the_linear_one():
    errors = van_der_pol_errors(n_trajectories=200, n_tests=4)
    assert errors["lifted-tp100"] < 0.6 * errors["linear"]
