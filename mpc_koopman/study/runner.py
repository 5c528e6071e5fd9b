"""Run a study: stage 1 (training and observed trials of everyone), the models, stage 2 (the
paradigm blocks), each stage's jobs on any ``concurrent.futures.Executor``.

Resumption: every trial is a file written atomically as soon as it ends
(:func:`~mpc_koopman.rollout.trial_path`); a job skips the trials already on disk, so
an interrupted study loses at most the trials in flight and a rerun completes it. Seeds
derive from the trial's identity (:func:`~mpc_koopman.study.protocol.trial_seed`), so the
results do not depend on the executor or the number of workers.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle
import threading
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import Executor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from mpc_koopman.core.errors import ArgumentError, ModelFileError, NumericalError
from mpc_koopman.core.io import StrPath, inside, read_json_object, write_text_atomic
from mpc_koopman.core.task import Task
from mpc_koopman.models.cv import Candidate, cross_validate
from mpc_koopman.models.edmd import KoopmanModel
from mpc_koopman.models.fit import fit_model
from mpc_koopman.models.lifted import LiftedModel
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.models.shrink import SHRINK_WEIGHTS, fit_toward_linear
from mpc_koopman.models.stable import UnstableModelWarning
from mpc_koopman.models.switched import SwitchedModel
from mpc_koopman.pilots import make_population
from mpc_koopman.rollout import Fleet, Flight, TrialFiles, TrialRecord, is_trial_of, trial_name
from mpc_koopman.shared.gates import UserOnly
from mpc_koopman.study.analysis import heatmaps, trial_metric, trial_row
from mpc_koopman.study.families import one_spelling, pilot_family, pilot_task
from mpc_koopman.study.online import Fitted, OnlineModel, fit_estimator, linearized
from mpc_koopman.study.protocol import MODEL_GROUPS, StudyConfig, paradigm_order, trial_seed
from mpc_koopman.study.trial import shared_control

__all__ = ["run_study", "fit_group_model", "load_or_fly", "MODEL_GROUPS"]

#: The version of what a study flies, in ``study.json``; a study of another version is not
#: resumed (its trials on disk would not match the ones flown now).
STUDY_VERSION = 2
_VERSIONS = "2: a lander episode no longer inherits the last one's contact state"


def load_or_fly(path: Path, fly_trial: Callable[[], TrialRecord], seed: int,
                meta: Mapping[str, Any]) -> TrialRecord:
    """The trial at ``path`` if a valid file of this trial is there, else ``fly_trial()``'s
    record, written there (the participant program's sessions).

    A damaged file is flown again (writes are atomic, so it was not a partial write). A
    readable file of another trial (another ``seed`` or other record fields ``meta``, see
    :func:`~mpc_koopman.rollout.is_trial_of`) raises ArgumentError: a person's trial
    is never overwritten.
    """
    if path.exists():
        try:
            rec = TrialRecord.load(path)
        except ModelFileError as exc:
            warnings.warn(f"flying {path} again: {exc}", stacklevel=2)
        else:
            if is_trial_of(rec, seed, meta):
                return rec
            raise ArgumentError(
                f"{path} holds another trial (seed {rec.seed}, expected {seed}) or one flown "
                "with other options; resume with the same options or choose another --out"
            )
    rec = fly_trial()
    rec.save(path)
    return rec


class _Trials:
    """Where one participant's trials of a study go and what their records say of the
    study: the participant's folder checked once (:func:`~mpc_koopman.core.io.inside`; a
    trial's own file needs no check, an atomic write replaces a link) and the
    configuration's digest, for all the flights of a program."""

    def __init__(self, task, config, out, participant):
        self.task, self.config, self.participant = task, config, participant
        self.folder = inside(out, "trials", participant.id)
        self.digest = _digest(config)

    def flight(self, phase, paradigm, k, practice, shared, extra):
        """The Flight of one trial, its file and record fields."""
        pid = self.participant.id
        return Flight(
            traits=self.participant.traits.at_trial(practice),
            seed=trial_seed(self.config.seed, pid, phase, paradigm, k),
            shared=shared,
            path=self.folder / trial_name(phase, paradigm, k),
            meta={
                "participant": pid,
                "paradigm": paradigm,
                "phase": phase,
                "trial": k,
                "dt": self.task.dt,
                "extra": dict(extra, practice=practice, study=self.digest),
            },
        )


#: Digests computed in this process: the options (and the population file's size and
#: time) -> the digest.
_DIGESTS: OrderedDict[str, str] = OrderedDict()


def _digest(config):
    """``config.digest()``, computed once per configuration in a process (every trial file
    carries it, and it reads the population and the pilot family)."""
    population = Path(config.population)
    stat = population.stat() if population.suffix and population.is_file() else None
    key = json.dumps([config.to_dict(), stat and [stat.st_size, stat.st_mtime_ns]],
                     sort_keys=True)
    if key not in _DIGESTS:
        _DIGESTS[key] = config.digest()
        while len(_DIGESTS) > 8:
            _DIGESTS.popitem(last=False)
    return _DIGESTS[key]


#: The ergodicity metrics built in this process: the task's box and goal -> the metric
#: (every program measures its trials with one, and building one costs many trials' rows).
_METRICS: OrderedDict[str, Any] = OrderedDict()


def _metric(task):
    """:func:`~mpc_koopman.study.analysis.trial_metric` of ``task``, built once per box and
    goal in a process."""
    key = json.dumps([np.asarray(task.box, dtype=float).tolist(),
                      np.asarray(task.x_goal, dtype=float).tolist(), list(task.plane)])
    if key not in _METRICS:
        _METRICS[key] = trial_metric(task)
        while len(_METRICS) > 8:
            _METRICS.popitem(last=False)
    return _METRICS[key]


class Measured:
    """The rows of ``trials.csv`` and the summed heat maps of the trials a program flew,
    measured where they were flown (:func:`~mpc_koopman.study.analysis.trial_row`,
    :func:`~mpc_koopman.study.analysis.heatmaps`): the report's one pass over the trials,
    done in the workers, so that the trial files are not read back."""

    def __init__(self, task):
        self.task, self.metric = task, _metric(task)
        self.rows, self.maps = [], {}

    def add(self, records):
        for rec in records:
            self.rows.append(trial_row(rec, self.task, self.metric))
            if self.maps and rec.phase != "paradigm":  # (its maps are zeros)
                continue
            one, _ = heatmaps([rec], self.task)
            if not self.maps:
                self.maps = one
            else:
                for k, v in one.items():
                    self.maps[k] += v

    def result(self):
        """``{"rows": ..., "maps": ...}``: what a program returns of them (not the task; the
        maps only of the paradigm and outcomes it flew: a study holds them all until the
        end)."""
        return {"rows": self.rows, "maps": {k: v for k, v in self.maps.items() if v.any()}}


def intro_program(task, config, participant, out):
    """Training (until ``streak`` successes in a row) then observed trials of one person: a
    :mod:`~mpc_koopman.rollout` program.

    Returns
    -------
    dict
        ``participant``, ``training`` (trials flown in training), ``observed`` (paths),
        ``paths`` (every trial's file, in order: the records stay on disk, so that a study's
        memory does not grow with its participants), ``model`` (an individual's model of
        their observed trials, :func:`fit_group_model`; None for the others and under
        learning while flying), ``rows`` and ``maps`` (:class:`Measured`).
    """
    extra = {"group": participant.group}
    measured = Measured(task)
    trials = _Trials(task, config, out, participant)

    def flight(phase, k, practice):
        return trials.flight(phase, "none", k, practice, None, extra)

    streak = n_training = 0
    paths = []
    while streak < config.streak and n_training < config.max_training:
        # With ``streak`` successes in a row, the next ``config.streak - streak`` trials fly
        # whatever their outcomes (training cannot end sooner), so they fly together.
        wave = min(config.streak - streak, config.max_training - n_training)
        flights = [flight("training", n_training + i, n_training + i) for i in range(wave)]
        records = yield flights
        for rec in records:
            streak = streak + 1 if rec.success else 0
        measured.add(records)
        paths += [str(f.path) for f in flights]
        n_training += wave
    observed = [flight("observation", k, n_training + k) for k in range(config.observed)]
    records = yield observed
    measured.add(records)
    # an individual's own model, learnt here from the records in memory (in the worker that
    # flew them: a large study's models are not all learnt in one process afterwards)
    own = participant.group == "individual" and not config.online
    return {
        "participant": participant.id,
        "training": n_training,
        "observed": [str(f.path) for f in observed],
        "paths": paths + [str(f.path) for f in observed],
        "model": fit_group_model(records, task, config, participant.id) if own else None,
        **measured.result(),
    }


def block_program(task, config, participant, paradigm, position, model, practice0, out):
    """The ``config.trials`` trials of one participant in one paradigm: a program.

    ``model`` is the model of the paradigm (None for User Control), with ``config.online``
    the :class:`~mpc_koopman.study.online.Fitted` estimator of its data,
    which the block learns from trial by trial (:class:`~mpc_koopman.study.online.OnlineModel`;
    the result's ``online`` holds its errors); ``position`` is the block's place in the
    participant's order; ``practice0`` the trials flown before it. The result's ``paths``
    are the trials' files, in order.
    """
    extra = {
        "position": position,
        "group": participant.group,
        "gate": UserOnly.name,
        "controller": None,
        "model": None,
    }
    trials = _Trials(task, config, out, participant)
    result = {"participant": participant.id, "paradigm": paradigm}
    measured = Measured(task)
    if model is None or not config.online:
        shared = None
        if model is not None:
            shared, described = _shared_control(model, task, config, participant, paradigm)
            extra.update(described)
        flights = [trials.flight("paradigm", paradigm, k, practice0 + k, shared, extra)
                   for k in range(config.trials)]
        measured.add((yield flights))
        return dict(result, paths=[str(f.path) for f in flights], **measured.result())
    online, paths = OnlineModel(model, task), []
    for k in range(config.trials):  # one at a time: each trial flies the model of the last
        shared, described = _shared_control(online.model, task, config, participant, paradigm)
        flight = trials.flight("paradigm", paradigm, k, practice0 + k, shared,
                               dict(extra, **described))
        (rec,) = yield [flight]
        measured.add([rec])
        paths.append(str(flight.path))
        online.learn(rec)
    return dict(result, paths=paths, online=online.errors, **measured.result())


#: The shared controls built lately in this process: model id -> (model, config's options,
#: shared control, described). A group model flies every participant's block of its
#: paradigm, and one SharedController serves them all (its trials get copies of the
#: controller as a block's trials do: a trial flies the same whichever trials share it).
_SHARED: OrderedDict[int, tuple[Any, str, Any, dict[str, Any]]] = OrderedDict()


def _shared_control(model, task, config, participant, paradigm):
    """:func:`~mpc_koopman.study.trial.shared_control` (for a group model, the one built
    for it before), a model its controller cannot take (a NumericalError) named in the
    error."""
    options = json.dumps(config.to_dict(), sort_keys=True)
    kept = _SHARED.get(id(model)) if paradigm in ("general", "expert") else None
    if kept is not None and kept[0] is model and kept[1] == options:
        return kept[2], kept[3]
    try:
        shared, described = shared_control(model, task, config)
    except NumericalError as exc:
        owner = participant.id if paradigm == "individual" else f"the {paradigm} group"
        raise NumericalError(f"the {paradigm} model (of {owner}): {exc}") from exc
    if paradigm in ("general", "expert"):
        _SHARED[id(model)] = (model, options, shared, described)
        while len(_SHARED) > 4:
            _SHARED.popitem(last=False)
    return shared, described


#: A finished job's environments in this process (a pool's worker), kept for the next job
#: of the same task: the task's pickle digest -> the environments. A job takes them out
#: while it flies (a worker running jobs in threads gives each its own).
_IDLE_ENVS: dict[bytes, list[Any]] = {}
_IDLE_LOCK = threading.Lock()


def fly_programs(task, programs, envs=None):
    """Run :mod:`~mpc_koopman.rollout` programs together in this process (a job of the
    executor); returns their results in order.

    ``envs``, a list, lends the fleet environments to reuse and keeps those it makes (one
    study's stages share them in one process); without it the job takes the environments
    the last job of the same task left in this process, if any, and leaves its own for the
    next (a worker flies many jobs, and the vector environment of a hundred landers takes
    long to make); a trial flies the same in a reused environment (it is reset with the
    trial's seed).
    """
    own = envs is None
    if own:
        key = hashlib.sha256(pickle.dumps(task)).digest()
        with _IDLE_LOCK:
            envs = _IDLE_ENVS.pop(key, [])
    if not envs:
        envs.append(task.make_env())
    max_steps = int(getattr(envs[0].unwrapped, "max_steps", 1000))
    fleet = Fleet(
        task.pilot, task.make_env, max_steps, envs=envs, make_vector=task.make_vector_env
    )
    try:
        results = fleet.run([make(*args) for make, args in programs])
    except BaseException:
        if own:
            _close(envs)
        raise
    if own:
        with _IDLE_LOCK:  # one task's at most; another job's left first are kept
            stale = [k for k in _IDLE_ENVS if k != key]
            for k in stale:
                _close(_IDLE_ENVS.pop(k))
            if key in _IDLE_ENVS:
                _close(envs)
            else:
                _IDLE_ENVS[key] = envs
    return results


def _close(envs):
    for e in envs:
        e.close()


def fit_group_model(trials: Iterable[TrialRecord | str | Path], task: Task,
                    config: StudyConfig, owner: str | None = None,
                    validation: Iterable[Iterable[TrialRecord | str | Path]] | None = None
                    ) -> LinearModel | LiftedModel | KoopmanModel | SwitchedModel:
    """The model of ``config.form`` (:func:`~mpc_koopman.models.fit_model`) learned from
    ``trials`` (TrialRecords or their files: states and applied inputs) with the config's
    basis, ridge and delays: a LinearModel (``"joint"``, linearised at the task's goal), a
    LiftedModel (``"lifted"``) or a KoopmanModel (``"ltv"``). A lifted fit too poor to be
    stable is projected (``fit_model``) and its warning names ``owner``. With
    ``config.cv`` the model is the one :func:`chosen_basis` picks, told each trial's pilot
    (its ``participant``) and, where the model is flown by other pilots than those whose
    trials it is fitted on (the Expert's), ``validation``: those pilots' trials, one
    iterable a pilot (read only where :func:`chosen_basis`' rule uses them)."""
    episodes, pilots = [], []
    for rec in trials:
        rec = rec if isinstance(rec, TrialRecord) else TrialRecord.load(rec)
        episodes.append((rec.X, rec.U_applied))
        pilots.append(rec.participant)
    chosen = None
    if config.cv:
        held = None
        if validation is not None and _heldout_rule(config):
            held = [[(r.X, r.U_applied) for r in
                     (r if isinstance(r, TrialRecord) else TrialRecord.load(r) for r in one)]
                    for one in validation]
        chosen = chosen_basis(episodes, task, config, pilots, held)
    basis = config.basis if chosen is None else chosen.basis
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnstableModelWarning)
        model: LinearModel | LiftedModel | KoopmanModel | SwitchedModel
        if chosen is not None and chosen.shrink:
            model = fit_toward_linear(episodes, basis, chosen.shrink, ridge=config.ridge,
                                      dt=task.dt)
        else:
            model = fit_model(episodes, config.form, basis=basis, ridge=config.ridge,
                              task=task, delays=config.delays)
    for w in caught:  # (the others as they were)
        named = owner is not None and issubclass(w.category, UnstableModelWarning)
        warnings.warn(f"the model of {owner}: {w.message}" if named else w.message,
                      w.category, stacklevel=2)
    return model


