"""Learning while flying (``StudyConfig.online``): the model of each shared-control block is
updated by the recursive least squares of :meth:`EDMD.partial_fit
<mpc_koopman.models.edmd.EDMD.partial_fit>` with every trial the participant flies in it.

**Schedule.** A block starts from the batch model of its paradigm (the participant's own
observed trials, the novices' or the expert's), as without ``online``. After each of its
trials the trial's transitions (states and applied inputs) are added, with the forgetting
factor ``StudyConfig.forgetting`` per transition, the model is linearised at the goal again,
and the next trial flies a controller built afresh on it (a new LQR gain, or a new MPC
whose QP holds the new matrices). Each block learns on its own copy, so one participant's
flying never reaches another's model.

**What is measured.** Before the model learns from trial k it predicts trial k, which it has
not seen: the RMS errors of its one-step and :data:`HORIZON`-step open-loop predictions
(:func:`~mpc_koopman.study.model_quality.prediction_error`), in units of the states' spread
in the block's batch data, so that trials of any length compare. Falling errors over
a block's trials are the model improving on the data it is used on. :func:`online_errors`
recomputes them from the trial files alone (the updates are deterministic), so ``report``
needs nothing but the folder.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from mpc_koopman.core.io import StrPath
from mpc_koopman.core.task import Task
from mpc_koopman.models.edmd import EDMD, KoopmanModel
from mpc_koopman.models.fit import linearized as linearized_at
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.rollout import TrialRecord
from mpc_koopman.study.model_quality import HORIZON, prediction_error
from mpc_koopman.study.protocol import MODEL_GROUPS, StudyConfig

__all__ = ["Fitted", "OnlineModel", "fit_estimator", "online_errors", "online_summary", "HORIZON"]


class Fitted(NamedTuple):
    """An estimator fitted on a model's data: the ``estimator`` (EDMD, to continue),
    its ``koopman`` model, and the states' standard deviations (nx,) in the data, ``scale``
    (the unit of :class:`OnlineModel`'s errors)."""

    estimator: EDMD
    koopman: KoopmanModel
    scale: np.ndarray


def fit_estimator(
    trials: Iterable[TrialRecord | StrPath | tuple[np.ndarray, np.ndarray]],
    task: Task,
    config: StudyConfig,
) -> Fitted:
    """The :class:`Fitted` EDMD estimator of ``trials`` (TrialRecords or their files: states
    and applied inputs; or episodes (X, U)) with the config's basis, ridge and forgetting
    factor."""
    episodes: list[tuple[np.ndarray, np.ndarray]] = []
    for item in trials:
        if isinstance(item, tuple):
            episodes.append(item)
            continue
        rec = item if isinstance(item, TrialRecord) else TrialRecord.load(item)
        episodes.append((rec.X, rec.U_applied))
    estimator = EDMD(config.basis, ridge=config.ridge, dt=task.dt, forgetting=config.forgetting)
    koopman = estimator.fit(episodes)
    scale = np.concatenate([X for X, _ in episodes]).std(axis=0)
    scale[scale == 0] = 1.0
    return Fitted(estimator, koopman, scale)


def linearized(koopman: KoopmanModel, task: Task) -> LinearModel:
    """The LinearModel of a KoopmanModel at the task's goal with the data's mean input (the
    joint form's model, :func:`mpc_koopman.models.fit.linearized`)."""
    return linearized_at(koopman, task.x_goal)


class OnlineModel:
    """The model of one block under learning while flying.

    Parameters
    ----------
    fitted : Fitted
        As :func:`fit_estimator` returns it; the estimator is copied, so the caller's is
        never changed.
    task : Task

    Attributes
    ----------
    model : LinearModel
        The model the next trial flies (linearised at the goal).
    batch : LinearModel
        The block's first model, which never learns: the baseline of the errors.
    errors : list of dict
        Per trial learnt from: ``error_1``, ``error_50`` (the model's errors on that trial
        before learning it; None for a trial shorter than the horizon), ``batch_1``,
        ``batch_50`` (the batch model's on the same trial), ``n_samples`` (transitions the
        model had seen).
    """

    def __init__(self, fitted: Fitted, task: Task) -> None:
        self.estimator, self.task = copy.deepcopy(fitted.estimator), task
        self.koopman, self.scale = fitted.koopman, fitted.scale
        self.model = self.batch = linearized(self.koopman, task)
        self.errors: list[dict[str, Any]] = []

    def learn(self, rec: TrialRecord) -> None:
        """Measure the model on the TrialRecord ``rec``, then add ``rec`` to it."""
        errors: dict[str, Any] = {"n_samples": int(self.koopman.n_samples)}
        for prefix, model in (("error", self.model), ("batch", self.batch)):
            for horizon in (1, HORIZON):
                errors[f"{prefix}_{horizon}"] = prediction_error(model, [rec], horizon,
                                                                self.scale)
        self.errors.append(errors)
        self.koopman = self.estimator.partial_fit([(rec.X, rec.U_applied)])
        self.model = linearized(self.koopman, self.task)


def group_data(
    records: Iterable[TrialRecord], people: Sequence[str], group: str
) -> list[TrialRecord]:
    """The observed trials that train the model of ``group`` (``"general"`` or
    ``"expert"``; else a participant id: that one's own), in the study's order: by
    participant in ``people`` (ids), then by trial."""
    order = {p: i for i, p in enumerate(people)}
    if group in ("general", "expert"):
        chosen = [r for r in records if r.extra.get("group") == group]
    else:
        chosen = [r for r in records if r.participant == group]
    chosen = [r for r in chosen if r.phase == "observation"]
    return sorted(chosen, key=lambda r: (order.get(r.participant, len(order)), r.trial))


def online_errors(
    records: Sequence[TrialRecord], task: Task, config: StudyConfig, people: Sequence[str]
) -> list[dict[str, Any]]:
    """Each online block's prediction errors, recomputed from its trial files.

    Parameters
    ----------
    records : list of TrialRecord
        A study's trials (the observed trials and the paradigm blocks).
    task : Task
    config : StudyConfig
        With ``online``: its basis, ridge and forgetting factor.
    people : list of str
        The participants in the study's order (``study.json``).

    Returns
    -------
    list of dict
        Per trial of a shared-control block: ``participant``, ``paradigm``, ``trial`` and
        the errors of :attr:`OnlineModel.errors`.
    """
    blocks: dict[tuple[str, str], list[TrialRecord]] = {}
    for r in records:
        if r.phase == "paradigm" and r.paradigm in MODEL_GROUPS:
            blocks.setdefault((r.participant, r.paradigm), []).append(r)
    estimators: dict[str, Fitted | None] = {}
    rows: list[dict[str, Any]] = []
    for (participant, paradigm), trials in sorted(blocks.items()):
        group = MODEL_GROUPS[paradigm] or participant
        if group not in estimators:
            data = group_data(records, people, group)
            estimators[group] = fit_estimator(data, task, config) if data else None
        fitted = estimators[group]
        if fitted is None:
            continue  # (a folder without the observed trials: nothing to start from)
        online = OnlineModel(fitted, task)
        trials = sorted(trials, key=lambda r: r.trial)
        for k, rec in enumerate(trials):
            if rec.trial != k:
                break  # a block with a missing trial: its later models cannot be rebuilt
            online.learn(rec)
            rows.append({"participant": participant, "paradigm": paradigm, "trial": k,
                         **online.errors[-1]})
    return rows


def online_summary(rows: Sequence[Mapping[str, Any]], config: StudyConfig) -> dict[str, Any]:
    """``results["online"]``: the schedule, per paradigm and trial index the mean errors of
    the learning and of the batch models over the blocks (``<key>_n`` blocks with a value),
    and per paradigm their means over every trial after the first (``later_trials``)."""
    by: dict[str, dict[int, list[Mapping[str, Any]]]] = {}
    for row in rows:
        by.setdefault(row["paradigm"], {}).setdefault(row["trial"], []).append(row)
    curves: dict[str, list[dict[str, Any]]] = {}
    for paradigm in (p for p in MODEL_GROUPS if p in by):
        curves[paradigm] = []
        for k, group in sorted(by[paradigm].items()):
            entry: dict[str, Any] = {"trial": k, "n": len(group)}
            for key in ("error_1", "error_50", "batch_1", "batch_50"):
                values = [g[key] for g in group if g[key] is not None]
                entry[key] = float(np.mean(values)) if values else None
                entry[f"{key}_n"] = len(values)
            curves[paradigm].append(entry)
    # the mean over every trial after a block's first (the models differ there)
    later: dict[str, dict[str, float | None]] = {}
    for paradigm in curves:
        rows_after = [r for r in rows if r["paradigm"] == paradigm and r["trial"] > 0]
        later[paradigm] = {}
        for key in ("error_1", "error_50", "batch_1", "batch_50"):
            values = [r[key] for r in rows_after if r[key] is not None]
            later[paradigm][key] = float(np.mean(values)) if values else None
    return {
        "later_trials": later,
        "schedule": "after every trial",
        "forgetting": float(config.forgetting),
        "horizon": HORIZON,
        "by_trial": curves,
    }
