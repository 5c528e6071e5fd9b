"""Where each part of the inputs panel goes: measured from the fonts, so that nothing overlaps.

The panel under the scene, from the top::

    title (paradigm, trial)                                        t =   12.3 s
    [] you  [] u*  sent: [] passed  [] replaced  [] blended ...       (wraps onto more lines)
    u_main   |=====|=====|   (you / u* / sent, from the centre)    passed
    u_rot    |=====|=====|                                          blocked

Every part is a rectangle computed from the text it holds (``Font.size``), the clock's for
the widest time it shows, the decision column's for the widest decision; the title's box is
what is left between the margin and the clock (a longer title is cut with "..." when drawn).
:func:`layout` returns them, :meth:`Layout.parts` lists them for the checks (pairwise
disjoint, inside the panel), and :class:`~mpc_koopman.app.overlay.Overlay` draws inside them
only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import pygame

from mpc_koopman.shared.gates import DECISIONS

__all__ = ["DECISIONS", "Layout", "layout", "CLOCK_WIDEST", "fit_text"]

# DECISIONS: what a gate may do with each input, the gates' own words
# (:data:`mpc_koopman.shared.gates.DECISIONS`); the legend lists them in that order.
#: The widest clock text the panel reserves room for (trials up to 9999.9 s).
CLOCK_WIDEST = "t = 0000.0 s"
#: px at scale 1: margin, gap between parts, bar height, bar pitch, legend swatch side.
MARGIN, GAP, BAR_H, BAR_PITCH, SWATCH = 8, 8, 7, 9, 10


@dataclass(frozen=True)
class Layout:
    """The panel's parts, ``pygame.Rect`` in window px.

    Attributes
    ----------
    panel : Rect
        The whole panel (under the scene, the window's width).
    title, clock : Rect
    legend : tuple of (Rect or None, Rect, str, str)
        Per legend item: swatch box (None for a plain word), text box, text, and its colour
        key (``"user"``, ``"optimal"``, a decision, or ``"dim"``).
    labels, bars, decisions : tuple of Rect, (nu,)
        Per input: its name, its three bars' box, the gate's decision.
    bar_h, pitch : int
        Height of one bar and the distance between the tops of two bars, px.
    """

    panel: pygame.Rect
    title: pygame.Rect
    clock: pygame.Rect
    legend: tuple
    labels: tuple
    bars: tuple
    decisions: tuple
    bar_h: int
    pitch: int

    def parts(self) -> dict[str, pygame.Rect]:
        """``{name: Rect}`` of every part drawn, for the no-overlap checks."""
        out = {"title": self.title, "clock": self.clock}
        for k, (swatch, text, word, _) in enumerate(self.legend):
            out[f"legend {k} {word}"] = text.union(swatch) if swatch else text
        for i, (a, b, c) in enumerate(zip(self.labels, self.bars, self.decisions, strict=True)):
            out[f"label {i}"], out[f"bars {i}"], out[f"decision {i}"] = a, b, c
        return out


def _px(value, scale):
    return max(1, round(value * scale))


def layout(font: pygame.font.Font, width: int, top: int, names: Sequence[str],
           scale: float = 1.0) -> Layout:
    """The panel's layout for ``names`` in a window ``width`` px wide, the panel at ``top``.

    Parameters
    ----------
    font : pygame.font.Font
        The panel's font (already at ``scale``).
    width, top : int
        Window width and the panel's first row, px.
    names : sequence of str
        One label per input dimension.
    scale : float
        Multiplies margins, gaps and bars (the font carries its own size).

    Returns
    -------
    Layout
    """
    m, g = _px(MARGIN, scale), _px(GAP, scale)
    line = max(font.get_linesize(), font.get_height())  # px a rendered text is tall
    y = top + m
    clock_w = font.size(CLOCK_WIDEST)[0]
    clock = pygame.Rect(width - m - clock_w, y, clock_w, line)
    title = pygame.Rect(m, y, max(0, clock.left - g - m), line)
    y += line + g // 2

    sw = _px(SWATCH, scale)
    items = [("user", "you"), ("optimal", "u*"), ("dim", "sent:")]
    items += [(d, d) for d in DECISIONS]
    legend, x = [], m
    for key, word in items:
        text_w = font.size(word)[0]
        item_w = text_w + (0 if key == "dim" else sw + g // 2)
        if x > m and x + item_w > width - m:  # wrap onto the next line
            x, y = m, y + line
        swatch = None
        if key != "dim":
            swatch = pygame.Rect(x, y + (line - sw) // 2, sw, sw)
            x += sw + g // 2
        legend.append((swatch, pygame.Rect(x, y, text_w, line), word, key))
        x += text_w + 2 * g
    y += line + g

    bar_h, pitch = _px(BAR_H, scale), _px(BAR_PITCH, scale)
    block = 2 * pitch + bar_h
    label_w = max((font.size(n)[0] for n in names), default=0)
    dec_w = max(font.size(d)[0] for d in DECISIONS)
    bars_x = m + label_w + g
    bars_w = max(2, width - m - dec_w - g - bars_x)
    labels, bars, decisions = [], [], []
    for name in names:
        h = max(block, line)
        mid = y + h // 2
        labels.append(pygame.Rect(m, mid - line // 2, font.size(name)[0], line))
        bars.append(pygame.Rect(bars_x, mid - block // 2, bars_w, block))
        decisions.append(pygame.Rect(width - m - dec_w, mid - line // 2, dec_w, line))
        y += h + g
    panel = pygame.Rect(0, top, width, y - g + m - top)
    return Layout(panel, title, clock, tuple(legend), tuple(labels), tuple(bars),
                  tuple(decisions), bar_h, pitch)


def fit_text(font: pygame.font.Font, text: str, width: int) -> str:
    """``text``, cut at the end with "..." so that it is at most ``width`` px wide in ``font``."""
    if font.size(text)[0] <= width:
        return text
    while text and font.size(text + "...")[0] > width:
        text = text[:-1]
    return text + "..." if text else ""
