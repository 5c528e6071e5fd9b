"""The participant's session as an engine any front end drives, one stage at a time.

An engine is a sequence of *stages*: a :class:`Pause` (a text screen before a stage of the
protocol), a :class:`~mpc_koopman.session.trial.Trial` (flown one step per frame with the
user's input), a :class:`Result` (a trial's outcome over the scene) and, at the end,
:class:`Done`. A front end shows the current stage (:attr:`Engine.stage`) and calls
:meth:`Engine.advance` when it is over: a pause or result continued, a trial flown to its end
(or cut short, ``advance("restart")``, where the trial allows it). :meth:`Engine.stop` ends a
run mid-stage (a window closed, Esc, a dropped connection). The engine decides everything
else, pacing aside: the order of the training, observed and paradigm trials, their seeds,
the shared control of each block, which trials are on disk already (a session started
again resumes where it stopped), and the trial files, written whole when a trial ends.

:class:`StudySession` is the study's protocol with one person (training until ``streak``
successes in a row or ``training_minutes`` of flying, ``observed`` trials that train the
Individual model, the four paradigms of ``trials`` trials each in the participant's
Latin-square order); :class:`~mpc_koopman.session.play.PlaySession` is ``mpc-koopman
play``'s free flying. Trial files, seeds and ``extra`` follow the synthetic study's
(:func:`~mpc_koopman.rollout.trial_path`, :func:`~mpc_koopman.study.trial_seed`), so
``mpc-koopman report`` reads people and synthetic pilots alike.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.io import inside
from mpc_koopman.core.validation import check_name, check_scalar
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.rollout import trial_path
from mpc_koopman.session.models import check_model
from mpc_koopman.session.trial import Trial
from mpc_koopman.shared.gates import UserOnly
from mpc_koopman.study import (
    TrialRecord,
    fit_group_model,
    load_or_fly,
    paradigm_order,
    record,
    shared_control,
    trial_seed,
)

__all__ = [
    "Done",
    "Engine",
    "Pause",
    "Result",
    "Stage",
    "StudySession",
    "participant_row",
    "run_scripted",
    "trial_on_disk",
]


@dataclass(frozen=True)
class Pause:
    """A text screen.

    Attributes
    ----------
    title : str
    lines : list of str
    frames : int or None
        Frames it stays up (>= 0); None: until the participant continues.
    starts : bool
        It announces a stage the participant starts (the front end says how to start it and
        how to stop); False for the closing screen.
    """

    title: str
    lines: list[str]
    frames: int | None = None
    starts: bool = True


@dataclass(frozen=True)
class Result:
    """A trial's outcome, shown over its last frame.

    Attributes
    ----------
    outcome : str
    frames : int or None
        Frames it stays up (>= 0) unless a command in ``until`` comes first; None: until one.
    until : tuple of str
        The commands that end it: ``"continue"`` or ``"restart"`` (fly again).
    """

    outcome: str
    frames: int | None = None
    until: tuple[str, ...] = ("continue",)


@dataclass(frozen=True)
class Done:
    """The end of the engine's stages; ``summary`` says what ran."""

    summary: dict[str, Any] = field(default_factory=dict)


Stage = Pause | Trial | Result | Done


def participant_row(participant: str) -> int:
    """The Latin-square row of a participant ID: its number minus one (``"P01"`` -> 0), so
    people numbered like the synthetic population fly the same orders.

    Raises
    ------
    ArgumentError
        Not a safe name (it becomes a folder) or no number from 1 in it.
    """
    check_name(participant, "participant ID")
    digits = re.findall(r"\d+", participant)
    if not digits or int(digits[-1]) < 1:
        raise ArgumentError(
            f"participant ID must hold a number from 1 (P01, 7, ...), got {participant!r}"
        )
    return int(digits[-1]) - 1


class _Absent(Exception):
    """Raised by :func:`trial_on_disk`'s stand-in for flying: the trial is to be flown."""


def _absent() -> TrialRecord:
    raise _Absent


