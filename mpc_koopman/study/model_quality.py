"""The quality of each learned model, beside the study's results: a weak shared-control
effect can then be traced to the model or to the gate.

* **Autonomous success**: the model's controller alone (the ``autonomy`` gate: the pilot's
  input is ignored) flying the task from the starts of the study's User Control trials.
* **Prediction error**: the relative RMS error of the model's open-loop prediction over
  :data:`HORIZON` steps, driven by the recorded inputs, on held-out trials (the study's User
  Control trials, which no model was trained on): ``sqrt(mean |x_hat - x|^2) /
  sqrt(mean |x - mean(x)|^2)`` over every window's steps, the states scaled by their
  spread over the held-out data (so that no one unit dominates).
"""

import dataclasses

import numpy as np

from ..pilots import Pilot
from ..rollout import fly
from .trial import shared_control

__all__ = ["model_quality", "autonomous_success", "prediction_error", "HORIZON", "STARTS"]

HORIZON = 50  # steps of an open-loop prediction
STARTS = 20  # starts flown by each model's controller alone


def autonomous_success(model, task, config, seeds):
    """The fraction of ``seeds`` (environment starts) from which the model's controller,
    alone, succeeds (the study's controller options; the pilot's input is ignored)."""
    alone = dataclasses.replace(config, gate="autonomy", actuator_aware=False)
    shared, _ = shared_control(model, task, alone)
    pilot = Pilot(task.pilot, id="autonomy")
    env = task.make_env()
    max_steps = int(getattr(env.unwrapped, "max_steps", 1000))
    try:
        wins = 0
        for seed in seeds:
            arrays = fly(env, pilot, shared, seed=int(seed), practice=0, max_steps=max_steps)
            wins += arrays["outcome"] == "success"
            if hasattr(shared.controller, "reset"):
                shared.controller.reset()
    finally:
        env.close()
    return wins / len(seeds)


def prediction_error(model, records, horizon=HORIZON):
    """Relative RMS error of ``model``'s ``horizon``-step open-loop predictions over the
    windows of ``records`` (TrialRecords with at least ``horizon`` steps; others skipped);
    None when there is none."""
    windows = [(r.X[s], r.U_applied[s:s + horizon], r.X[s + 1:s + horizon + 1])
               for r in records for s in range(0, len(r.U_applied) - horizon + 1, horizon)]
    if not windows:
        return None
    truth = np.concatenate([w[2] for w in windows])
    scale = truth.std(axis=0)
    scale[scale == 0] = 1.0
    errors = []
    for x0, U, X in windows:
        x, pred = x0, []
        for u in U:
            x = model.A @ x + model.B @ u + model.c
            pred.append(x)
        errors.append(((np.array(pred) - X) / scale) ** 2)
    deviation = ((truth - truth.mean(axis=0)) / scale) ** 2
    return float(np.sqrt(np.concatenate(errors).sum(axis=1).mean()
                         / deviation.sum(axis=1).mean()))


def model_quality(models, records, task, config):
    """``{name: {"autonomous_success", "prediction_error"}}`` of every model (a dict of name
    to LinearModel), on the study's User Control trials among ``records``."""
    held_out = [r for r in records if r.phase == "paradigm" and r.paradigm == "user"]
    seeds = sorted({int(r.seed) for r in held_out})[:STARTS]
    out = {}
    for name, model in models.items():
        out[name] = {
            "autonomous_success": autonomous_success(model, task, config, seeds)
            if seeds else None,
            "prediction_error": prediction_error(model, held_out),
        }
    return out
