"""The lunar lander of the seed paper, rebuilt on pymunk, and its task.

>>> from scenarios.lunar_lander import LunarLander, make_task
>>> env = LunarLander()                                   # or gymnasium.make(ENV_ID)
>>> obs, info = env.reset(seed=0)
>>> task = make_task()
>>> obs, reward, terminated, truncated, info = env.step(task.pilot(obs))
"""

import gymnasium

from .env import EpisodeEnded, LunarLander
from .pilot import Pilot, pilot
from .success import SuccessTest
from .task import make_task

__all__ = ["ENV_ID", "EpisodeEnded", "LunarLander", "Pilot", "SuccessTest", "make_task", "pilot"]

ENV_ID = "mpc_koopman/LunarLander-v0"

if ENV_ID not in gymnasium.registry:
    # The environment ends its own episodes (max_steps), so no TimeLimit wrapper.
    gymnasium.register(id=ENV_ID, entry_point="scenarios.lunar_lander.env:LunarLander")