def trial_on_disk(path: Path, seed: int, meta: dict[str, Any]) -> TrialRecord | None:
    """The record of this trial at ``path``, or None when it is to be flown (no file, or a
    damaged one, with a warning), as :func:`~mpc_koopman.study.runner.load_or_fly` decides.

    Raises
    ------
    ArgumentError
        A readable file of another trial (another ``seed`` or record fields ``meta``): a
        person's trial is never overwritten.
    """
    try:
        return load_or_fly(path, _absent, seed, meta)
    except _Absent:
        return None


class Engine:
    """The stages of a run, advanced by a front end (see the module docstring).

    Parameters
    ----------
    log : callable, optional
        ``log(line)`` keeps a line of the run's log (the window program appends it to a file
        with a time stamp); default: no log.
    """

    def __init__(self, log: Callable[[str], None] | None = None) -> None:
        self._log = log
        self._stages: Generator[Stage, str | None, dict[str, Any]] | None = None
        self.stage: Stage | None = None

    def log(self, message: str) -> None:
        """Keep ``message`` in the run's log."""
        if self._log is not None:
            self._log(message)

    def _run(self) -> Generator[Stage, str | None, dict[str, Any]]:
        """The stages: yields each, receives the command that ended it, returns the summary."""
        raise NotImplementedError

    def start(self) -> Stage:
        """Begin the run; returns its first stage."""
        self._stages = self._run()
        self.stage = next(self._stages)
        return self.stage

    def advance(self, command: str | None = None) -> Stage:
        """End the current stage and return the next.

        Parameters
        ----------
        command : str, optional
            What ended it: ``"continue"``; ``"restart"`` (a restartable trial cut short, or
            a result left to fly again); None (a trial flown to its end, a screen's frames
            run out).

        Raises
        ------
        ArgumentError
            Not started, over, or a trial left before its end without a restart it allows.
        """
        if self._stages is None or isinstance(self.stage, Done):
            raise ArgumentError("the engine is not running: start() it first")
        stage = self.stage
        if isinstance(stage, Trial) and not stage.done and not (
            command == "restart" and stage.restartable
        ):
            raise ArgumentError("the trial in flight has not ended; step it to its end")
        try:
            self.stage = self._stages.send(command)
        except StopIteration as end:
            self.stage = Done(end.value or {})
        return self.stage

    def stop(self) -> None:
        """End the run mid-stage (:attr:`stage` becomes None); :meth:`_stopped` files what the
        engine keeps of the stage."""
        if self._stages is not None and not isinstance(self.stage, Done):
            self._stopped(self.stage)
            self._stages.close()
            self.stage = None
        self._stages = None

    def _stopped(self, stage: Stage | None) -> None:
        """What a stop keeps of ``stage``: nothing by default (a trial in flight is lost)."""


def run_scripted(
    engine: Engine,
    user: Callable[[Trial], np.ndarray],
    *,
    frames: int | None = None,
) -> dict[str, Any] | None:
    """Drive ``engine`` with no window and no clock: a scripted participant.

    Pauses and results are continued at once (a result that waits to fly again starts the
    next trial); each trial is stepped to its end with ``user(trial)``, the user's input
    (nu,) for the trial's next step (``trial.t`` steps flown so far).

    Parameters
    ----------
    engine : Engine
    user : callable
        ``user(trial) -> u_user`` (nu,).
    frames : int, optional
        Stop the engine (:meth:`Engine.stop`) after this many trial steps (>= 0), as a
        closed window would.

    Returns
    -------
    dict or None
        The engine's summary, or None when it was stopped at ``frames``.
    """
    if frames is not None:
        check_scalar(frames, "frames", low=0, integer=True)
    stage, flown = engine.start(), 0
    while not isinstance(stage, Done):
        command = None
        if isinstance(stage, Trial):
            while not stage.done:
                if frames is not None and flown >= frames:
                    engine.stop()
                    return None
                stage.step(user(stage))
                flown += 1
        elif isinstance(stage, Result):
            command = stage.until[0]
        else:
            command = "continue"
        stage = engine.advance(command)
    return stage.summary


