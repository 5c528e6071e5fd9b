"""The real-time loop: one physics step per frame, the frame's work timed.

Per frame: read the events (a replayed script's first), the user's input, the shared-control
step, one environment step, and the drawing: the scenario's renderer draws the scene straight
onto the window's top (the hook of :mod:`mpc_koopman.app.scene`: ``renderer.draw(surface,
scale)``, no array on the way), the overlay draws the inputs panel under it, and the window is
shown; then wait for the frame's slot at the pace asked for (50 Hz: real time for the
lander's 0.02 s step; the paper's 10 Hz: 0.2x). The work is timed with ``time.perf_counter``
per stage and summarised (median, 99th percentile, max, frames over budget) in the log.

The window's pixels go to the display the plain way: SDL's default on X11 would route every
frame through an OpenGL texture (``SDL_FRAMEBUFFER_ACCELERATION``), which under a software GL
(a virtual or remote display) costs milliseconds per frame; the App asks for SDL's own
framebuffer unless the environment variable is set. Every frame shown is timed, the
result and pause screens too (stages ``input`` and ``draw``).

Before the first frame the objects made so far (modules, models, controllers) are moved out
of the garbage collector's sight (:func:`gc.freeze`), so that a full collection during a
trial walks only what the trial allocates, not the whole program (a collection of it all
would take longer than a frame; docs/app.md). :meth:`App.close` gives them back.
"""

from __future__ import annotations

import gc
import os
import time
from collections.abc import Callable, Sequence
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pygame

from mpc_koopman.app.overlay import Overlay
from mpc_koopman.app.scene import scene_renderer
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_scalar
from mpc_koopman.session.trial import Trial

if TYPE_CHECKING:  # (annotations only: the loop takes any input and script objects)
    from mpc_koopman.app.inputs import UserInput
    from mpc_koopman.app.script import Recorder, Script

__all__ = ["App", "Stop", "FrameTimer", "fly", "run_trial"]

STAGES = ("input", "control", "physics", "draw")
#: The slowest pace an App keeps, frames per second.
PACE_MIN = 1.0
#: The range of ``scale``: the window at 1x to 4x its default size.
SCALE_RANGE = (1.0, 4.0)


class Stop(Exception):
    """The program is to stop: the window was closed, Esc pressed or the frame limit reached.

    Attributes
    ----------
    reason : str
        ``"quit"`` or ``"frames"``.
    partial : dict or None
        Raised in a trial: the arrays of the steps flown (:func:`run_trial`).
    """

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason
        self.partial: dict[str, Any] | None = None


class FrameTimer:
    """Durations (s) of each stage of each frame's work."""

    def __init__(self) -> None:
        self.rows: list[list[float]] = []
        self._row: list[float] | None = None
        self._t = 0.0

    def start(self) -> None:
        self._row, self._t = [0.0] * len(STAGES), time.perf_counter()

    def mark(self, stage: str) -> None:
        """End ``stage`` (one of :data:`STAGES`) now."""
        t = time.perf_counter()
        assert self._row is not None, "mark() before start()"
        self._row[STAGES.index(stage)] += t - self._t
        self._t = t

    def stop(self) -> None:
        if self._row is not None:
            self.rows.append(self._row)
        self._row = None

    def summary(self, budget: float) -> dict[str, Any] | None:
        """Median, p99 and max of the frame's work and per stage, in ms, and frames over
        ``budget`` (s); None before any frame."""
        if not self.rows:
            return None
        a = np.array(self.rows) * 1e3
        total = a.sum(axis=1)
        out = {
            "frames": len(a),
            "budget_ms": budget * 1e3,
            "median_ms": float(np.median(total)),
            "p99_ms": float(np.percentile(total, 99)),
            "max_ms": float(total.max()),
            "over_budget": int((total > budget * 1e3).sum()),
        }
        for i, s in enumerate(STAGES):
            out[f"{s}_median_ms"] = float(np.median(a[:, i]))
            out[f"{s}_p99_ms"] = float(np.percentile(a[:, i], 99))
        return out


