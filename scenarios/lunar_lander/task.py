"""The paper's task on the lander, as the toolkit's :class:`mpc_koopman.task.Task`."""

import functools

import numpy as np

from mpc_koopman.task import Task

from .constants import DT, GOAL, MAIN_DEAD_HIGH, SIDE_DEAD, H, W
from .env import LunarLander
from .pilot import Pilot
from .success import SuccessTest

__all__ = ["make_task"]


def make_task(goal=GOAL):
    """The paper's task: reach the goal circle and hold, from the top of the screen.

    Parameters
    ----------
    goal : tuple of float, (2,)
        Goal position, m.

    Returns
    -------
    mpc_koopman.task.Task
        ``x_goal = [gx, gy, 0, 0, 0, 0]``, ``Q = I6`` and ``R = I2`` (the paper), inputs in
        [-1, 1] with the engines' dead zones (main: ``u <= 0`` off; side: ``|u| <= 0.5`` off),
        ``dt = 0.02`` s, the (x, y) plane box ``[[0, 20], [0, 13.333]]``, the paper's success
        test and a PD :class:`~scenarios.lunar_lander.Pilot` to the goal. ``make_env(**kw)``
        makes a :class:`~scenarios.lunar_lander.LunarLander` with that goal.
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
    )
