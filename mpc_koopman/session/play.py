"""``mpc-koopman play``'s free flying as an engine: trial after trial, each one written.

Trials are filed as paradigm trials of one participant under the next free trial number (a
run started again adds to the folder, never overwrites). A trial cut short (a restart, a
stop) with steps flown is filed as ``"aborted"``. With learning while flying
(``config.online``) each trial written is learnt and the controller rebuilt for the next.
The stages (:mod:`~mpc_koopman.session.engine`): a trial, then its result until the
participant flies again; it never ends by itself (a front end stops it).
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from pathlib import Path
from typing import Any

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_name, check_scalar
from mpc_koopman.rollout import trial_path
from mpc_koopman.session.engine import Engine, Result, Stage
from mpc_koopman.session.models import play_model
from mpc_koopman.session.trial import Trial
from mpc_koopman.shared.gates import UserOnly
from mpc_koopman.study import TrialRecord, record, shared_control, trial_seed

__all__ = ["PlaySession"]

PARADIGMS = ("user", "shared")
RECORD_AS = ("user", "individual", "general", "expert")


def _err(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


class PlaySession(Engine):
    """Free flying, alone or under shared control, every trial written.

    Parameters
    ----------
    task : Task
    config : StudyConfig
        Gate, controller and model options (``form``, ``basis``, ``online``, ...) and the
        ``seed`` of the trials' starts.
    out : path
        Output folder; trials go to ``out/trials/<participant>/``.
    paradigm : str
        ``"user"`` (the input unchanged) or ``"shared"`` (gated against u*).
    model_file : path, optional
        A LinearModel file for shared control; default the task's heuristic pilot's model
        (:func:`~mpc_koopman.session.models.play_model`).
    participant : str
        Participant ID in the trial files (a safe name).
    record_as : str, optional
        Paradigm the trials are filed under; default ``"user"``, or ``"expert"`` for shared
        control on the pilot's model, ``"general"`` with ``model_file``.
    env : gymnasium.Env, optional
        The system flown; default ``task.make_env()``.
    pace : float
        Frames per second of the flying (``pace_hz`` in the files), > 0.
    log : callable, optional
        As :class:`~mpc_koopman.session.engine.Engine`.

    Raises
    ------
    ArgumentError
        An unknown ``paradigm`` or ``record_as``, ``online`` without shared control, a bad
        participant ID or pace; options the task cannot serve in shared control
        (:meth:`~mpc_koopman.study.StudyConfig.check_task`); a folder under ``out`` it writes
        into that resolves outside ``out`` (a symlink); :func:`play_model`'s errors.
    """

    def __init__(
        self,
        task: Any,
        config: Any,
        out: Path,
        *,
        paradigm: str = "shared",
        model_file: Path | None = None,
        participant: str = "play",
        record_as: str | None = None,
        env: Any = None,
        pace: float = 50.0,
        log: Callable[[str], None] | None = None,
    ) -> None:
        if paradigm not in PARADIGMS:
            raise ArgumentError(f"paradigm must be one of {', '.join(PARADIGMS)}, got "
                                f"{paradigm!r}")
        if record_as is not None and record_as not in RECORD_AS:
            raise ArgumentError(f"record_as must be one of {', '.join(RECORD_AS)}, got "
                                f"{record_as!r}")
        check_name(participant, "participant ID")
        check_scalar(pace, "pace", low=0.0, low_inclusive=False)
        if config.online and paradigm != "shared":
            raise ArgumentError("--online learns the model of shared control: use it with "
                                "--paradigm shared")
        if paradigm == "shared":
            config.check_task(task, synthetic=False)  # as a session, before any model is learnt
        trial_path(out, participant, "paradigm", "user", 0)  # a symlinked folder, up front
        super().__init__(log)
        self.task, self.config, self.out, self.participant = task, config, Path(out), participant
        self.paradigm, self.pace = paradigm, pace
        self.shared: Any = None
        self.extra: dict[str, Any] = {"gate": UserOnly.name, "controller": None, "model": None}
        self.online = None
        if paradigm == "shared":
            model, self.online = play_model(task, config, model_file)
            self.shared, self.extra = shared_control(model, task, config)
        self.record_as = record_as or (
            "user" if self.shared is None else "general" if model_file else "expert"
        )
        self.extra = dict(self.extra, source="play", pace_hz=pace)
        self.env = task.make_env() if env is None else env
        self.max_steps = int(getattr(self.env.unwrapped, "max_steps", 1000))
        self.written: list[Path] = []

    def _next(self) -> int:
        """The first trial number with no file."""
        k = 0
        while trial_path(self.out, self.participant, "paradigm", self.record_as, k).exists():
            k += 1
        return k

    def _save(self, arrays: dict[str, Any]) -> TrialRecord:
        """File a trial under the next free number; learn it when learning while flying."""
        k, pid, paradigm = self._next(), self.participant, self.record_as
        rec = record(arrays, participant=pid, paradigm=paradigm, phase="paradigm", trial=k,
                     seed=trial_seed(self.config.seed, pid, "paradigm", paradigm, k),
                     dt=self.task.dt, extra=self.extra)
        self.written.append(rec.save(trial_path(self.out, pid, "paradigm", paradigm, k)))
        self.log(f"{self.written[-1].name}: {rec.outcome} after {rec.steps} steps")
        if self.online is not None:  # learn the trial, rebuild the controller for the next
            self.online.learn(rec)
            self.shared, described = shared_control(self.online.model, self.task, self.config)
            self.extra = dict(self.extra, **described)
            e = self.online.errors[-1]
            self.log(f"model learnt the trial ({e['n_samples'] + rec.steps} transitions); it "
                     f"had predicted it with errors {_err(e['error_1'])} (1 step), "
                     f"{_err(e['error_50'])} (50 steps), the first model "
                     f"{_err(e['batch_1'])}, {_err(e['batch_50'])}")
        return rec

    def _run(self) -> Generator[Stage, str | None, dict[str, Any]]:
        self.log(f"play: {self.paradigm} ({self.extra['gate']}, {self.extra['controller']}, "
                 f"form {self.config.form}{', learning while flying' if self.online else ''}), "
                 f"filed as {self.record_as}")
        while True:
            k = self._next()
            learnt = f", model learnt {len(self.online.errors)} trials" if self.online else ""
            trial = Trial(
                self.env,
                self.shared,
                seed=trial_seed(self.config.seed, self.participant, "paradigm", self.record_as,
                                k),
                dt=self.task.dt,
                max_steps=self.max_steps,
                header=f"{self.paradigm} control, trial {k + 1}{learnt}",
                restartable=True,
            )
            command = yield trial
            if command == "restart" and not trial.done:  # cut short: no result screen
                if trial.t:
                    self._save(trial.arrays("aborted"))
                continue
            rec = self._save(trial.arrays())
            yield Result(rec.outcome, None, ("restart",))

    def _stopped(self, stage: Stage | None) -> None:
        """A trial with steps flown and not filed yet is filed (as ``"aborted"`` when it
        was still in flight)."""
        if isinstance(stage, Trial) and stage.t:
            self._save(stage.arrays())
