"""Run a study: stage 1 (training and observed trials of everyone), the models, stage 2 (the
paradigm blocks), each stage's jobs on any ``concurrent.futures.Executor``.

Resumption: every trial is a file written atomically as soon as it ends
(:func:`~mpc_koopman.study.records.trial_path`); a job skips the trials already on disk, so
an interrupted study loses at most the trials in flight and a rerun completes it. Seeds
derive from the trial's identity (:func:`~mpc_koopman.study.protocol.trial_seed`), so the
results do not depend on the executor or the number of workers.
"""

import functools
import json
from concurrent.futures import Executor, as_completed
from pathlib import Path

import numpy as np

from ..edmd import EDMD
from ..errors import ArgumentError, ModelFileError
from ..io import write_text_atomic
from ..pilots import make_population
from .protocol import StudyConfig, paradigm_order, trial_seed
from .records import TrialRecord, trial_path
from .trial import fly, record, shared_control

__all__ = ["run_study", "fit_group_model", "MODEL_GROUPS"]

#: Paradigm -> whose observed trials train its model (None: the participant's own).
MODEL_GROUPS = {"individual": None, "general": "general", "expert": "expert"}


def _max_steps(env):
    return int(getattr(env.unwrapped, "max_steps", 1000))


def _fly_record(env, pilot, shared, *, seed, practice, max_steps, **meta):
    """Fly one trial (:func:`~mpc_koopman.study.trial.fly`) and wrap it as a TrialRecord."""
    arrays = fly(env, pilot, shared, seed=seed, practice=practice, max_steps=max_steps)
    return record(arrays, seed=seed, **meta)


def load_or_fly(path, fly_trial):
    """The trial at ``path`` if a valid file is there, else fly it and write it."""
    if path.exists():
        try:
            return TrialRecord.load(path)
        except ModelFileError:
            pass  # damaged (cannot be partial: writes are atomic); fly it again
    rec = fly_trial()
    rec.save(path)
    return rec


def intro_job(task, config, participant, out):
    """Training (until ``streak`` successes in a row) then observed trials of one person.

    Returns
    -------
    dict
        ``participant``, ``training`` (trials flown in training), ``observed`` (paths).
    """
    env = task.make_env()
    pilot = participant.pilot(task.pilot)
    max_steps = _max_steps(env)

    def trial(phase, k, practice):
        seed = trial_seed(config.seed, participant.id, phase, "none", k)
        path = trial_path(out, participant.id, phase, "none", k)
        fly_trial = functools.partial(
            _fly_record,
            env,
            pilot,
            None,
            seed=seed,
            practice=practice,
            max_steps=max_steps,
            participant=participant.id,
            paradigm="none",
            phase=phase,
            trial=k,
            dt=task.dt,
            extra={"practice": practice, "group": participant.group},
        )
        return load_or_fly(path, fly_trial)

    streak = n_training = 0
    while streak < config.streak and n_training < config.max_training:
        streak = streak + 1 if trial("training", n_training, n_training).success else 0
        n_training += 1
    observed = []
    for k in range(config.observed):
        trial("observation", k, n_training + k)
        observed.append(str(trial_path(out, participant.id, "observation", "none", k)))
    env.close()
    return {"participant": participant.id, "training": n_training, "observed": observed}


def block_job(task, config, participant, paradigm, position, model, practice0, out):
    """The ``config.trials`` trials of one participant in one paradigm.

    ``model`` is the LinearModel of the paradigm (None for User Control); ``position`` is the
    block's place in the participant's order; ``practice0`` the trials flown before it.
    """
    env = task.make_env()
    pilot = participant.pilot(task.pilot)
    max_steps = _max_steps(env)
    shared = None
    extra = {
        "position": position,
        "group": participant.group,
        "gate": "user-only",
        "controller": None,
        "model": None,
    }
    if model is not None:
        shared, described = shared_control(model, task, config)
        extra.update(described)
    for k in range(config.trials):
        seed = trial_seed(config.seed, participant.id, "paradigm", paradigm, k)
        path = trial_path(out, participant.id, "paradigm", paradigm, k)
        if shared is not None and hasattr(shared.controller, "reset"):
            shared.controller.reset()
        fly_trial = functools.partial(
            _fly_record,
            env,
            pilot,
            shared,
            seed=seed,
            practice=practice0 + k,
            max_steps=max_steps,
            participant=participant.id,
            paradigm=paradigm,
            phase="paradigm",
            trial=k,
            dt=task.dt,
            extra=dict(extra, practice=practice0 + k),
        )
        load_or_fly(path, fly_trial)
    env.close()
    return {"participant": participant.id, "paradigm": paradigm, "trials": config.trials}


