import numpy as np
import pytest

from mpc_koopman import LinearModel, lqr
from mpc_koopman.rollout.demonstrations import pilot_demonstrations, pilot_model
from scenarios.lunar_lander import make_task


@pytest.fixture(scope="module")
def task():
    return make_task()


def test_demonstrations_are_valid_episodes(task):
    eps = pilot_demonstrations(task, n_episodes=3, seed=4)
    assert len(eps) == 3
    for X, U in eps:
        assert X.shape[1] == 6 and U.shape[1] == 2 and len(X) == len(U) + 1
    again = pilot_demonstrations(task, n_episodes=3, seed=4)
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(eps, again))


def test_learned_lander_model_is_physical(task):
    m = pilot_model(task, n_episodes=8)
    assert isinstance(m, LinearModel) and m.dt == task.dt
    x = np.asarray(task.x_goal, dtype=float)
    # engine off (u_main = -1): the vertical speed falls by gravity, 10 m/s^2 * 0.02 s
    assert m.step(x, [-1.0, 0.0])[4] - x[4] == pytest.approx(-0.2, abs=0.05)
    assert m.B[4, 0] > 0.05  # the main engine pushes up
    # positions integrate speeds (the origin sits 0.1 m below the centre of mass, so a turn
    # also moves it: omega couples into x and theta's row by a few 1e-3)
    assert np.allclose(m.A[:3, 3:], 0.02 * np.eye(3), atol=4e-3)
    lqr(m.A, m.B, task.Q, task.R)  # stabilisable: the paper's controller exists
