"""The participant's session, apart from any front end: the model a person's session flies
(:mod:`.models`), one trial stepped frame by frame (:mod:`.trial`), and the engines whose
stages a window, a script or a network front end drives (:mod:`.engine`: the study's
protocol with one person; :mod:`.play`: free flying).
"""

from mpc_koopman.session.engine import (
    Done,
    Engine,
    Pause,
    Result,
    StudySession,
    participant_row,
    run_scripted,
)
from mpc_koopman.session.play import PlaySession
from mpc_koopman.session.trial import Frame, Trial

__all__ = [
    "Done",
    "Engine",
    "Frame",
    "Pause",
    "PlaySession",
    "Result",
    "StudySession",
    "Trial",
    "participant_row",
    "run_scripted",
]
