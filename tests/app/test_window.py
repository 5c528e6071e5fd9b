"""``mpc-koopman play`` in a real X server: Xvfb, the real program in a window, keys sent
through the server (xdotool's XTEST, the way a keyboard's reach a program, not pygame's
queue). The lander answers the main engine, R restarts, Esc quits with the trials written and
the frame-time summary printed; and the X server's copy of the window (read back with
``XGetImage``) is, frame after frame, what the program drew, though most frames send only
what changed. Skipped with the reason when Xvfb or xdotool is missing (``.ci/run`` installs
both with apt-get) or no X server can be started.
"""

import ctypes
import ctypes.util
import os
import re
import select
import shutil
import subprocess
import sys
import time

import numpy as np
import pygame
import pytest

from mpc_koopman.app.overlay import Overlay
from mpc_koopman.study import TrialRecord

MISSING = [tool for tool in ("Xvfb", "xdotool") if shutil.which(tool) is None]
pytestmark = pytest.mark.skipif(
    bool(MISSING),
    reason=f"no {' or '.join(MISSING)} on PATH: the real-display test needs Xvfb and xdotool "
    "(apt-get install xvfb xdotool; .ci/run installs them)",
)

PACE = 20  # frames/s: slow enough that the lander is still in the air when R is pressed
SCALE = 2
GRAVITY = -10.0  # m/s^2


@pytest.fixture(scope="module")
def display():
    """A private Xvfb; it picks a free display number and writes it to a pipe."""
    read, write = os.pipe()
    xvfb = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "2560x1600x24", "-nolisten", "tcp"],
        pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    os.close(write)
    text, end = b"", time.monotonic() + 20.0
    while not text.endswith(b"\n") and select.select(
        [read], [], [], max(0.0, end - time.monotonic())
    )[0]:
        chunk = os.read(read, 16)  # the number, then its newline: close only after both
        if not chunk:
            break
        text += chunk
    os.close(read)
    number = text.decode().strip()
    if not number.isdigit():
        xvfb.kill()
        err = xvfb.communicate()[1].decode(errors="replace").strip().splitlines()[-1:]
        pytest.skip(f"Xvfb did not start: {' '.join(err) or 'no display number in 20 s'}")
    yield f":{number}"
    xvfb.terminate()
    xvfb.wait(timeout=10)


def xdotool(display, *args):
    return subprocess.run(["xdotool", *args], env={**os.environ, "DISPLAY": display},
                          capture_output=True, text=True, timeout=10).stdout.split()


def window_of(display, wm_class, proc, timeout=60.0):
    """The X window id of the program's window, once it is mapped."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        found = xdotool(display, "search", "--onlyvisible", "--class", f"^{wm_class}$")
        if found:
            return found[0]
        if proc.poll() is not None:
            pytest.fail(f"play exited ({proc.returncode}) before its window showed: "
                        f"{proc.communicate()[1][-500:]}")
        time.sleep(0.1)
    proc.kill()
    pytest.fail(f"no window in {timeout:.0f} s")


def test_keys_restart_and_escape_in_a_real_window(display, tmp_path):
    out = tmp_path / "out"
    wm_class = f"mpc-koopman-test-{os.getpid()}"
    env = {**os.environ, "DISPLAY": display, "SDL_VIDEODRIVER": "x11",
           "SDL_AUDIODRIVER": "dummy", "SDL_VIDEO_X11_WMCLASS": wm_class,
           "MPC_KOOPMAN_CACHE": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "mpc_koopman.cli", "play", "--paradigm", "user", "--seed",
           "3", "--pace", str(PACE), "--scale", str(SCALE), "--out", str(out)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        wid = window_of(display, wm_class, proc)
        size = xdotool(display, "getwindowgeometry", "--shell", wid)
        xdotool(display, "windowfocus", wid)
        xdotool(display, "keydown", "Up")  # the main engine, held 1 s
        time.sleep(1.0)
        xdotool(display, "keyup", "Up")
        time.sleep(0.2)
        xdotool(display, "key", "r")  # a new trial
        time.sleep(1.0)
        xdotool(display, "key", "Escape")
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr
    assert re.search(r"^2 trial\(s\) under ", stdout, re.M), stdout
    assert re.search(r"frame work over \d+ frames: median [\d.]+ ms, p99 [\d.]+ ms, max [\d.]+ "
                     r"ms, budget 50 ms \(\d+ over\); median/p99 ms by stage: input .* draw ",
                     stdout), stdout

    # The window is the scene and the panel at --scale 2.
    pygame.font.init()
    panel = Overlay((600 * SCALE, 400 * SCALE), ("u_main", "u_rot"), SCALE).height
    assert f"WIDTH={600 * SCALE}" in size and f"HEIGHT={400 * SCALE + panel}" in size, size

    first, second = (TrialRecord.load(p) for p in sorted((out / "trials").rglob("*.npz")))
    # R cut the first trial short; Esc the second. Both are on disk.
    assert first.outcome == second.outcome == "aborted"
    assert first.trial == 0 and second.trial == 1 and first.seed != second.seed
    # The held key ramped the main engine to full; the lander climbed against gravity there
    # (free fall is -10 m/s^2), and fell freely where no key was held.
    main = first.U_applied[:, 0]
    accel = np.diff(first.X[:, 4]) / first.dt
    full, idle = main == 1.0, main == 0.0
    assert full.sum() >= 5, main
    assert accel[full].mean() > 0.0, accel[full]
    if idle.any():
        np.testing.assert_allclose(accel[idle].mean(), GRAVITY, atol=0.5)
    # The second trial started afresh from the top of the screen, no key held.
    assert second.X[0, 1] > 12.0 and second.steps > 0
    assert (second.U_user == 0.0).all()


# -- what the X server shows is what the program drew -----------------------------------------
class _XImage(ctypes.Structure):
    """The head of Xlib's XImage, up to the colour masks."""

    _fields_ = [(name, ctypes.c_int) for name in ("width", "height", "xoffset", "format")]
    _fields_ += [("data", ctypes.c_void_p)]
    _fields_ += [(name, ctypes.c_int) for name in (
        "byte_order", "bitmap_unit", "bitmap_bit_order", "bitmap_pad", "depth",
        "bytes_per_line", "bits_per_pixel")]
    _fields_ += [(name, ctypes.c_ulong) for name in ("red_mask", "green_mask", "blue_mask")]


