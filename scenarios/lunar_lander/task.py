"""The paper's task on the lander, as the toolkit's :class:`mpc_koopman.core.task.Task`."""

from __future__ import annotations

import functools

import numpy as np

from mpc_koopman.core.task import Task
from scenarios.lunar_lander.constants import DT, GOAL, MAIN_DEAD_HIGH, SIDE_DEAD, H, W
from scenarios.lunar_lander.env import LunarLander
from scenarios.lunar_lander.pilot import Pilot
from scenarios.lunar_lander.success import SuccessTest
from scenarios.lunar_lander.vector import LunarLanderVector

__all__ = ["make_task"]


#: The safe set's limits: the screen's sides (m, with a margin), the tilt (rad), the spin
#: (rad/s), and the descent speed, 1 m/s at the pad's height growing 0.8 m/s per metre above.
SAFE_X, SAFE_TILT, SAFE_SPIN = (0.5, W - 0.5), 0.6, 1.5
SAFE_DESCENT, SAFE_DESCENT_SLOPE = 1.0, 0.8


def safe_set() -> tuple[np.ndarray, np.ndarray]:
    """The lander's safe set ``H x <= h`` for the minimal-intervention gates: inside the
    screen (x in [0.5, 19.5] m, y <= H), |theta| <= 0.6 rad, |omega| <= 1.5 rad/s, and
    descending no faster than 1 m/s + 0.8 m/s per metre above the pad (y = H / 4):
    -vy <= 1 + 0.8 (y - H / 4). Returns (H (8, 6), h (8,))."""
    rows, h = [], []

    def row(coefs, bound):
        r = np.zeros(6)
        for i, a in coefs.items():
            r[i] = a
        rows.append(r)
        h.append(bound)

    row({0: 1.0}, SAFE_X[1])
    row({0: -1.0}, -SAFE_X[0])
    row({1: 1.0}, H)
    row({2: 1.0}, SAFE_TILT)
    row({2: -1.0}, SAFE_TILT)
    row({5: 1.0}, SAFE_SPIN)
    row({5: -1.0}, SAFE_SPIN)
    # -vy - slope * y <= descent - slope * pad
    row({4: -1.0, 1: -SAFE_DESCENT_SLOPE}, SAFE_DESCENT - SAFE_DESCENT_SLOPE * H / 4)
    return np.array(rows), np.array(h)


def make_task(goal: tuple[float, float] = GOAL) -> Task:
    """The paper's task: reach the goal circle and hold, from the top of the screen.

    Parameters
    ----------
    goal : tuple of float, (2,)
        Goal position, m.

    Returns
    -------
    mpc_koopman.core.task.Task
        ``x_goal = [gx, gy, 0, 0, 0, 0]``, ``Q = I6`` and ``R = I2`` (the paper), inputs in
        [-1, 1] with the engines' dead zones (main: ``u <= 0`` off; side: ``|u| <= 0.5`` off),
        ``dt = 0.02`` s, the (x, y) plane box ``[[0, 20], [0, 13.333]]``, the paper's success
        test and a PD :class:`~scenarios.lunar_lander.Pilot` to the goal. ``make_env(**kw)``
        makes a :class:`~scenarios.lunar_lander.LunarLander` with that goal,
        ``make_vector_env(num_envs, **kw)`` a
        :class:`~scenarios.lunar_lander.LunarLanderVector` of them.
    """
    goal = (float(goal[0]), float(goal[1]))
    return Task(
        name="lunar_lander",
        # a partial, not a closure: the task is pickled to worker processes and Dask workers
        make_env=functools.partial(LunarLander, goal=goal),
        x_goal=np.array([goal[0], goal[1], 0.0, 0.0, 0.0, 0.0]),
        Q=np.eye(6),
        R=np.eye(2),
        u_min=np.array([-1.0, -1.0]),
        u_max=np.array([1.0, 1.0]),
        dead_low=np.array([-np.inf, -SIDE_DEAD]),
        dead_high=np.array([MAIN_DEAD_HIGH, SIDE_DEAD]),
        dt=DT,
        plane=(0, 1),
        box=np.array([[0.0, W], [0.0, H]]),
        success=SuccessTest(goal),
        pilot=Pilot(goal),
        state_names=("x", "y", "theta", "vx", "vy", "omega"),
        input_names=("u_main", "u_rot"),
        safe_set=safe_set(),
        make_vector_env=functools.partial(LunarLanderVector, goal=goal),
    )
