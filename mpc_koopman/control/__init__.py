"""Controllers: the optimal input u* from a model.

- :mod:`.lqr`: the Riccati solution and :class:`LQRController` (the unconstrained case);
- :mod:`.mpc`: the constrained MPC, one engine whose formulations (condensed, sparse, cvxpy;
  the lifted and time-varying ones) share the back end, fallback, bounds and time budget.
"""

from typing import Any

from mpc_koopman.control.lqr import LQRController, lqr

__all__ = ["lqr", "LQRController", "MPC"]


def __getattr__(name: str) -> Any:
    # MPC pulls in cvxpy's formulation lazily; importing it here costs nothing until asked
    if name == "MPC":
        from mpc_koopman.control.mpc import MPC

        return MPC
    raise AttributeError(f"module 'mpc_koopman.control' has no attribute {name!r}")
