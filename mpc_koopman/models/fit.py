"""Which model a ``form`` means: :func:`fit_model`, the one place that decides it.

============  =====================================================================  ============
form          model                                                                  type
============  =====================================================================  ============
``joint``     EDMD on the joint state [x, u] (the paper), linearised at the goal     LinearModel
              with the data's mean input
``lifted``    the Korda-Mezic predictor (:func:`~mpc_koopman.models.lifted.fit_lifted`, LiftedModel
              ``stable="auto"``)
``ltv``       EDMD's nonlinear model itself, re-linearised by its MPC at every step  KoopmanModel
============  =====================================================================  ============
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, overload

import numpy as np

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.task import Task
from mpc_koopman.models.edmd import EDMD, KoopmanModel
from mpc_koopman.models.lifted import LiftedModel, fit_lifted
from mpc_koopman.models.linear import LinearModel

__all__ = ["MODEL_FORMS", "fit_model", "linearized"]

#: The names ``fit_model(..., form=)`` takes.
MODEL_FORMS = ("joint", "lifted", "ltv")


def linearized(koopman: KoopmanModel, x_goal: np.ndarray) -> LinearModel:
    """The LinearModel of ``koopman`` at the state ``x_goal`` (nx,) with the data's mean
    input (the joint form's model; the study files every model so)."""
    return koopman.linearize(np.asarray(x_goal, dtype=float), koopman.z_mean[koopman.nx:])


Episodes = Sequence[tuple[np.ndarray, np.ndarray]]


@overload
def fit_model(data: Episodes, form: Literal["joint"] = ..., *, basis: Any = ...,
              ridge: float = ..., dt: float | None = ..., task: Task | None = ...,
              x_goal: np.ndarray | None = ...) -> LinearModel: ...


@overload
def fit_model(data: Episodes, form: Literal["lifted"], *, basis: Any = ..., ridge: float = ...,
              dt: float | None = ..., task: Task | None = ...,
              x_goal: np.ndarray | None = ...) -> LiftedModel: ...


@overload
def fit_model(data: Episodes, form: Literal["ltv"], *, basis: Any = ..., ridge: float = ...,
              dt: float | None = ..., task: Task | None = ...,
              x_goal: np.ndarray | None = ...) -> KoopmanModel: ...


@overload
def fit_model(data: Episodes, form: str, *, basis: Any = ..., ridge: float = ...,
              dt: float | None = ..., task: Task | None = ...,
              x_goal: np.ndarray | None = ...) -> LinearModel | LiftedModel | KoopmanModel: ...


def fit_model(data: Episodes, form: str = "joint", *,
              basis: Any = "linear", ridge: float = 0.0, dt: float | None = None,
              task: Task | None = None, x_goal: np.ndarray | None = None
              ) -> LinearModel | LiftedModel | KoopmanModel:
    """The model of ``form`` learned from ``data``.

    Parameters
    ----------
    data : list of (X, U)
        Episodes, ``X`` (T+1, nx) and ``U`` (T, nu): x(t), u(t) -> x(t+1).
    form : {"joint", "lifted", "ltv"}
        The model (module docstring).
    basis : str or Basis
        The basis spec (on [x, u] for ``joint`` and ``ltv``, on x for ``lifted``).
    ridge : float
        Ridge weight, >= 0.
    dt : float, optional
        Seconds per step (default the task's, else 1).
    task : Task, optional
        Its goal is the joint form's linearisation point, its ``dt`` the default.
    x_goal : array_like, (nx,), optional
        The linearisation point of the joint form without a task.

    Returns
    -------
    LinearModel, LiftedModel or KoopmanModel

    Raises
    ------
    ArgumentError
        An unknown ``form``, the joint form with neither ``task`` nor ``x_goal``, and what
        the fit refuses (bad episodes, basis or ridge).
    """
    if form not in MODEL_FORMS:
        raise ArgumentError(f"form must be one of {', '.join(map(repr, MODEL_FORMS))}, got "
                            f"{form!r:.40}")
    if x_goal is None and task is not None:
        x_goal = task.x_goal
    if form == "joint" and x_goal is None:
        raise ArgumentError("the joint form is linearised at the goal: give task or x_goal")
    if dt is None:
        dt = 1.0 if task is None else task.dt
    if form == "lifted":  # (a fit unstable beyond AUTO_LIMIT projected, with a warning)
        return fit_lifted(data, basis, ridge=ridge, dt=dt, stable="auto")
    model = EDMD(basis, ridge=ridge, dt=dt).fit(data)
    if form == "ltv":
        return model
    assert x_goal is not None  # (refused above)
    return linearized(model, x_goal)