class App:
    """The window, the inputs, the overlay, the script and the frame clock of a run.

    Parameters
    ----------
    env : gymnasium.Env
        Made with a render mode; its scene is drawn through the scenario's renderer hook
        (:func:`~mpc_koopman.app.scene.scene_renderer`; without one, from ``render()``'s
        arrays, which needs ``"rgb_array"``).
    user_input : UserInput
    input_names : sequence of str
        Labels of the input dimensions.
    pace : float or None
        Frames per second to keep, at least :data:`PACE_MIN`; None runs as fast as it can
        (headless runs).
    frames : int, optional
        Stop (:class:`Stop` ``"frames"``) after this many frames (>= 0).
    script : Script, optional
        Events to replay through the queue.
    recorder : Recorder, optional
        Keeps the input events (to replay them later).
    log : path, optional
        Text log, appended.
    caption : str
    scale : float
        Size of the window (scene and panel) over the default, in :data:`SCALE_RANGE`; the
        physics is the same at every scale.

    Raises
    ------
    ArgumentError
        ``pace``, ``frames`` or ``scale`` of the wrong type or out of range; an environment
        the program cannot draw.
    """

    def __init__(
        self,
        env: Any,
        user_input: UserInput,
        input_names: Sequence[str],
        *,
        pace: float | None = 50.0,
        frames: int | None = None,
        script: Script | None = None,
        recorder: Recorder | None = None,
        log: Path | None = None,
        caption: str = "mpc-koopman",
        scale: float = 1.0,
    ) -> None:
        if pace is not None:
            check_scalar(pace, "pace", low=PACE_MIN)
        if frames is not None:
            check_scalar(frames, "frames", low=0, integer=True)
        self.scale = float(check_scalar(scale, "scale", low=SCALE_RANGE[0], high=SCALE_RANGE[1]))
        self.env, self.inputs, self.pace = env, user_input, pace
        self.frame_limit, self.script, self.recorder, self.log_path = frames, script, recorder, log
        self.renderer = scene_renderer(env)
        env.reset(seed=0)
        w, h = self.renderer.size(self.scale)
        self.overlay = Overlay((w, h), input_names, self.scale)
        os.environ.setdefault("SDL_FRAMEBUFFER_ACCELERATION", "0")  # see the module docstring
        pygame.display.init()
        pygame.joystick.init()  # connected devices arrive as JOYDEVICEADDED events
        self.window = pygame.display.set_mode((w, h + self.overlay.height))
        pygame.display.set_caption(caption)
        # the scene draws onto the window
        self.scene: pygame.Surface | None = self.window.subsurface((0, 0, w, h))
        self.timer = FrameTimer()
        self.frame = 0
        self.budget = 1.0 / (pace or 50.0)
        self._next: float | None = None
        self._posted: int | None = None
        self._changed = None  # the renderer's changed rects of the frame drawn, or None
        self._partial = False  # the screen shows a scene-and-panel frame of draw_scene()
        gc.collect()
        gc.freeze()

    # -- frames ----------------------------------------------------------------------------
    def events(self, trial_frame: int | None = None) -> set[str]:
        """This frame's events: replayed ones posted first; the inputs see every event.

        Returns
        -------
        set of str
            Commands pressed: ``"restart"`` (R), ``"continue"`` (Space, Enter).

        Raises
        ------
        Stop
            Window closed, Esc, or the frame limit.
        """
        if self.frame_limit is not None and self.frame >= self.frame_limit:
            raise Stop("frames")
        if self.script is not None:
            # A frame that ends without being shown (R) is read again: post its events once.
            frame = self.frame if self.frame != self._posted else None
            self.script.post(frame, trial_frame)
            self._posted = self.frame
        commands = set()
        for ev in pygame.event.get():
            if ev.type == pygame.QUIT:
                raise Stop("quit")
            if ev.type == pygame.WINDOWEXPOSED:  # the display lost the window's pixels
                self._partial = False
            if ev.type == pygame.KEYDOWN:
                if ev.key == pygame.K_ESCAPE:
                    raise Stop("quit")
                if ev.key == pygame.K_r:
                    commands.add("restart")
                elif ev.key in (pygame.K_SPACE, pygame.K_RETURN, pygame.K_KP_ENTER):
                    commands.add("continue")
            if self.recorder is not None:
                self.recorder.add(self.frame, ev)
            self.inputs.handle(ev)
        return commands

    def draw_scene(self) -> None:
        """Draw the environment's scene onto the window's top, at the App's scale."""
        self._changed = self.renderer.draw(self.scene, self.scale)

    def show(self, partial: bool = False) -> None:
        """Put the frame drawn on the window on the screen.

        Parameters
        ----------
        partial : bool
            The frame is the scene (:meth:`draw_scene`) and the panel, nothing else. When the
            screen shows such a frame already, only the parts of the scene the renderer says
            changed and the panel are sent to the display; else the whole window.
        """
        changed = self._changed if partial and self._partial else None
        if changed is None:
            pygame.display.flip()
        else:
            pygame.display.update([*changed, self.overlay.layout.panel])
        self._partial, self._changed = partial, None
        self.frame += 1

    def wait(self) -> None:
        """Sleep until the next frame's slot at ``pace`` (at once without a pace).

        A plain sleep, no spinning: a process that spins looks busy to the scheduler, which
        then wakes it late from the display's round trip inside the next frame (docs/app.md
        has the figures). The sleep ends a fraction of a millisecond late; the slots do not
        drift.
        """
        if self.pace is None:
            return
        now = time.perf_counter()
        if self._next is None or now - self._next > self.budget:
            self._next = now  # late by a whole frame (or first frame): do not catch up
        self._next += self.budget
        delay = self._next - time.perf_counter()
        if delay > 0:
            time.sleep(delay)

    def hold(self, draw: Callable[[], None], frames: int | None = None,
             until: Sequence[str] = ("continue",)) -> str | None:
        """Repeat ``draw()`` frame after frame until a command in ``until`` (returned) or,
        with ``frames``, after that many frames (returns None)."""
        k = 0
        while frames is None or k < frames:
            self.timer.start()
            commands = self.events()
            hit = commands.intersection(until)
            if hit:
                return hit.pop()
            self.timer.mark("input")
            draw()
            self.show()
            self.timer.mark("draw")
            self.timer.stop()
            self.wait()
            k += 1
        return None

    def pause(self, title: str, lines: list[str], frames: int | None = None) -> None:
        """A text screen until Space/Enter (or ``frames`` frames)."""
        self.hold(lambda: self.overlay.screen(self.window, title, lines), frames)

    # -- log -------------------------------------------------------------------------------
    def log(self, message: str) -> None:
        """Append a time-stamped line to the log (if any)."""
        if self.log_path is None:
            return
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "a", encoding="utf-8") as fh:
            fh.write(f"{datetime.now().isoformat(timespec='seconds')} {message}\n")

    def timing_line(self) -> str | None:
        """One line on the frame work (median, p99) against the budget, or None."""
        s = self.timer.summary(self.budget)
        if s is None:
            return None
        stages = ", ".join(f"{k} {s[k + '_median_ms']:.2f}/{s[k + '_p99_ms']:.2f}" for k in STAGES)
        return (
            f"frame work over {s['frames']} frames: median {s['median_ms']:.2f} ms, "
            f"p99 {s['p99_ms']:.2f} ms, max {s['max_ms']:.2f} ms, budget "
            f"{s['budget_ms']:.0f} ms ({s['over_budget']} over); median/p99 ms by stage: "
            f"{stages}"
        )

    def screenshot(self, path: str | Path) -> None:
        """Save the last frame shown as PNG at ``path`` (a file name ending in ``.png``; its
        folder is made if missing).

        Raises
        ------
        ArgumentError
            ``"<path>: ..."``: not a ``.png`` name, a folder, or not writable (the reason).
        """
        path = Path(path)
        if path.is_dir():
            raise ArgumentError(
                f"{path}: is a folder; the screenshot needs a file name ending in .png"
            )
        if path.suffix.lower() != ".png":
            raise ArgumentError(f"{path}: the screenshot is a PNG file; give a name ending in .png")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            pygame.image.save(self.window, str(path))
        except (OSError, pygame.error) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
            raise ArgumentError(f"{path}: cannot write the screenshot: {reason}") from exc

    def close(self) -> None:
        self.scene = None  # a subsurface of the window, which goes with the display
        pygame.display.quit()
        gc.unfreeze()


