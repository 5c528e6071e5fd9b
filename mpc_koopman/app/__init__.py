"""The participant program: fly a task's system by keyboard or joystick, alone or under
shared control, in real time with pygame, and run the study's protocol with one person.

Modules: :mod:`.inputs` (keyboard ramps, hot-plugged joysticks, remappable bindings),
:mod:`.script` (replay and record input events through the real event queue),
:mod:`.scene` (the scenario's renderer hook), :mod:`.hud` (the panel's layout),
:mod:`.overlay` (inputs display, messages, pause screens), :mod:`.loop` (window, frame clock,
timing, a trial's frames), :mod:`.session` (shows a session engine's stages). What is flown,
in which order, and the trial files are :mod:`mpc_koopman.session`'s, the engine every front
end drives.

The scene is drawn by the scenario itself, straight onto the window, through the renderer
hook its environment exposes (``env.unwrapped.renderer``: ``size(scale)``, ``draw(surface,
scale)``; :mod:`.scene` states the protocol, docs/app.md shows how a scenario adopts it), so
nothing here knows the scenario and no scenario is imported here (only ``mpc_koopman.cli``
looks one up).
"""

import os

# pygame greets on import unless told not to; a library import stays silent
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
