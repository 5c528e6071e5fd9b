"""The controllers, gate and shared control of a study's trials, and their records."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from mpc_koopman.control.factory import make_controller as build_controller
from mpc_koopman.control.protocol import Controller
from mpc_koopman.core.task import Task
from mpc_koopman.rollout import TrialRecord
from mpc_koopman.shared.controller import SharedController
from mpc_koopman.shared.gates import get as get_gate

__all__ = ["make_controller", "make_gate", "shared_control", "record"]

# (``config`` is a StudyConfig, typed Any: study.protocol imports this module, so importing
# it here, even for annotations only, would close a circle)


def make_controller(model: Any, task: Task, config: Any) -> Controller:
    """The optimal controller of a study on ``model``:
    :func:`~mpc_koopman.control.make_controller` of ``config.controller`` (clipped LQR, the
    paper, or MPC; a LiftedModel gets the lifted MPC, a KoopmanModel the re-linearised one)
    with the config's ``horizon`` and ``solver``; ``config`` a StudyConfig."""
    return build_controller(model, task, config.controller, horizon=config.horizon,
                            solver=config.solver)


def make_gate(task: Task, config: Any) -> Any:
    """The gate of a study's shared control: ``config.gate``, through the task's dead zones
    when ``config.actuator_aware``; ``config`` a StudyConfig. A gate of the registry
    (:func:`mpc_koopman.shared.gates.get`: a :class:`~mpc_koopman.shared.gates.Gate` for the
    gates of the toolkit, whatever a registered factory builds for another)."""
    dead = {"dead_low": task.dead_low, "dead_high": task.dead_high} if config.actuator_aware else {}
    return get_gate(config.gate, **dead)


def shared_control(model: Any, task: Task, config: Any
                   ) -> tuple[SharedController, dict[str, Any]]:
    """The SharedController of a shared-control block on ``model`` (the config's controller
    and gate, through the dead zones when ``config.actuator_aware``), and the ``extra``
    fields of a trial record that describe it."""
    gate = make_gate(task, config)
    shared = SharedController(make_controller(model, task, config), gate, task.x_goal,
                              safe_set=task.safe_set)
    return shared, {
        "gate": gate.spec,
        "controller": config.controller,
        "model": model.data_digest,
        "actuator_aware": config.actuator_aware,
    }


def record(arrays: Mapping[str, Any], *, participant: str, paradigm: str, phase: str,
           trial: int, seed: int, dt: float, extra: dict[str, Any]) -> TrialRecord:
    """Wrap a flight's arrays in a :class:`TrialRecord`.

    Parameters
    ----------
    arrays : dict
        ``X`` (T+1, nx), ``U_user``, ``U_opt``, ``U_applied`` (T, nu) and ``outcome``, as
        :func:`fly` and the participant program's :func:`mpc_koopman.app.loop.fly` return
        them; the latter's ``device_nonfinite_steps`` (int, optional), when > 0, goes into
        the record's ``extra`` under that name (absent otherwise, so a trial without it
        reads as before), and so does a network front end's per-step ``latency`` (a dict,
        :meth:`~mpc_koopman.session.trial.Trial.arrays`).
    participant, paradigm, phase, trial, seed, dt
        The record's fields (see :class:`TrialRecord`).
    extra : dict
        Not changed; the record holds a copy when a field is added.
    """
    arrays = dict(arrays)
    nonfinite = int(arrays.pop("device_nonfinite_steps", 0))
    if nonfinite:
        extra = dict(extra, device_nonfinite_steps=nonfinite)
    if "latency" in arrays:
        extra = dict(extra, latency=arrays.pop("latency"))
    return TrialRecord(
        participant=participant,
        paradigm=paradigm,
        phase=phase,
        trial=trial,
        seed=seed,
        dt=dt,
        extra=extra,
        **arrays,
    )
