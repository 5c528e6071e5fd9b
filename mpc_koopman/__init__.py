"""mpc-koopman: learned-model shared control.

Learn a Koopman (EDMD) model of a human-machine system from demonstrations, read an affine
linear model from it, compute the optimal input with LQR or a constrained MPC, and gate the
user's input against it.

Layers: ``scenarios`` (physical systems) -> ``mpc_koopman`` (learning, control, study)
-> ``solvers`` (QP back ends).
"""

from solvers.base import Status

from . import basis, gating
from .edmd import EDMD, KoopmanModel
from .errors import (
    ArgumentError,
    DimensionError,
    ModelFileError,
    MPCKoopmanError,
    NotFittedError,
    NotStabilizableError,
    NumericalError,
    RankDeficiencyWarning,
    RiccatiError,
    UnknownNameError,
)
from .linear_model import LinearModel
from .lqr import LQRController, lqr
from .shared import SharedController
from .task import Task

__version__ = "0.1.0"

__all__ = [
    "basis",
    "gating",
    "EDMD",
    "KoopmanModel",
    "LinearModel",
    "lqr",
    "LQRController",
    "MPC",
    "SharedController",
    "Task",
    "Status",
    "MPCKoopmanError",
    "DimensionError",
    "ArgumentError",
    "NotFittedError",
    "RankDeficiencyWarning",
    "NotStabilizableError",
    "NumericalError",
    "RiccatiError",
    "ModelFileError",
    "UnknownNameError",
]


def __getattr__(name):
    # MPC pulls in cvxpy (about a second to import); load it on first use only.
    if name == "MPC":
        from .mpc import MPC

        return MPC
    raise AttributeError(f"module 'mpc_koopman' has no attribute {name!r}")