def _decisions(trial: Trial) -> tuple[str, ...] | None:
    """The gate's decision per input for the panel, as the gate gave it in the trial's last
    step (:attr:`SharedController.decision
    <mpc_koopman.shared.controller.SharedController.decision>`); None without one."""
    return None if trial.shared is None else trial.shared.decision


def run_trial(app: App, trial: Trial) -> str | None:
    """Fly ``trial`` in real time with the person at the controls, one frame per step.

    Each frame reads the events and the user's input, steps the trial
    (:meth:`Trial.step <mpc_koopman.session.trial.Trial.step>`: the shared-control step and
    the physics), draws the scene and the panel and waits for the next frame's slot.

    Returns
    -------
    str or None
        ``"restart"`` when R cut a restartable trial short, None when it ended.

    Raises
    ------
    Stop
        The run is to stop; ``.partial`` holds the arrays of the steps flown (outcome
        ``"aborted"``).
    """
    timer = app.timer
    app.inputs.reset()
    while not trial.done:
        timer.start()
        try:
            commands = app.events(trial_frame=trial.t)
        except Stop as stop:
            stop.partial = trial.arrays("aborted")
            raise
        if trial.restartable and "restart" in commands:
            return "restart"
        u_user = app.inputs.read()
        nonfinite = app.inputs.nonfinite
        timer.mark("input")
        frame = trial.step(u_user, nonfinite=nonfinite, mark=timer.mark)
        app.draw_scene()
        app.overlay.panel(
            app.window,
            u_user=frame.u_user,
            u_opt=frame.u_opt,
            u_applied=frame.u_applied,
            decisions=_decisions(trial),
            header=trial.header,
            timer=frame.t * trial.dt,
        )
        app.show(partial=True)
        timer.mark("draw")
        timer.stop()
        app.wait()
    return None


