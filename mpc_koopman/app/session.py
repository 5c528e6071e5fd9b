"""The window front end of the session engines: shows each stage, reads the keys.

:func:`drive` runs any :class:`~mpc_koopman.session.engine.Engine` (the study's protocol with
one person, ``mpc-koopman play``'s free flying) in an :class:`~mpc_koopman.app.loop.App`: a
pause as a text screen until Space (or its frames), a trial flown frame by frame
(:func:`~mpc_koopman.app.loop.run_trial`), a result over the scene until its command. What
comes next, the seeds, the files and resuming are the engine's (:mod:`mpc_koopman.session`);
nothing here re-implements a trial. :class:`Session` is the study's protocol in a window.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mpc_koopman.app.loop import App, Stop, run_trial
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.session.engine import (
    Done,
    Engine,
    Pause,
    Result,
    StudySession,
    participant_row,
)
from mpc_koopman.session.trial import Trial

__all__ = ["Session", "drive", "participant_row"]

#: The keys of each command a result waits for, as its hint line says them.
_HINTS = {"continue": "Space: continue", "restart": "R: fly again   Esc: quit"}


def _show_result(app: App, stage: Result) -> str | None:
    hint = "   ".join(_HINTS[c] for c in stage.until)

    def draw() -> None:
        app.draw_scene()
        app.overlay.outcome(app.window, stage.outcome, hint)

    return app.hold(draw, stage.frames, until=stage.until)


def drive(app: App, engine: Engine) -> dict[str, Any]:
    """Run ``engine``'s stages in ``app`` to the end; returns the engine's summary.

    Raises
    ------
    Stop
        The window was closed, Esc pressed or the frame limit reached; the engine was
        stopped first (:meth:`Engine.stop <mpc_koopman.session.engine.Engine.stop>`: it
        files what it keeps of the stage in progress).
    """
    stage = engine.start()
    try:
        while not isinstance(stage, Done):
            if isinstance(stage, Trial):
                command = run_trial(app, stage)
            elif isinstance(stage, Pause):
                lines = stage.lines
                if stage.starts:
                    lines = lines + ["", "Press Space to start.  Esc: stop (resumable)"]
                app.pause(stage.title, lines, stage.frames)
                command = "continue"
            else:
                command = _show_result(app, stage)
            stage = engine.advance(command)
    except Stop:
        engine.stop()
        raise
    return stage.summary


class Session:
    """The study's protocol with one participant, in a window: a
    :class:`~mpc_koopman.session.engine.StudySession` driven by ``app``.

    Parameters
    ----------
    app : App or None
        The window; its environment is flown and its log kept. None: the engine's own
        environment and no log (a check of the arguments).
    task, config, participant, out, models
        As :class:`~mpc_koopman.session.engine.StudySession`.
    **kwargs
        ``training_minutes``, ``pause_frames``, ``result_frames``, ``max_steps``, ``pace``,
        as :class:`~mpc_koopman.session.engine.StudySession`.

    Raises
    ------
    ArgumentError
        As :class:`~mpc_koopman.session.engine.StudySession`.
    """

    def __init__(
        self,
        app: App | None,
        task: Any,
        config: Any,
        participant: str,
        out: Path,
        models: dict[str, Any],
        **kwargs: Any,
    ) -> None:
        self.app = app
        self.engine = StudySession(
            task, config, participant, out, models,
            env=None if app is None else app.env,
            log=None if app is None else app.log,
            **kwargs,
        )

    def log(self, message: str) -> None:
        """Keep ``message`` in the session's log."""
        self.engine.log(message)

    def run(self) -> dict[str, Any]:
        """Run (or resume) the session; returns a summary dict (``participant``, ``order``,
        ``training``).

        Raises
        ------
        ArgumentError
            Made without a window.
        """
        if self.app is None:
            raise ArgumentError("the session has no window to run in (app=None)")
        return drive(self.app, self.engine)
