"""A batch of some systems keeps each system's memory (``control_batch(X, x_ref, rows=)``,
``batch_rows``): the switched controller's mode batches and the shared step's finite rows
go to the copies of the systems they are, not to the copies of their positions."""

import numpy as np
import pytest

from mpc_koopman import fit_model
from mpc_koopman.control.mpc import MPC
from mpc_koopman.control.switched import SwitchedController
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.shared.controller import SharedController
from tests.control.test_mpc import U_MAX, U_MIN, Q, R, lander_like, nx
from tests.models.test_switched import TASK, episodes, step


def test_a_mode_batch_keeps_each_systems_memory():
    """Two systems in flight, then system 0 touches down: system 1, alone in the flight
    mode, is still answered by its own copy (its rate limit's previous input)."""
    model = fit_model(episodes(), "switched", task=TASK)
    kw = dict(per_mode="mpc", horizon=10, solver="daqp", du_max=[0.2, 0.2])
    fleet = SwitchedController(model, TASK.Q, TASK.R, TASK.u_min, TASK.u_max, **kw)
    alone = [SwitchedController(model, TASK.Q, TASK.R, TASK.u_min, TASK.u_max, **kw)
             for _ in range(2)]
    X = np.array([[1.0, 0.5, 0.0], [1.5, 0.0, 0.0]])
    for k in range(5):
        if k == 3:
            X[0] = [0.1, 0.0, 1.0]
        U = fleet.control_batch(X, TASK.x_goal)
        own = np.array([c.control(x, TASK.x_goal) for c, x in zip(alone, X)])
        np.testing.assert_array_equal(U, own)
        X = np.array([step(x, u) for x, u in zip(X, own)])
    assert list(model.rule.modes(X)) == [1, 0]


def test_the_finite_rows_of_a_shared_step_keep_their_systems_memory():
    """System 0's state turns NaN: systems 1 and 2 are still answered by their own copies."""
    def make():
        mpc = MPC(lander_like(), Q, R, 15, U_MIN, U_MAX, solver="daqp", du_max=0.2)
        return SharedController(mpc, lambda u_user, u_opt: u_opt, np.zeros(nx))

    fleet, alone = make(), [make() for _ in range(3)]
    X = np.random.default_rng(0).standard_normal((3, nx)) * np.array([[1.0], [1.0], [-1.0]])
    for k in range(4):
        if k == 2:
            X[0] = np.nan
        U, _ = fleet.step_batch(X, np.zeros((3, 2)))
        own = np.array([s.step(x, np.zeros(2))[0] for s, x in zip(alone, X)])
        np.testing.assert_array_equal(U[1:], own[1:])
        X = np.array([lander_like().step(x, u) if np.isfinite(x).all() else x
                      for x, u in zip(X, own)])


@pytest.mark.parametrize("rows", [[0], [0, 0], [-1, 2], [0.0, 1.0], [[0, 1]]])
def test_bad_rows_are_refused(rows):
    mpc = MPC(lander_like(), Q, R, 5, U_MIN, U_MAX, solver="daqp")
    with pytest.raises(ArgumentError, match="rows must be 2 distinct indices"):
        mpc.control_batch(np.zeros((2, nx)), np.zeros(nx), rows=rows)


def test_rows_spawn_the_copies_they_name():
    mpc = MPC(lander_like(), Q, R, 5, U_MIN, U_MAX, solver="daqp")
    mpc.control_batch(np.zeros((1, nx)), np.zeros(nx), rows=[3])
    assert len(mpc.copies) == 4 and mpc.copies[3].n_calls == 1 and mpc.copies[0].n_calls == 0