def _heldout_rule(config):
    """Whether ``config.cv`` chooses by :func:`chosen_basis`' held-out-pilots rule (the
    ``ltv`` form without delays: the shrink weights; ``StudyConfig.digest`` names it)."""
    return bool(config.cv) and config.form == "ltv" and not config.delays


def chosen_basis(episodes: list[tuple[np.ndarray, np.ndarray]], task: Task,
                 config: StudyConfig, pilots: list[str] | None = None,
                 validation: list[list[tuple[np.ndarray, np.ndarray]]] | None = None
                 ) -> Candidate:
    """The model a study with ``config.cv`` fits on ``episodes`` (X (T+1, nx), U (T, nu)),
    chosen on the 30-step prediction error (:func:`~mpc_koopman.models.cv.cross_validate`,
    folds dealt by ``config.seed``; the config's ridge, form and delays); ``pilots``: the
    pilot of each episode, ``validation``: the episodes of the pilots who will fly the
    model, one list a pilot, where they are not those of ``episodes``.

    With the ``ltv`` form and no delays (the rule ``"shrink-heldout"`` of the digest): the
    candidates are the linear basis and ``config.basis`` shrunk toward it by each weight of
    :data:`~mpc_koopman.models.shrink.SHRINK_WEIGHTS` or not at all
    (:func:`~mpc_koopman.models.shrink.fit_toward_linear`); each is scored by the median
    relative RMS error over its held-out windows (a model that diverges on a few windows
    where its data is thin is not ruled out by those few), averaged over the folds, and
    the least is chosen. The folds are held-out pilots, the states the model will face:

    * ``validation`` given (the Expert's model, flown by the study's participants): each
      candidate fitted on all ``episodes``, a fold per pilot of ``validation``;
    * else, ``pilots`` naming two or more (the General model, pooled from several pilots
      and flown by others): leave-pilots-out, the pilots dealt into ``min(cv, pilots)``
      folds, each holding out every episode of its pilots;
    * else (an Individual's model, flown by the pilot it is fitted on): ``config.cv``
      folds of random episodes.

    Otherwise (lifted, joint, delays): ``config.basis`` or the linear basis, whichever has
    the lower pooled error in ``config.cv`` folds of random episodes. ``config.basis``
    unshrunk with fewer than two episodes (or pilots, or no validation), or when no
    candidate's score is finite in every fold."""
    form = "lifted" if config.form == "lifted" else "ltv"  # (the joint form linearises ltv)
    own = Candidate(config.basis, config.ridge, form, config.delays)
    if not _heldout_rule(config):
        k = min(config.cv, len(episodes))
        if k < 2:
            return own
        candidates = [own, dataclasses.replace(own, basis="linear")]
        try:
            result = cross_validate(episodes, candidates, k=k, horizon=30, dt=task.dt,
                                    seed=config.seed, aggregate="rms")
        except ArgumentError:  # (no candidate finite in every fold: the study's own)
            return own
        return result.best
    candidates = [own, *(dataclasses.replace(own, shrink=w) for w in SHRINK_WEIGHTS),
                  dataclasses.replace(own, basis="linear")]
    n_pilots = len(set(pilots)) if pilots is not None else 0
    split: dict[str, Any]
    if validation:
        split = {"validation": validation}
    elif n_pilots >= 2:
        split = {"groups": pilots, "k": min(config.cv, n_pilots)}
    else:
        split = {"k": min(config.cv, len(episodes))}
        if split["k"] < 2:
            return own
    try:
        result = cross_validate(episodes, candidates, horizon=30, dt=task.dt,
                                seed=config.seed, aggregate="median", **split)
    except ArgumentError:  # (no candidate finite in every fold: the study's own)
        return own
    return result.best


