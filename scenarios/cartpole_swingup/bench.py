"""``mpc-koopman bench sim --scenario cartpole_swingup``: the cart-pole's benchmark
(:mod:`scenarios.cartpole.bench`) on the swing-up task's environment."""

from scenarios.cartpole.bench import run

__all__ = ["run"]
