"""mpc-koopman: learned-model shared control.

Learn a Koopman (EDMD) model of a human-machine system from demonstrations, read an affine
linear model from it, compute the optimal input with LQR or a constrained MPC, and gate the
user's input against it.

The layers, each importing only those below it (``tests/test_layering.py`` keeps the rule)::

    cli                         parsing and printing; turns names into objects
    app, benchmarks             the pygame front end; the bench programs
    session                     a participant's session, for any front end
    study                       protocol, runner, sweeps, measures, statistics, report
    rollout                     the flying engine, trial records, demonstrations
    pilots                      synthetic pilots: traits, populations, the squad
    shared                      gates, the safety filter, SharedController
    control                     LQR, the MPC engine and its formulations
    models                      bases, EDMD, LinearModel, the lifted model
    core                        errors, validation, registries, io, Task
    solvers (top level)         QP back ends; import nothing of ours

``scenarios`` (the systems) use only ``core`` and the public names below, and only the CLI
imports them.
"""

from typing import Any

from mpc_koopman import _compat
from mpc_koopman.control.factory import make_controller
from mpc_koopman.control.lqr import LQRController, lqr
from mpc_koopman.control.protocol import Controller
from mpc_koopman.core.errors import (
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
from mpc_koopman.core.task import Task
from mpc_koopman.models import basis
from mpc_koopman.models.edmd import EDMD, KoopmanModel
from mpc_koopman.models.fit import fit_model
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.shared import gates as gating
from mpc_koopman.shared.controller import SharedController
from solvers.base import Status

_compat.install()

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
    "Controller",
    "make_controller",
    "fit_model",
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


def __getattr__(name: str) -> Any:
    # MPC pulls in cvxpy's formulation on first use only
    if name == "MPC":
        from mpc_koopman.control.mpc import MPC

        return MPC
    raise AttributeError(f"module 'mpc_koopman' has no attribute {name!r}")
