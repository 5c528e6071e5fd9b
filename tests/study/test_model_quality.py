"""Model quality: a model's controller flying alone, and its open-loop prediction error."""

import numpy as np
import pytest

from mpc_koopman.models.linear import LinearModel
from mpc_koopman.rollout import TrialRecord
from mpc_koopman.study.model_quality import prediction_error


def _record(X, U):
    return TrialRecord(participant="P01", phase="paradigm", paradigm="user",
                       trial=0, seed=1, dt=0.1, X=X, U_user=U, U_opt=np.full_like(U, np.nan),
                       U_applied=U, outcome="timeout")


def _trajectory(A, B, c, x0, U):
    X = [x0]
    for u in U:
        X.append(A @ X[-1] + B @ u + c)
    return np.array(X)


def test_the_true_model_predicts_without_error_and_a_wrong_one_does_not():
    rng = np.random.default_rng(0)
    A = np.array([[1.0, 0.1], [0.0, 0.95]])
    B, c = np.array([[0.0], [0.1]]), np.array([0.0, -0.01])
    U = rng.uniform(-1, 1, size=(120, 1))
    rec = _record(_trajectory(A, B, c, np.array([0.5, 0.0]), U), U)
    assert prediction_error(LinearModel(A, B, c), [rec]) == pytest.approx(0.0, abs=1e-12)
    wrong = prediction_error(LinearModel(A, 0.5 * B, c), [rec])
    zero = prediction_error(LinearModel(np.zeros((2, 2)), np.zeros((2, 1)), np.zeros(2)), [rec])
    assert 0.0 < wrong < zero


def test_records_shorter_than_the_horizon_give_no_error():
    U = np.zeros((10, 1))
    rec = _record(np.zeros((11, 2)), U)
    assert prediction_error(LinearModel(np.eye(2), np.zeros((2, 1))), [rec]) is None
