"""One trial's record and its file: what a study (synthetic or with a person) writes.

File format (``.npz``, version 1)
---------------------------------
Arrays ``X`` (T+1, nx) states, ``U_user`` (T, nu) the user's inputs, ``U_opt`` (T, nu) the
optimal inputs (NaN where none was computed, e.g. User Control), ``U_applied`` (T, nu) the
inputs sent to the system; ``meta``, a 0-d string holding JSON: ``format``
(``"mpc-koopman/trial"``), ``version`` (1), ``participant``, ``paradigm`` (``"user"``,
``"individual"``, ``"general"``, ``"expert"``, or ``"none"`` in training and observation),
``phase`` (``"training"``, ``"observation"``, ``"paradigm"``), ``trial`` (index within its
block), ``seed``, ``outcome``, ``dt`` and ``extra`` (gate, controller, model digest, practice
index, ...). Files are written atomically (whole or not at all).
"""

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._validation import check_name, check_scalar
from ..errors import ArgumentError, ModelFileError
from ..io import read_archive, write_bytes_atomic

__all__ = ["TrialRecord", "trial_path", "PHASES", "PARADIGMS", "FORMAT", "FORMAT_VERSION"]

FORMAT = "mpc-koopman/trial"
FORMAT_VERSION = 1
PHASES = ("training", "observation", "paradigm")
PARADIGMS = ("user", "individual", "general", "expert")


def trial_path(out, participant, phase, paradigm, trial):
    """Where a trial's file lives: ``out/trials/<participant>/<phase>-<paradigm>-<trial>.npz``.

    Always inside ``out``: ``participant`` must be a safe name
    (:func:`~mpc_koopman._validation.check_name`), ``phase`` one of :data:`PHASES`,
    ``paradigm`` one of :data:`PARADIGMS` or ``"none"``, ``trial`` an integer >= 0; anything
    else raises :class:`~mpc_koopman.errors.ArgumentError`.
    """
    check_name(participant, "participant")
    if phase not in PHASES:
        raise ArgumentError(f"phase must be one of {PHASES}, got {phase!r}")
    if paradigm not in (*PARADIGMS, "none"):
        raise ArgumentError(f"paradigm must be one of {(*PARADIGMS, 'none')}, got {paradigm!r}")
    check_scalar(trial, "trial", low=0, integer=True)
    return Path(out) / "trials" / participant / f"{phase}-{paradigm}-{trial:03d}.npz"


@dataclass(eq=False)
class TrialRecord:
    """The data of one trial.

    Attributes
    ----------
    participant, paradigm, phase : str
    trial : int
        Index within its block (phase and paradigm).
    seed : int
        The seed the environment was reset with.
    X : ndarray, (T+1, nx)
    U_user, U_opt, U_applied : ndarray, (T, nu)
    outcome : str
        ``"success"``, ``"crash"``, ``"out_of_bounds"``, ``"timeout"`` or ``"aborted"``.
    dt : float
        Seconds per step.
    extra : dict
    """

    participant: str
    paradigm: str
    phase: str
    trial: int
    seed: int
    X: np.ndarray
    U_user: np.ndarray
    U_opt: np.ndarray
    U_applied: np.ndarray
    outcome: str
    dt: float
    extra: dict = field(default_factory=dict)

    @property
    def steps(self):
        return len(self.U_applied)

    @property
    def success(self):
        return self.outcome == "success"

    def meta(self):
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "participant": self.participant,
            "paradigm": self.paradigm,
            "phase": self.phase,
            "trial": int(self.trial),
            "seed": int(self.seed),
            "outcome": self.outcome,
            "dt": float(self.dt),
            "extra": self.extra,
        }

    def save(self, path):
        """Write the record atomically to ``path``; returns the path.

        Not fsynced: a file lost to a power cut is flown again on resume (a damaged one is
        detected on load), and a study writes hundreds of them.
        """
        buf = io.BytesIO()  # built in memory and written at once: cheaper than zip writes
        np.savez(
            buf,
            X=self.X,
            U_user=self.U_user,
            U_opt=self.U_opt,
            U_applied=self.U_applied,
            meta=np.array(json.dumps(self.meta())),
        )
        write_bytes_atomic(path, buf.getbuffer(), durable=False)
        return Path(path)

    @classmethod
    def load(cls, path):
        """Read a trial file; a damaged or foreign file raises :class:`ModelFileError`."""
        arrays, meta = read_archive(
            path,
            FORMAT,
            FORMAT_VERSION,
            ("X", "U_user", "U_opt", "U_applied"),
            ("participant", "paradigm", "phase", "trial", "seed", "outcome", "dt"),
            "trial file",
        )
        T = len(arrays["U_applied"])
        X, nu = arrays["X"], arrays["U_applied"].shape[-1]
        if (
            X.ndim != 2
            or len(X) != T + 1
            or any(arrays[k].shape != (T, nu) for k in ("U_user", "U_opt", "U_applied"))
        ):
            raise ModelFileError(
                f"{path}: array shapes disagree (X must be (T+1, nx), the inputs (T, nu)), got "
                + ", ".join(f"{k} {v.shape}" for k, v in arrays.items())
            )
        return cls(
            participant=meta["participant"],
            paradigm=meta["paradigm"],
            phase=meta["phase"],
            trial=meta["trial"],
            seed=meta["seed"],
            outcome=meta["outcome"],
            dt=meta["dt"],
            extra=meta.get("extra") or {},
            **arrays,
        )
