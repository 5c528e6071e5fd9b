"""What the participant sees besides the scene: the inputs per axis, the paradigm, the trial
timer, the trial's outcome, and the pause screens between blocks.

Inputs display, one group of three bars per input dimension, each drawn from the centre
(0) towards -1 (left) or +1 (right): the user's input (white), the optimal input u* (gray;
absent without shared control), and the applied input (green where the gate passed the
user's input, red where it blocked it).
"""

import pygame

__all__ = ["Overlay", "PANEL_H", "USER", "OPTIMAL", "PASSED", "BLOCKED"]

PANEL_H = 112  # px below the scene
BG = (24, 24, 28)
TEXT = (235, 235, 235)
DIM = (150, 150, 160)
USER = (235, 235, 235)
OPTIMAL = (140, 140, 140)
PASSED = (40, 200, 60)
BLOCKED = (220, 45, 45)
TRACK = (60, 60, 70)
_BAR_H, _ROW, _LABEL_W = 7, 9, 130
_MESSAGES = {
    "success": ("SUCCESS", PASSED),
    "crash": ("CRASH", BLOCKED),
    "out_of_bounds": ("OUT OF BOUNDS", BLOCKED),
    "timeout": ("TIME OUT", BLOCKED),
    "aborted": ("STOPPED", DIM),
}


class Overlay:
    """Draws the panel, the messages and the pause screens onto a window surface.

    Parameters
    ----------
    scene_size : tuple of int
        (width, height) px of the scene drawn above the panel.
    input_names : sequence of str
        One label per input dimension.
    """

    def __init__(self, scene_size, input_names):
        pygame.font.init()
        self.w, self.h = scene_size
        self.names = list(input_names)
        self.small = pygame.font.Font(None, 20)
        self.big = pygame.font.Font(None, 56)
        self._cache = {}

    def _text(self, font, text, colour):
        key = (id(font), text, colour)
        surf = self._cache.get(key)
        if surf is None:
            if len(self._cache) > 512:  # the timer makes new strings every frame
                self._cache.clear()
            surf = self._cache[key] = font.render(text, True, colour)
        return surf

    def _bar(self, surf, x0, half, y, value, colour):
        pygame.draw.rect(surf, TRACK, (x0 - half, y, 2 * half, _BAR_H))
        if value is None:
            return
        v = max(-1.0, min(1.0, float(value)))
        length = int(round(abs(v) * half))
        left = x0 - length if v < 0 else x0
        pygame.draw.rect(surf, colour, (left, y, max(length, 1), _BAR_H))

    def panel(self, surf, *, u_user, u_opt, u_applied, passed, header, timer):
        """Draw the inputs panel under the scene.

        Parameters
        ----------
        surf : pygame.Surface
            The window, the scene at its top.
        u_user, u_applied : array_like, (nu,)
        u_opt : array_like (nu,) or None
            None without shared control (no gray bar).
        passed : array_like of bool (nu,) or None
            Per input, whether the gate passed the user's input (None: all passed).
        header : str
            Paradigm and trial, left of the first line.
        timer : float
            Seconds of the trial so far.
        """
        top = self.h
        pygame.draw.rect(surf, BG, (0, top, self.w, PANEL_H))
        surf.blit(self._text(self.small, header, TEXT), (8, top + 5))
        legend = self._text(
            self.small, "white: you   gray: u*   green/red: sent (passed/blocked)", DIM
        )
        surf.blit(legend, (_LABEL_W + 10, top + 5))
        clock = self._text(self.small, f"t = {timer:5.1f} s", TEXT)
        surf.blit(clock, (self.w - clock.get_width() - 8, top + 5))
        x0 = _LABEL_W + (self.w - _LABEL_W) // 2
        half = (self.w - _LABEL_W) // 2 - 12
        pygame.draw.line(surf, DIM, (x0, top + 22), (x0, top + PANEL_H - 4))
        y = top + 24
        for i, name in enumerate(self.names):
            surf.blit(self._text(self.small, name, TEXT), (8, y + _ROW))
            ok = True if passed is None else bool(passed[i])
            self._bar(surf, x0, half, y, u_user[i], USER)
            self._bar(surf, x0, half, y + _ROW, None if u_opt is None else u_opt[i], OPTIMAL)
            self._bar(surf, x0, half, y + 2 * _ROW, u_applied[i], PASSED if ok else BLOCKED)
            y += 3 * _ROW + 10

    def outcome(self, surf, outcome, hint):
        """The trial's result in large letters over the scene, with a hint line under it."""
        text, colour = _MESSAGES.get(outcome, (outcome.upper(), DIM))
        big = self._text(self.big, text, colour)
        surf.blit(big, ((self.w - big.get_width()) // 2, self.h // 2 - big.get_height()))
        small = self._text(self.small, hint, TEXT)
        surf.blit(small, ((self.w - small.get_width()) // 2, self.h // 2 + 8))

    def screen(self, surf, title, lines):
        """A full-window text screen (pause between blocks, end of the session)."""
        surf.fill(BG)
        big = self._text(self.big, title, TEXT)
        surf.blit(big, ((self.w - big.get_width()) // 2, 60))
        y = 60 + big.get_height() + 30
        for line in lines:
            t = self._text(self.small, line, TEXT)
            surf.blit(t, ((self.w - t.get_width()) // 2, y))
            y += t.get_height() + 8
