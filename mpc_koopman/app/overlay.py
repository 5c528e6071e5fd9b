"""What the participant sees besides the scene: the inputs per axis, the paradigm, the trial
timer, the trial's outcome, and the pause screens between blocks.

Inputs display, one group of three bars per input dimension, each drawn from the centre
(0) towards -1 (left) or +1 (right): the user's input (white), the optimal input u* (gray;
absent without shared control), and the input sent, coloured by the gate's decision, which is
also written at the row's end: green "passed" (the user's value went through), amber
"replaced" (u* went instead), blue "blended" (a mix of the two), violet "limited" (moved to
the edge of a box about u*), red "blocked" (set to 0), cyan "filtered" (a safety filter's
safe input), pink "changed" (anything else a user's gate did). The decision is the gate's own
(:attr:`SharedController.decision <mpc_koopman.shared.controller.SharedController.decision>`);
the panel only shows it. Where each part goes is :func:`mpc_koopman.app.hud.layout`'s; everything
scales with ``scale``. The parts that do not change in a run (background, legend, labels,
tracks) are drawn once into a cached surface that each frame blits.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pygame

from mpc_koopman.app.hud import fit_text, layout

__all__ = ["Overlay", "USER", "OPTIMAL", "PASSED", "REPLACED", "BLENDED", "LIMITED", "BLOCKED",
           "FILTERED", "CHANGED", "DECISION_COLOURS", "BG"]

BG = (24, 24, 28)
TEXT = (235, 235, 235)
DIM = (150, 150, 160)
USER = (235, 235, 235)
OPTIMAL = (140, 140, 140)
PASSED = (40, 200, 60)
REPLACED = (240, 170, 30)
BLENDED = (70, 140, 240)
LIMITED = (170, 100, 230)
BLOCKED = (220, 45, 45)
FILTERED = (40, 200, 210)
CHANGED = (240, 110, 180)
TRACK = (60, 60, 70)
#: The colour of each gate decision (:data:`~mpc_koopman.app.hud.DECISIONS`).
DECISION_COLOURS = {"passed": PASSED, "replaced": REPLACED, "blended": BLENDED,
                    "limited": LIMITED, "blocked": BLOCKED, "filtered": FILTERED,
                    "changed": CHANGED}
COLOURS = {"user": USER, "optimal": OPTIMAL, "dim": DIM, **DECISION_COLOURS}
#: Font sizes at scale 1, px (pygame's default font).
SMALL, BIG = 24, 56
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
    scale : float
        Size of text, bars and margins over the default (> 0).

    Attributes
    ----------
    height : int
        The panel's height, px (the window is the scene's height plus this).
    layout : Layout
    """

    def __init__(self, scene_size: tuple[int, int], input_names: Sequence[str],
                 scale: float = 1.0) -> None:
        pygame.font.init()
        self.w, self.h = scene_size
        self.names = list(input_names)
        self.small = pygame.font.Font(None, round(SMALL * scale))
        self.big = pygame.font.Font(None, round(BIG * scale))
        self.layout = layout(self.small, self.w, self.h, self.names, scale)
        self.height = self.layout.panel.height
        self._cache: dict[tuple[int, str, tuple[int, int, int]], pygame.Surface] = {}
        self._background = None

    def _text(self, font, text, colour):
        key = (id(font), text, colour)
        surf = self._cache.get(key)
        if surf is None:
            if len(self._cache) > 512:  # the timer makes new strings every frame
                self._cache.clear()
            surf = self._cache[key] = font.render(text, True, colour)
        return surf

    def _panel_background(self):
        """The panel's fixed parts (background, legend, labels, tracks, centre lines)."""
        if self._background is not None:
            return self._background
        lay = self.layout
        surf = pygame.Surface(lay.panel.size)
        surf.fill(BG)
        dy = -lay.panel.top
        for swatch, text, word, key in lay.legend:
            if swatch is not None:
                pygame.draw.rect(surf, COLOURS[key], swatch.move(0, dy))
            surf.blit(self._text(self.small, word, DIM if key in ("dim", "user", "optimal")
                                 else COLOURS[key]), text.move(0, dy))
        for name, label, box in zip(self.names, lay.labels, lay.bars, strict=True):
            surf.blit(self._text(self.small, name, TEXT), label.move(0, dy))
            box = box.move(0, dy)
            for k in range(3):
                pygame.draw.rect(surf, TRACK, (box.left, box.top + k * lay.pitch, box.width,
                                               lay.bar_h))
            pygame.draw.line(surf, DIM, (box.centerx, box.top), (box.centerx, box.bottom - 1))
        self._background = surf
        return surf

    def _bar(self, surf, box, k, value, colour):
        """Bar ``k`` (0, 1, 2) of ``box``: ``value`` in [-1, 1] drawn from the centre."""
        v = max(-1.0, min(1.0, float(value)))
        half = box.width // 2
        length = round(abs(v) * half)
        left = box.centerx - length if v < 0 else box.centerx
        top = box.top + k * self.layout.pitch
        pygame.draw.rect(surf, colour, (left, top, max(length, 1), self.layout.bar_h))

    def panel(self, surf: pygame.Surface, *, u_user: Any, u_opt: Any, u_applied: Any,
              decisions: Sequence[str] | None, header: str, timer: float) -> None:
        """Draw the inputs panel under the scene.

        Parameters
        ----------
        surf : pygame.Surface
            The window, the scene at its top.
        u_user, u_applied : array_like, (nu,)
        u_opt : array_like (nu,) or None
            None without shared control (no gray bar).
        decisions : sequence of str (nu,) or None
            Per input, the gate's decision (one of
            :data:`~mpc_koopman.app.hud.DECISIONS`, as
            :attr:`SharedController.decision
            <mpc_koopman.shared.controller.SharedController.decision>` gives it); None
            without one (the sent bar in the "passed" colour, no word).
        header : str
            Paradigm and trial, the panel's title (cut with "..." if it does not fit).
        timer : float
            Seconds of the trial so far.
        """
        lay = self.layout
        surf.blit(self._panel_background(), lay.panel.topleft)
        title = fit_text(self.small, header, lay.title.width)
        surf.blit(self._text(self.small, title, TEXT), lay.title.topleft)
        clock = self._text(self.small, f"t = {timer:.1f} s", TEXT)
        w = min(clock.get_width(), lay.clock.width)  # wider than CLOCK_WIDEST: cut at the left
        surf.blit(clock, (lay.clock.right - w, lay.clock.top),
                  (clock.get_width() - w, 0, w, clock.get_height()))
        for i, box in enumerate(lay.bars):
            self._bar(surf, box, 0, u_user[i], USER)
            if u_opt is not None:
                self._bar(surf, box, 1, u_opt[i], OPTIMAL)
            decision = "passed" if decisions is None else decisions[i]
            self._bar(surf, box, 2, u_applied[i], COLOURS[decision])
            if decisions is not None:
                word = self._text(self.small, decision, COLOURS[decision])
                surf.blit(word, lay.decisions[i].topleft)

    def outcome(self, surf: pygame.Surface, outcome: str, hint: str) -> None:
        """The trial's result in large letters over the scene, with a hint line under it, on a
        box of the panel's colour (readable over any scene)."""
        text, colour = _MESSAGES.get(outcome, (outcome.upper(), DIM))
        big = self._text(self.big, text, colour)
        small = self._text(self.small, hint, TEXT)
        at_big = big.get_rect(midbottom=(self.w // 2, self.h // 2))
        at_small = small.get_rect(midtop=(self.w // 2, self.h // 2 + small.get_height() // 2))
        pad = small.get_height() // 2
        box = at_big.union(at_small).inflate(4 * pad, 2 * pad)
        pygame.draw.rect(surf, BG, box)
        pygame.draw.rect(surf, DIM, box, max(1, pad // 4))
        surf.blit(big, at_big)
        surf.blit(small, at_small)

    def screen(self, surf: pygame.Surface, title: str, lines: Sequence[str]) -> None:
        """A full-window text screen (pause between blocks, end of the session)."""
        surf.fill(BG)
        top = self.h // 6
        big = self._text(self.big, title, TEXT)
        surf.blit(big, ((self.w - big.get_width()) // 2, top))
        y = top + big.get_height() + self.big.get_height() // 2
        for line in lines:
            t = self._text(self.small, line, TEXT)
            surf.blit(t, ((self.w - t.get_width()) // 2, y))
            y += t.get_height() + self.small.get_height() // 3
