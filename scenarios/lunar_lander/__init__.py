"""The lunar lander of the seed paper, rebuilt on pymunk, and its task.

>>> from scenarios.lunar_lander import LunarLander, make_task
>>> env = LunarLander()                                   # or gymnasium.make(ENV_ID)
>>> obs, info = env.reset(seed=0)
>>> task = make_task()
>>> obs, reward, terminated, truncated, info = env.step(task.pilot(obs))

Many landers stepped in one call, each flying as it does alone (a Gymnasium vector env):

>>> import numpy as np
>>> from scenarios.lunar_lander import LunarLanderVector
>>> envs = LunarLanderVector(4)                           # or gymnasium.make_vec(ENV_ID, 4)
>>> obs, infos = envs.reset(seed=[0, 1, 2, 3])           # obs (4, 6)
>>> obs, rewards, terminated, truncated, infos = envs.step(np.zeros((4, 2)))
"""

import gymnasium

from scenarios.lunar_lander.env import EpisodeEnded, LunarLander
from scenarios.lunar_lander.pilot import Pilot, pilot
from scenarios.lunar_lander.success import SuccessTest
from scenarios.lunar_lander.task import make_task
from scenarios.lunar_lander.vector import LunarLanderVector

__all__ = ["ENV_ID", "EpisodeEnded", "LunarLander", "LunarLanderVector", "Pilot", "SuccessTest",
           "make_task", "pilot"]

ENV_ID = "mpc_koopman/LunarLander-v0"

if ENV_ID not in gymnasium.registry:
    # The environment ends its own episodes (max_steps), so no TimeLimit wrapper.
    gymnasium.register(id=ENV_ID, entry_point="scenarios.lunar_lander.env:LunarLander",
                       vector_entry_point="scenarios.lunar_lander.vector:LunarLanderVector")
