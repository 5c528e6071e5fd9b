"""The cart-pole on pymunk with Gymnasium's constants and conventions, and its two tasks.

>>> from scenarios.cartpole import CartPole, make_task
>>> env = CartPole()                                      # or gymnasium.make(ENV_ID)
>>> obs, info = env.reset(seed=0)                         # [x, x_dot, theta, theta_dot]
>>> task = make_task()                                    # balance and move; "swing-up"
>>> obs, reward, terminated, truncated, info = env.step(task.pilot(obs))
"""

import gymnasium

from scenarios.cartpole.env import CartPole, EpisodeEnded
from scenarios.cartpole.pilot import BalancePilot, SwingUpPilot
from scenarios.cartpole.success import SuccessTest
from scenarios.cartpole.task import make_task

__all__ = ["ENV_ID", "SWING_UP_ENV_ID", "BalancePilot", "CartPole", "EpisodeEnded",
           "SuccessTest", "SwingUpPilot", "make_task"]

ENV_ID = "mpc_koopman/CartPole-v0"
SWING_UP_ENV_ID = "mpc_koopman/CartPoleSwingUp-v0"

# The environment ends its own episodes (max_steps), so no TimeLimit wrapper.
for _id, _task in ((ENV_ID, "balance"), (SWING_UP_ENV_ID, "swing-up")):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="scenarios.cartpole.env:CartPole",
                           kwargs={"task": _task})
del _id, _task
