"""The controllers, gate and shared control of a study's trials, and their records."""

from mpc_koopman.rollout import TrialRecord

__all__ = ["make_controller", "make_gate", "shared_control", "record"]


def make_controller(model, task, config):
    """The optimal controller of a study on ``model``: clipped LQR (the paper) or MPC.

    Parameters
    ----------
    model : LinearModel, LiftedModel or KoopmanModel
        A LiftedModel gets the lifted MPC, a KoopmanModel the re-linearised MPC.
    task : Task
        Supplies Q, R and the input bounds.
    config : StudyConfig
        ``controller``, ``solver`` and ``horizon``.
    """
    from mpc_koopman.control.mpc.lifted import LiftedMPC
    from mpc_koopman.models.edmd import KoopmanModel
    from mpc_koopman.models.lifted import LiftedModel

    if isinstance(model, LiftedModel):
        return LiftedMPC(model, task.Q, task.R, config.horizon, task.u_min, task.u_max,
                         solver=config.solver)
    if isinstance(model, KoopmanModel):
        from mpc_koopman.control.mpc.ltv import RelinearizedMPC

        return RelinearizedMPC(model, task.Q, task.R, config.horizon, task.u_min, task.u_max,
                               solver=config.solver)
    if config.controller == "lqr":
        from mpc_koopman.control.lqr import LQRController

        return LQRController(model, task.Q, task.R, task.u_min, task.u_max)
    from mpc_koopman.control.mpc import MPC

    return MPC(model, task.Q, task.R, config.horizon, task.u_min, task.u_max, solver=config.solver)


def make_gate(task, config):
    """The gate of a study's shared control: ``config.gate``, through the task's dead zones
    when ``config.actuator_aware``."""
    from mpc_koopman.shared.gates import get as get_gate

    dead = {"dead_low": task.dead_low, "dead_high": task.dead_high} if config.actuator_aware else {}
    return get_gate(config.gate, **dead)


def shared_control(model, task, config):
    """The SharedController of a shared-control block on ``model`` (the config's controller
    and gate, through the dead zones when ``config.actuator_aware``), and the ``extra``
    fields of a trial record that describe it."""
    from mpc_koopman.shared.controller import SharedController

    gate = make_gate(task, config)
    shared = SharedController(make_controller(model, task, config), gate, task.x_goal,
                              safe_set=task.safe_set)
    return shared, {
        "gate": gate.spec,
        "controller": config.controller,
        "model": model.data_digest,
        "actuator_aware": config.actuator_aware,
    }


def record(arrays, *, participant, paradigm, phase, trial, seed, dt, extra):
    """Wrap a flight's arrays in a :class:`TrialRecord`.

    Parameters
    ----------
    arrays : dict
        ``X`` (T+1, nx), ``U_user``, ``U_opt``, ``U_applied`` (T, nu) and ``outcome``, as
        :func:`fly` and the participant program's :func:`mpc_koopman.app.loop.fly` return
        them; the latter's ``device_nonfinite_steps`` (int, optional), when > 0, goes into
        the record's ``extra`` under that name (absent otherwise, so a trial without it
        reads as before).
    participant, paradigm, phase, trial, seed, dt
        The record's fields (see :class:`TrialRecord`).
    extra : dict
        Not changed; the record holds a copy when a field is added.
    """
    arrays = dict(arrays)
    nonfinite = int(arrays.pop("device_nonfinite_steps", 0))
    if nonfinite:
        extra = dict(extra, device_nonfinite_steps=nonfinite)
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