def fit_group_model(paths, task, config):
    """A LinearModel learned by EDMD from the trial files ``paths`` (states, applied inputs),
    linearised at the goal with the data's mean input."""
    episodes = []
    for p in paths:
        rec = TrialRecord.load(p)
        episodes.append((rec.X, rec.U_applied))
    model = EDMD(config.basis, ridge=config.ridge, dt=task.dt).fit(episodes)
    u0 = model.z_mean[model.nx :]
    return model.linearize(np.asarray(task.x_goal, dtype=float), u0)


class _Inline(Executor):
    """Runs each job at submission, in this process (the default: no pool start-up)."""

    def submit(self, fn, /, *args, **kwargs):
        from concurrent.futures import Future

        f = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except Exception as exc:  # handed to the caller through the future, as a pool does
            f.set_exception(exc)
        return f


def _run_jobs(executor, jobs, progress, weight):
    """Submit ``jobs`` (fn, args) and return their results in submission order."""
    futures = [executor.submit(fn, *args) for fn, args in jobs]
    index = {f: i for i, f in enumerate(futures)}
    results = [None] * len(futures)
    try:
        for f in as_completed(futures):
            i = index[f]
            results[i] = f.result()
            if progress is not None:
                progress.update(weight(results[i]))
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    return results


def _check_same_study(path, config):
    """Refuse to resume into a folder that holds a study with other options: its trials on
    disk would be mixed silently with trials flown under the new ones."""
    if not path.exists():
        return
    try:
        before = json.loads(path.read_text())["config"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ArgumentError(f"{path} is not a study description ({exc})") from exc
    changed = sorted(k for k, v in config.to_dict().items() if before.get(k) != v)
    if changed:
        diff = ", ".join(f"{k}: {before.get(k)!r} -> {getattr(config, k)!r}" for k in changed)
        raise ArgumentError(
            f"{path.parent} holds a study with other options ({diff}); resume it with the "
            "same options or choose another output folder"
        )


def run_study(config, task, out, executor=None, progress=True):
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
        ``population``, ``orders``, ``training`` (trials per person), ``models`` (paths).
    """
    if not isinstance(config, StudyConfig):
        raise TypeError(f"config must be a StudyConfig, got {type(config).__name__}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.rglob(".*.part"):  # temporaries of writes a killed run did not finish
        stale.unlink()
    executor = executor or _Inline()
    _check_same_study(out / "study.json", config)
    population = make_population(
        config.seed, n=config.participants, n_general=config.general, dt=task.dt
    )
    write_text_atomic(
        out / "study.json",
        json.dumps({"config": config.to_dict(), "population": population.to_dict()}, indent=1),
    )
    bar = None
    if progress:
        from tqdm import tqdm

        total = len(population) * config.observed + config.participants * 4 * config.trials
        bar = tqdm(total=total, unit="trial", desc="study", leave=False)
    try:
        intros = _run_jobs(
            executor,
            [(intro_job, (task, config, p, out)) for p in population],
            bar,
            lambda r: len(r["observed"]),
        )
        by_id = {r["participant"]: r for r in intros}
        models = {}
        model_dir = out / "models"
        for group in ("general", "expert"):
            paths = [q for p in population.group(group) for q in by_id[p.id]["observed"]]
            models[group] = fit_group_model(paths, task, config)
        for p in population.individuals:
            models[p.id] = fit_group_model(by_id[p.id]["observed"], task, config)
        for name, m in models.items():
            m.save(model_dir / f"{name}.npz")
        jobs, orders = [], {}
        for i, p in enumerate(population.individuals):
            orders[p.id] = paradigm_order(i)
            practice0 = by_id[p.id]["training"] + config.observed
            for pos, paradigm in enumerate(orders[p.id]):
                model = None if paradigm == "user" else models[MODEL_GROUPS[paradigm] or p.id]
                jobs.append(
                    (
                        block_job,
                        (
                            task,
                            config,
                            p,
                            paradigm,
                            pos,
                            model,
                            practice0 + pos * config.trials,
                            out,
                        ),
                    )
                )
        _run_jobs(executor, jobs, bar, lambda r: r["trials"])
    finally:
        if bar is not None:
            bar.close()
    return {
        "population": population.ids,
        "orders": orders,
        "training": {k: v["training"] for k, v in by_id.items()},
        "models": {k: str(model_dir / f"{k}.npz") for k in models},
    }