def fly(app: App, shared: Any, *, seed: int, dt: float, header: str, max_steps: int,
        restart: bool = False) -> dict[str, Any]:
    """Fly one trial in real time with the person at the controls (:func:`run_trial` of a
    new :class:`~mpc_koopman.session.trial.Trial`).

    Parameters
    ----------
    app : App
    shared : SharedController or None
        None: the user's input goes to the system unchanged.
    seed : int
        Environment reset seed.
    dt : float
        Seconds per step (the trial timer).
    header : str
        Paradigm and trial label for the panel.
    max_steps : int
        Longest trial, steps.
    restart : bool
        R ends the trial early with outcome ``"restart"``.

    Returns
    -------
    dict
        :meth:`Trial.arrays <mpc_koopman.session.trial.Trial.arrays>`: ``X`` (T+1, nx),
        ``U_user``, ``U_opt`` (NaN without shared control), ``U_applied`` (T, nu),
        ``outcome``, ``device_nonfinite_steps`` (steps whose user input held a stick reading
        that was not finite, read as 0).

    Raises
    ------
    Stop
        As :func:`run_trial`.
    """
    trial = Trial(app.env, shared, seed=seed, dt=dt, max_steps=max_steps, header=header,
                  restartable=restart)
    if run_trial(app, trial) == "restart":
        return trial.arrays("restart")
    return trial.arrays()
