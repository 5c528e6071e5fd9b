"""bench models' measures: the prediction error of a perfect and of a wrong predictor, and
Korda and Mezic's Van der Pol result (the lifted predictor beats the linear one)."""

import numpy as np

from mpc_koopman.benchmarks import van_der_pol
from mpc_koopman.benchmarks.models import VDP_RBFS, VDP_TRAJECTORIES, _error, van_der_pol_errors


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


def test_van_der_pol_inputs_are_korda_and_mezics_square_wave():
    # u_i = (-1)^round(i / 30), MATLAB's round: +1 for steps 0-14, then flips every 30
    u = van_der_pol.square_wave(300)[:, 0]
    assert u.shape == (300,) and set(u) == {-1.0, 1.0} and (u[:15] == 1).all()
    assert list(np.flatnonzero(np.diff(u)) + 1) == list(range(15, 300, 30))


def test_van_der_pol_the_lifted_predictor_beats_the_linear_one():
    # Korda and Mezic's set-up at its default size (1,000 trajectories, 100 thin-plate RBFs),
    # over 3 draws of the centres (the bench draws 10: 0.186 +- 0.016 from random starts,
    # 0.148 +- 0.036 from x0 = (0.5, 0.5); the linear basis 0.55 and 0.37)
    errors = van_der_pol_errors(n_starts=200, center_seeds=(0, 1, 2))
    lifted, linear = errors["lifted-tp100"], errors["linear"]
    assert errors["setup"]["trajectories"] == VDP_TRAJECTORIES == 1000
    assert errors["setup"]["rbfs"] == VDP_RBFS == 100
    assert lifted["random_mean"] < 0.22 and lifted["km_x0"] < 0.19
    assert lifted["random_mean"] < 0.5 * linear["random_mean"]
    assert lifted["km_x0"] < 0.5 * linear["km_x0"]
    assert all(s["random_mean"] < 0.5 * linear["random_mean"] for s in lifted["per_seed"])
