"""The protocol with one person, in the synthetic study's files.

Training until ``streak`` successes in a row or ``training_minutes`` of flying, then
``observed`` trials whose data train the Individual model, then the four paradigms of
``trials`` trials each in the participant's Latin-square order, a pause screen before each
stage saying what comes next. Trial files, seeds and ``extra`` follow
:mod:`mpc_koopman.study.runner` (``trial_path``, ``trial_seed``), so ``mpc-koopman report``
reads people and synthetic pilots alike. Every trial is written atomically when it ends;
a session started again skips the trials on disk and continues where it stopped.
"""

import re
from dataclasses import dataclass
from pathlib import Path

from mpc_koopman.app.loop import fly
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_name, check_scalar
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.rollout import trial_path
from mpc_koopman.study import (
    fit_group_model,
    load_or_fly,
    paradigm_order,
    record,
    shared_control,
    trial_seed,
)

__all__ = ["Session", "participant_row"]

_WHAT = {
    "user": "on your own (no assistance)",
    "individual": "with assistance",
    "general": "with assistance",
    "expert": "with assistance",
}


def participant_row(participant):
    """The Latin-square row of a participant ID: its number minus one (``"P01"`` -> 0), so
    people numbered like the synthetic population fly the same orders."""
    check_name(participant, "participant ID")
    digits = re.findall(r"\d+", participant)
    if not digits or int(digits[-1]) < 1:
        raise ArgumentError(
            f"participant ID must hold a number from 1 (P01, 7, ...), got {participant!r}"
        )
    return int(digits[-1]) - 1


@dataclass
class Session:
    """One participant's session.

    Attributes
    ----------
    app : App
    task : Task
    config : StudyConfig
        ``trials``, ``observed``, ``streak``, ``seed``, gate and controller options.
    participant : str
    out : Path
    models : dict
        ``"general"`` and ``"expert"`` LinearModels.
    training_minutes : float
        Flying time that ends training (trial steps at the pace; pauses do not count), >= 0.
    pause_frames, result_frames : int or None
        Frames a pause screen / a trial's result stays up (>= 0); None waits for Space or
        Enter.
    max_steps : int
        Longest trial, steps (>= 1).
    pace : float
        Frames per second of the flying (the training clock), > 0.

    Raises
    ------
    ArgumentError
        A participant ID that is not a safe name with a number, or a field above of the
        wrong type or out of range.
    """

    app: object
    task: object
    config: object
    participant: str
    out: Path
    models: dict
    training_minutes: float = 15.0
    pause_frames: int | None = None
    result_frames: int | None = 75
    max_steps: int = 1000
    pace: float = 50.0

    def __post_init__(self):
        participant_row(self.participant)  # a safe name (it becomes a folder) with a number
        check_scalar(self.training_minutes, "training_minutes", low=0.0)
        check_scalar(self.max_steps, "max_steps", low=1, integer=True)
        check_scalar(self.pace, "pace", low=0.0, low_inclusive=False)
        for name in ("pause_frames", "result_frames"):
            if getattr(self, name) is not None:
                check_scalar(getattr(self, name), name, low=0, integer=True)

    def log(self, msg):
        self.app.log(f"[{self.participant}] {msg}")

    def _trial(self, phase, paradigm, k, shared, header, extra):
        """Load trial ``k`` of the block from disk, or fly and write it."""
        pid, cfg, task = self.participant, self.config, self.task
        seed = trial_seed(cfg.seed, pid, phase, paradigm, k)
        path = trial_path(self.out, pid, phase, paradigm, k)
        fresh = not path.exists()

        def run():
            arrays = fly(
                self.app, shared, seed=seed, dt=task.dt, header=header, max_steps=self.max_steps
            )
            return record(
                arrays,
                participant=pid,
                paradigm=paradigm,
                phase=phase,
                trial=k,
                seed=seed,
                dt=task.dt,
                extra=extra,
            )

        meta = {"participant": pid, "paradigm": paradigm, "phase": phase, "trial": k}
        rec = load_or_fly(path, run, seed, dict(meta, dt=task.dt, extra=extra))
        if fresh:
            self.log(f"{path.name}: {rec.outcome} after {rec.steps} steps")
            self.app.hold(
                lambda: self.app.overlay.outcome(self.app.window, rec.outcome, "Space: continue"),
                self.result_frames,
            )
        return rec

    def _pause(self, title, lines, paths):
        """A pause screen, unless every trial of the stage it announces is on disk."""
        if not all(p.exists() for p in paths):
            self.app.pause(
                title,
                lines + ["", "Press Space to start.  Esc: stop (resumable)"],
                self.pause_frames,
            )

    def run(self):
        """Run (or resume) the session; returns a summary dict."""
        pid, cfg, out = self.participant, self.config, self.out
        order = paradigm_order(participant_row(pid))
        self.log(f"session: order {order}, pace {self.pace} Hz")
        budget_s = self.training_minutes * 60.0
        self._pause(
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
            rec = self._trial(
                "training",
                "none",
                n,
                None,
                f"Training, trial {n + 1}",
                {"practice": n, "group": "individual", "pace_hz": self.pace},
            )
            streak = streak + 1 if rec.success else 0
            flown += rec.steps / rec.extra.get("pace_hz", self.pace)  # as it was flown
            n += 1
        self.log(f"training: {n} trials, {flown / 60:.1f} min flown, streak {streak}")
        observed = [trial_path(out, pid, "observation", "none", k) for k in range(cfg.observed)]
        self._pause(
            "Training complete",
            [
                f"Next: {cfg.observed} trials on your own.",
                "They are recorded to learn a model of how you fly.",
            ],
            observed,
        )
        for k in range(cfg.observed):
            self._trial(
                "observation",
                "none",
                k,
                None,
                f"Recorded, trial {k + 1}/{cfg.observed}",
                {"practice": n + k, "group": "individual", "pace_hz": self.pace},
            )
        model_path = out / "models" / f"{pid}.npz"
        if model_path.exists():
            individual = LinearModel.load(model_path)
        else:
            individual = fit_group_model(observed, self.task, cfg)
            individual.save(model_path)
        models = dict(self.models, individual=individual)
        practice0 = n + cfg.observed
        for pos, paradigm in enumerate(order):
            paths = [trial_path(out, pid, "paradigm", paradigm, k) for k in range(cfg.trials)]
            self._pause(
                f"Block {pos + 1} of {len(order)}",
                [f"Next: {cfg.trials} trials {_WHAT[paradigm]}."],
                paths,
            )
            shared, extra = None, {"gate": "user-only", "controller": None, "model": None}
            if paradigm != "user":
                shared, extra = shared_control(models[paradigm], self.task, cfg)
            extra.update(position=pos, group="individual", pace_hz=self.pace)
            self.log(f"block {pos + 1}: {paradigm}")
            for k in range(cfg.trials):
                self._trial(
                    "paradigm",
                    paradigm,
                    k,
                    shared,
                    f"Block {pos + 1}/{len(order)}, trial {k + 1}/{cfg.trials}",
                    dict(extra, practice=practice0 + pos * cfg.trials + k),
                )
        self.log("session complete")
        self.app.pause("Session complete", ["Thank you!"], self.pause_frames)
        return {"participant": pid, "order": order, "training": n}
