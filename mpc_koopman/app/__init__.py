"""The participant program: fly a task's system by keyboard or joystick, alone or under
shared control, in real time with pygame, and run the study's protocol with one person.

Modules: :mod:`.inputs` (keyboard ramps, hot-plugged joysticks, remappable bindings),
:mod:`.script` (replay and record input events through the real event queue),
:mod:`.overlay` (inputs display, messages, pause screens), :mod:`.loop` (window, frame clock,
timing, one trial), :mod:`.session` (the protocol), :mod:`.pilot_model` (a cached model from
the task's heuristic pilot). The scene comes from the scenario's own renderer
(``task.make_env(render_mode="rgb_array")``), so nothing here knows the scenario.
"""

import os

# pygame greets on import unless told not to; a library import stays silent
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
