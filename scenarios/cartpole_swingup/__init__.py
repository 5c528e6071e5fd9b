"""The cart-pole's swing-up task as a scenario of its own, so that ``--scenario
cartpole_swingup`` picks it; the environment, physics and pilots are
:mod:`scenarios.cartpole`'s.

>>> make_task().name
'cartpole_swingup'
"""

from scenarios import cartpole

__all__ = ["make_task"]


def make_task(goal=None):
    """The swing-up task: :func:`scenarios.cartpole.make_task` with ``kind="swing-up"``."""
    return cartpole.make_task("swing-up", goal)