def x_window_pixels(window, width, height):
    """``(height, width, 3)`` uint8: the window's pixels as the X server of ``$DISPLAY`` has
    them, over a connection of its own (ZPixmap, 24-bit colour in 32-bit pixels)."""
    x11 = ctypes.CDLL(ctypes.util.find_library("X11"))
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XGetImage.restype = ctypes.POINTER(_XImage)
    x11.XGetImage.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_int,
                              ctypes.c_uint, ctypes.c_uint, ctypes.c_ulong, ctypes.c_int]
    x11.XDestroyImage.argtypes = [ctypes.POINTER(_XImage)]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    dpy = x11.XOpenDisplay(None)
    try:
        img = x11.XGetImage(dpy, window, 0, 0, width, height, 0xFFFFFFFF, 2)  # ZPixmap
        head = img.contents
        assert head.bits_per_pixel == 32 and head.red_mask == 0xFF0000, "not 24-bit in 32"
        raw = ctypes.string_at(head.data, head.bytes_per_line * height)
        x11.XDestroyImage(img)
    finally:
        x11.XCloseDisplay(dpy)
    rows = np.frombuffer(raw, np.uint8).reshape(height, -1)[:, : 4 * width]
    return rows.reshape(height, width, 4)[..., 2::-1]  # B, G, R, pad in memory -> R, G, B


def probe():
    """Fly frames in a real window (run on the test's display by the test below): after
    each, the X server's copy must equal the program's, partial frames, a full frame with
    the outcome over the scene, and the partial frames after it alike; exit 1 otherwise."""
    from mpc_koopman.app.inputs import InputConfig, UserInput
    from mpc_koopman.app.loop import App
    from scenarios.lunar_lander import make_task

    task = make_task()
    pygame.init()
    env = task.make_env(render_mode="rgb_array")
    app = App(env, UserInput(InputConfig.load(None, 2), 50.0), task.input_names, pace=None,
              scale=1.5)
    window = pygame.display.get_wm_info()["window"]
    w, h = app.window.get_size()
    env.reset(seed=2)
    compared = 0

    def frame(k, outcome=False):
        nonlocal compared
        u = np.array([1.0 if k % 20 < 12 else 0.0, 0.9 if k % 30 < 10 else -0.9])
        _, _, terminated, truncated, _ = env.step(u)
        if terminated or truncated:
            env.reset(seed=k)
        app.draw_scene()
        if outcome:
            app.overlay.outcome(app.window, "crash", "R: fly again   Esc: quit")
        else:
            app.overlay.panel(app.window, u_user=u, u_opt=-u, u_applied=u * (k % 2),
                              decisions=("passed", "blocked"), header=f"probe, frame {k}",
                              timer=k * task.dt)
        app.show(partial=not outcome)
        drawn = pygame.surfarray.array3d(app.window).swapaxes(0, 1)
        shown = x_window_pixels(window, w, h)
        bad = int((drawn != shown).any(axis=2).sum())
        if bad:
            print(f"frame {k}: {bad} px of the X server's window differ from the program's")
            sys.exit(1)
        compared += 1

    for k in range(90):
        frame(k, outcome=k in (40, 41))
    app.close()
    print(f"ok: {compared} frames, the X server's window equal to the program's")


def test_the_display_shows_what_was_drawn(display):
    env = {**os.environ, "DISPLAY": display, "SDL_VIDEODRIVER": "x11",
           "SDL_AUDIODRIVER": "dummy"}
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    run = subprocess.run([sys.executable, "-c", "from tests.app.test_window import probe; probe()"],
                         env=env, cwd=root, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "ok: 90 frames" in run.stdout, run.stdout + run.stderr[-800:]