class _Inline(Executor):
    """Runs each job at submission, in this process (the default: no pool start-up), on one
    BLAS thread as a pool's worker does (:func:`~mpc_koopman.study.workers.init_worker`):
    the small products and Riccati solves of a study's jobs run slower on more, most of all
    on a busy machine."""

    def submit(self, fn, /, *args, **kwargs):
        from concurrent.futures import Future

        from threadpoolctl import threadpool_limits

        f = Future()
        try:
            with threadpool_limits(1):
                f.set_result(fn(*args, **kwargs))
        except Exception as exc:  # handed to the caller through the future, as a pool does
            f.set_exception(exc)
        return f


#: Programs per job on a pool (inline, all of a stage fly together), at least: a job must
#: hold enough trials to share the per-step work (and to fly in the vector environment), and
#: a stage enough jobs to keep the workers busy: a large stage goes in :data:`JOBS_PER_STAGE`
#: jobs of more programs each.
JOB_SIZE = {"intro": 8, "block": 16}
JOBS_PER_STAGE = 16


def _jobs(task, programs, executor, envs):
    """The stage's programs in jobs of :func:`fly_programs`: one job inline (flying with the
    environments ``envs``), else chunks."""
    if isinstance(executor, _Inline):
        return [(fly_programs, (task, programs, envs))]
    size = max(JOB_SIZE[_stage(programs)], -(-len(programs) // JOBS_PER_STAGE))
    return [(fly_programs, (task, programs[i : i + size])) for i in range(0, len(programs), size)]


def _stage(programs):
    return "intro" if programs and programs[0][0] is intro_program else "block"


def _run_jobs(executor, jobs, progress, weight):
    """Submit ``jobs`` (fn, args), each returning a list of program results, and return all
    the results in submission order."""
    futures = [executor.submit(fn, *args) for fn, args in jobs]
    index = {f: i for i, f in enumerate(futures)}
    results = [None] * len(futures)
    try:
        for f in as_completed(futures):
            i = index[f]
            results[i] = f.result()
            if progress is not None:
                progress.update(sum(weight(r) for r in results[i]))
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    return [r for job in results for r in job]


def _measures(task, results):
    """``rows`` (of every trial, in the order of the records) and ``heatmaps`` (summed in
    the programs' order, whatever ran where) of the programs' ``results``."""
    maps = heatmaps([], task)[0]
    for r in results:
        for k, v in r["maps"].items():
            maps[k] = maps[k] + v
    return {"rows": [row for r in results for row in r["rows"]], "heatmaps": maps}


def _check_same_study(path, config):
    """Refuse to resume into a folder that holds a study with other options: its trials on
    disk would be mixed silently with trials flown under the new ones."""
    if not path.exists():
        trials = path.parent / "trials"
        if trials.is_dir() and next(trials.rglob("*.npz"), None) is not None:
            raise ArgumentError(
                f"{path.parent} holds trial files but no study.json, so nothing tells which "
                "study they belong to; choose another output folder (`mpc-koopman report` "
                "still reads it)"
            )
        return
    try:
        described = read_json_object(path, "study file")
    except ModelFileError as exc:
        raise ArgumentError(f"{exc}; not a study description") from None
    before = described.get("config")
    if not isinstance(before, dict):
        raise ArgumentError(f"{path}: not a study description (no 'config' object)")
    version = described.get("version", 1)
    if version != STUDY_VERSION:
        raise ArgumentError(
            f"{path.parent} holds a study flown by another version of mpc-koopman (study "
            f"version {version}, this one flies version {STUDY_VERSION}: {_VERSIONS}); its "
            "trials would not match new ones. Choose another output folder (`mpc-koopman "
            "report` still reads it)"
        )
    defaults = StudyConfig().to_dict()  # an option the file predates had its default value
    was = {k: before.get(k, v) for k, v in defaults.items()}
    if all(isinstance(was[k], str) for k in ("pilot", "demos", "population")):
        try:  # (a study recorded before the two spellings of a clone were made one)
            was["pilot"], was["demos"] = one_spelling(was["pilot"], was["demos"],
                                                      was["population"])
        except ArgumentError:  # (a family this release does not know: compared as written)
            pass
    if isinstance(was["pilot"], str) and isinstance(was["population"], str):
        try:  # one family however it is named ("" and "heuristic" alike, as the digest has it)
            same_pilot = (pilot_family(was["pilot"], was["population"])
                          == pilot_family(config.pilot, config.population))
        except ArgumentError:  # (a family this release does not know: compared as written)
            same_pilot = False
        if same_pilot:
            was["pilot"] = config.pilot
    changed = sorted(k for k, v in config.to_dict().items() if was[k] != v)
    if changed:
        diff = ", ".join(f"{k}: {before.get(k)!r} -> {getattr(config, k)!r}" for k in changed)
        raise ArgumentError(
            f"{path.parent} holds a study with other options ({diff}); resume it with the "
            "same options or choose another output folder"
        )


def run_study(config: StudyConfig, task: Task, out: StrPath, executor: Executor | None = None,
              progress: bool = True) -> dict[str, Any]:
    """Run (or resume) a whole study and return a summary of what ran.

    Parameters
    ----------
    config : StudyConfig
    task : Task
        The scenario's task (must be picklable for a process or cluster executor).
    out : path
        Output folder; trial files go to ``out/trials``, models to ``out/models``.
    executor : concurrent.futures.Executor, optional
        Where the jobs run (processes, a Dask ``Client.get_executor()``); default inline.
    progress : bool
        Show a progress bar (tqdm) on standard error.

    Returns
    -------
    dict
        ``population``, ``orders``, ``training`` (trials per person), ``models`` (paths),
        ``records`` (every trial's TrialRecord, flown or found on disk, as
        :class:`~mpc_koopman.rollout.TrialFiles`: read from disk one at a time when
        iterated, so that a study's memory does not grow with its trials), ``rows`` (their
        rows of ``trials.csv``, in the same order, and ``heatmaps``: the report's pass over
        the trials, made where they were flown), ``online`` (with
        ``config.online``, each block trial's prediction errors before it was learnt, as
        :func:`~mpc_koopman.study.online.online_errors` rows; else empty).
    """
    if not isinstance(config, StudyConfig):
        raise TypeError(f"config must be a StudyConfig, got {type(config).__name__}")
    config.check_task(task)
    task = pilot_task(task, config.flown_pilot(), config.population)  # its base pilot
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.rglob(".*.part"):  # temporaries of writes a killed run did not finish
        stale.unlink()
    executor = executor or _Inline()
    _check_same_study(out / "study.json", config)
    population = make_population(
        config.seed, n=config.participants, n_general=config.general, dt=task.dt,
        population=config.population, traits=config.traits,
    )
    for pid in population.ids:  # a symlinked folder is refused before any trial is flown
        inside(out, "trials", pid)
    inside(out, "models")
    write_text_atomic(
        out / "study.json",
        json.dumps(
            {
                "version": STUDY_VERSION,
                "config": config.to_dict(),
                "population": population.to_dict(),
            },
            indent=1,
        ),
    )
    bar = None
    envs: list[Any] = []  # the inline stages' environments, reused from stage to stage
    if progress:
        from tqdm import tqdm

        total = len(population) * config.observed + config.participants * 4 * config.trials
        bar = tqdm(total=total, unit="trial", desc="study", leave=False)
    try:
        intro = [(intro_program, (task, config, p, out)) for p in population]
        intros = _run_jobs(
            executor,
            _jobs(task, intro, executor, envs),
            bar,
            lambda r: len(r["observed"]),
        )
        by_id = {r["participant"]: r for r in intros}
        # each group's model, from its observed trials' files (in the population's order);
        # with config.online, once the files are written, its estimator
        models: dict[str, Any] = {}
        fitted: dict[str, Fitted] = {}
        model_dir = inside(out, "models")
        for group in ("general", "expert", *(p.id for p in population.individuals)):
            members = population.group(group) if group in ("general", "expert") else None
            owners = [group] if members is None else [p.id for p in members]
            data = [path for pid in owners for path in by_id[pid]["observed"]]
            if config.online:  # the batch model, and the estimator each block learns from
                fitted[group] = fit_estimator(data, task, config)
                models[group] = linearized(fitted[group].koopman, task)
            elif members is None:  # an individual's: learnt where their trials flew
                models[group] = by_id[group]["model"]
            else:  # (the Expert's flown by the participants: scored on their trials)
                others = ([by_id[p.id]["observed"] for p in population.individuals]
                          if group == "expert" else None)
                models[group] = fit_group_model(data, task, config, f"the {group} group",
                                                validation=others)
        for name, m in models.items():
            if isinstance(m, KoopmanModel):  # its file: the linearisation at the goal
                m = linearized(m, task)
            m.save(model_dir / f"{name}.npz")
        models.update(fitted)  # (under learning while flying the blocks start from the estimators)
        blocks, orders = [], {}
        for i, p in enumerate(population.individuals):
            orders[p.id] = paradigm_order(i)
            practice0 = by_id[p.id]["training"] + config.observed
            for pos, paradigm in enumerate(orders[p.id]):
                model = None if paradigm == "user" else models[MODEL_GROUPS[paradigm] or p.id]
                practice = practice0 + pos * config.trials
                args = (task, config, p, paradigm, pos, model, practice, out)
                blocks.append((block_program, args))
        done = _run_jobs(
            executor, _jobs(task, blocks, executor, envs), bar, lambda r: len(r["paths"])
        )
    finally:
        if bar is not None:
            bar.close()
        for env in envs:
            env.close()
    return {
        "population": population.ids,
        "orders": orders,
        "training": {k: v["training"] for k, v in by_id.items()},
        "models": {k: str(model_dir / f"{k}.npz") for k in models},
        "records": TrialFiles([p for job in (*intros, *done) for p in job["paths"]]),
        **_measures(task, [*intros, *done]),
        "online": [dict(participant=b["participant"], paradigm=b["paradigm"], trial=k, **e)
                   for b in done for k, e in enumerate(b.get("online", ()))],
    }