class StudySession(Engine):
    """The study's protocol with one participant (see the module docstring).

    Parameters
    ----------
    task : Task
    config : StudyConfig
        ``trials``, ``observed``, ``streak``, ``seed``, gate and controller options.
    participant : str
        A safe name with a number (its Latin-square row, :func:`participant_row`).
    out : path
        Study folder; trials go to ``out/trials/<participant>/``, the Individual model to
        ``out/models/<participant>.npz``.
    models : dict
        ``"general"`` and ``"expert"`` LinearModels.
    env : gymnasium.Env, optional
        The system flown (a window front end draws it too); default ``task.make_env()``.
    training_minutes : float
        Flying time that ends training (trial steps at the pace; pauses do not count), >= 0.
    pause_frames, result_frames : int or None
        Frames a pause screen / a trial's result stays up (>= 0); None waits for the
        participant to continue.
    max_steps : int
        Longest trial, steps (>= 1).
    pace : float
        Frames per second of the flying (the training clock, ``pace_hz`` in the files), > 0.
    log : callable, optional
        As :class:`Engine`; each line is prefixed with ``[participant]``.

    Raises
    ------
    ArgumentError
        A participant ID that is not a safe name with a number, or a parameter above of the
        wrong type or out of range; options the task cannot serve
        (:meth:`~mpc_koopman.study.StudyConfig.check_task`); a model of another ``dt``; a
        folder under ``out`` it writes into that resolves outside ``out`` (a symlink).
    DimensionError
        A model of another state or input size than the task's
        (:func:`~mpc_koopman.session.models.check_model`).
    """

    def __init__(
        self,
        task: Any,
        config: Any,
        participant: str,
        out: Path,
        models: dict[str, LinearModel],
        *,
        env: Any = None,
        training_minutes: float = 15.0,
        pause_frames: int | None = None,
        result_frames: int | None = 75,
        max_steps: int = 1000,
        pace: float = 50.0,
        log: Callable[[str], None] | None = None,
    ) -> None:
        participant_row(participant)
        check_scalar(training_minutes, "training_minutes", low=0.0)
        check_scalar(max_steps, "max_steps", low=1, integer=True)
        check_scalar(pace, "pace", low=0.0, low_inclusive=False)
        for name, value in (("pause_frames", pause_frames), ("result_frames", result_frames)):
            if value is not None:
                check_scalar(value, name, low=0, integer=True)
        config.check_task(task, synthetic=False)  # a gate the scenario cannot serve, first
        if sorted(models) != ["expert", "general"]:
            raise ArgumentError(f"models must be the 'general' and 'expert' models, got "
                                f"{sorted(models)}")
        for group, model in models.items():  # every model, not when its block starts
            check_model(model, task, f"the {group} model")
        super().__init__(log)
        self.task, self.config, self.participant = task, config, participant
        self.out, self.models = Path(out), dict(models)
        # the folders it writes into, refused before any trial if a symlink leads elsewhere
        trial_path(self.out, participant, "training", "none", 0)
        self.model_path = inside(self.out, "models", f"{participant}.npz")
        self.env = task.make_env() if env is None else env
        self.training_minutes, self.max_steps, self.pace = training_minutes, max_steps, pace
        self.pause_frames, self.result_frames = pause_frames, result_frames

    def log(self, message: str) -> None:
        """Keep ``message`` in the run's log, prefixed with the participant's ID."""
        super().log(f"[{self.participant}] {message}")

    def _trial(
        self,
        phase: str,
        paradigm: str,
        k: int,
        shared: Any,
        header: str,
        extra: dict[str, Any],
    ) -> Generator[Stage, str | None, TrialRecord]:
        """Trial ``k`` of the block from disk, or flown (then written, its result shown)."""
        pid, task = self.participant, self.task
        seed = trial_seed(self.config.seed, pid, phase, paradigm, k)
        path = trial_path(self.out, pid, phase, paradigm, k)
        meta = {"participant": pid, "paradigm": paradigm, "phase": phase, "trial": k,
                "dt": task.dt, "extra": extra}
        rec = trial_on_disk(path, seed, meta)
        if rec is not None:
            return rec
        trial = Trial(self.env, shared, seed=seed, dt=task.dt, max_steps=self.max_steps,
                      header=header)
        trial.record_fields = dict(meta, seed=seed)
        yield trial
        rec = record(trial.arrays(), participant=pid, paradigm=paradigm, phase=phase, trial=k,
                     seed=seed, dt=task.dt, extra=extra)
        rec.save(path)
        self.log(f"{path.name}: {rec.outcome} after {rec.steps} steps")
        yield Result(rec.outcome, self.result_frames)
        return rec

    def _pause(self, title: str, lines: list[str], paths: Sequence[Path]) -> Generator[
            Stage, str | None, None]:
        """A pause screen, unless every trial of the stage it announces is on disk."""
        if not all(p.exists() for p in paths):
            yield Pause(title, lines, self.pause_frames)

    def _run(self) -> Generator[Stage, str | None, dict[str, Any]]:
        pid, cfg, out = self.participant, self.config, self.out
        order = paradigm_order(participant_row(pid))
        self.log(f"session: order {order}, pace {self.pace} Hz")
        budget_s = self.training_minutes * 60.0
        yield from self._pause(
            f"Welcome, {pid}",
            [
                "First, training: fly the lander into the green circle and hold it there.",
                f"Training ends after {cfg.streak} successes in a row or "
                f"{self.training_minutes:g} minutes of flying.",
            ],
            [trial_path(out, pid, "observation", "none", cfg.observed - 1)],
        )
        streak = n = 0
        flown = 0.0
        while streak < cfg.streak and flown < budget_s:
            rec = yield from self._trial(
                "training", "none", n, None, f"Training, trial {n + 1}",
                {"practice": n, "group": "individual", "pace_hz": self.pace},
            )
            streak = streak + 1 if rec.success else 0
            flown += rec.steps / rec.extra.get("pace_hz", self.pace)  # as it was flown
            n += 1
        self.log(f"training: {n} trials, {flown / 60:.1f} min flown, streak {streak}")
        observed = [trial_path(out, pid, "observation", "none", k) for k in range(cfg.observed)]
        yield from self._pause(
            "Training complete",
            [
                f"Next: {cfg.observed} trials on your own.",
                "They are recorded to learn a model of how you fly.",
            ],
            observed,
        )
        for k in range(cfg.observed):
            yield from self._trial(
                "observation", "none", k, None, f"Recorded, trial {k + 1}/{cfg.observed}",
                {"practice": n + k, "group": "individual", "pace_hz": self.pace},
            )
        model_path = self.model_path
        individual: Any
        if model_path.exists():
            individual = LinearModel.load(model_path)
        else:
            individual = fit_group_model(observed, self.task, cfg)
            individual.save(model_path)
        models = dict(self.models, individual=individual)
        practice0 = n + cfg.observed
        for pos, paradigm in enumerate(order):
            paths = [trial_path(out, pid, "paradigm", paradigm, k) for k in range(cfg.trials)]
            yield from self._pause(
                f"Block {pos + 1} of {len(order)}",
                [f"Next: {cfg.trials} trials {_WHAT[paradigm]}."],
                paths,
            )
            shared: Any = None
            extra: dict[str, Any] = {"gate": UserOnly.name, "controller": None, "model": None}
            if paradigm != "user":
                shared, extra = shared_control(models[paradigm], self.task, cfg)
            extra.update(position=pos, group="individual", pace_hz=self.pace)
            self.log(f"block {pos + 1}: {paradigm}")
            for k in range(cfg.trials):
                yield from self._trial(
                    "paradigm", paradigm, k, shared,
                    f"Block {pos + 1}/{len(order)}, trial {k + 1}/{cfg.trials}",
                    dict(extra, practice=practice0 + pos * cfg.trials + k),
                )
        self.log("session complete")
        yield Pause("Session complete", ["Thank you!"], self.pause_frames, starts=False)
        return {"participant": pid, "order": order, "training": n}


#: How a block is announced: the participant is told whether it is assisted, not by which model.
_WHAT = {
    "user": "on your own (no assistance)",
    "individual": "with assistance",
    "general": "with assistance",
    "expert": "with assistance",
}
