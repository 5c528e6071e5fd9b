"""Controllers: the optimal input u* from a model.

- :mod:`.protocol`: the :class:`Controller` protocol every controller follows (``control``,
  ``reset``, ``spawn``, ``status``, ``model``) and its optional parts (``control_batch``,
  ``affine_law``);
- :mod:`.factory`: :func:`make_controller`, which controller a model gets;
- :mod:`.lqr`: the Riccati solution and :class:`LQRController` (the unconstrained case);
- :mod:`.mpc`: the constrained MPC, one engine whose formulations (condensed, sparse, cvxpy;
  the lifted and time-varying ones) share the back end, fallback, bounds and time budget.
"""

from mpc_koopman.control.factory import CONTROLLERS, make_controller
from mpc_koopman.control.lqr import LQRController, lqr
from mpc_koopman.control.mpc import MPC
from mpc_koopman.control.protocol import AffineController, BatchController, Controller

__all__ = ["lqr", "LQRController", "MPC", "Controller", "BatchController", "AffineController",
           "make_controller", "CONTROLLERS"]
