"""Fly one trial: a pilot, optionally under shared control, in a task's environment."""

import numpy as np

from .records import TrialRecord

__all__ = ["fly", "make_controller", "shared_control", "record"]


def make_controller(model, task, config):
    """The optimal controller of a study on ``model``: clipped LQR (the paper) or MPC.

    Parameters
    ----------
    model : LinearModel
    task : Task
        Supplies Q, R and the input bounds.
    config : StudyConfig
        ``controller``, ``solver`` and ``horizon``.
    """
    if config.controller == "lqr":
        from ..lqr import LQRController

        return LQRController(model, task.Q, task.R, task.u_min, task.u_max)
    from ..mpc import MPC

    return MPC(model, task.Q, task.R, config.horizon, task.u_min, task.u_max, solver=config.solver)


def shared_control(model, task, config):
    """The SharedController of a shared-control block on ``model`` (the config's controller
    and gate, through the dead zones when ``config.actuator_aware``), and the ``extra``
    fields of a trial record that describe it."""
    from ..gating import get as get_gate
    from ..shared import SharedController

    dead = {"dead_low": task.dead_low, "dead_high": task.dead_high} if config.actuator_aware else {}
    gate = get_gate(config.gate, **dead)
    shared = SharedController(make_controller(model, task, config), gate, task.x_goal)
    return shared, {
        "gate": gate.spec,
        "controller": config.controller,
        "model": model.data_digest,
        "actuator_aware": config.actuator_aware,
    }


def fly(env, pilot, shared, *, seed, practice, max_steps):
    """Run one trial to its end and return the arrays of a :class:`TrialRecord`.

    Parameters
    ----------
    env : gymnasium.Env
        Observation = physical state; ``info["outcome"]`` set when the episode ends.
    pilot : Pilot
        The synthetic participant (``start_trial(rng, practice)``, ``act(x)``).
    shared : SharedController or None
        None flies the user's input unchanged (User Control, training, observation).
    seed : int
        Seeds the environment's reset and, through a derived stream, the pilot.
    practice : int
        Trials the pilot has flown before (its learning curve).
    max_steps : int
        A bound on the steps flown; the environment's own limit normally ends the episode.

    Returns
    -------
    dict
        ``X`` (T+1, nx), ``U_user``, ``U_opt`` (NaN without shared control), ``U_applied``
        (T, nu), ``outcome``.
    """
    obs, _ = env.reset(seed=seed)
    pilot.start_trial(np.random.default_rng([seed, 1]), practice)
    # Python lists while flying (an append is cheaper than a numpy row assignment), stacked
    # once at the end.
    X, U_user, U_opt, U_applied = [obs], [], [], []
    nan = np.full(env.action_space.shape[0], np.nan)
    outcome = "timeout"
    for _ in range(max_steps):
        u_user = pilot.act(obs)
        if shared is None:
            u, u_opt = u_user, nan
        else:
            u, info = shared.step(obs, u_user)
            u_opt = nan if info["u_opt"] is None else info["u_opt"]
        U_user.append(u_user)
        U_opt.append(u_opt)
        U_applied.append(u)
        obs, _, terminated, truncated, info = env.step(u)
        X.append(obs)
        if terminated or truncated:
            outcome = info.get("outcome") or ("timeout" if truncated else "crash")
            break
    return {
        "X": np.array(X, dtype=float),
        "U_user": np.array(U_user, dtype=float),
        "U_opt": np.array(U_opt, dtype=float),
        "U_applied": np.array(U_applied, dtype=float),
        "outcome": outcome,
    }


def record(arrays, *, participant, paradigm, phase, trial, seed, dt, extra):
    """Wrap :func:`fly`'s arrays in a :class:`TrialRecord`."""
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
