"""The inputs panel's layout: no two parts overlap and nothing is drawn outside its part, at
every scale, for short and long titles, one to four inputs, and the longest clock."""

import itertools

import numpy as np
import pygame
import pytest

from mpc_koopman.app.hud import CLOCK_WIDEST, DECISIONS, fit_text
from mpc_koopman.app.overlay import BG, Overlay

SCALES = [1.0, 1.25, 1.5, 2.0, 3.0, 4.0]
NAMES = [("u_main", "u_rot"), ("u",), ("force", "u_long_input_name", "w", "steer")]
HEADERS = ["user control, trial 1", "Block 4/4, trial 10/10",
           "a title far longer than any the program writes, to see it cut " * 3]


def overlay(scale, names):
    pygame.font.init()
    return Overlay((round(600 * scale), round(400 * scale)), names, scale)


@pytest.mark.parametrize("names", NAMES, ids=len)
@pytest.mark.parametrize("scale", SCALES)
def test_parts_are_disjoint_and_inside_the_panel(scale, names):
    lay = overlay(scale, names).layout
    parts = lay.parts()
    assert len(parts) == 2 + len(lay.legend) + 3 * len(names)
    for (a, ra), (b, rb) in itertools.combinations(parts.items(), 2):
        assert not ra.colliderect(rb), f"{a} {ra} overlaps {b} {rb} at scale {scale}"
    for name, rect in parts.items():
        assert rect.width > 0 and rect.height > 0, name
        assert lay.panel.contains(rect), f"{name} {rect} leaves the panel {lay.panel}"
    bars = [r.width for r in lay.bars]
    assert min(bars) >= 0.5 * lay.panel.width  # the bars keep most of the width


@pytest.mark.parametrize("header", HEADERS, ids=["short", "block", "long"])
@pytest.mark.parametrize("scale", SCALES)
def test_nothing_is_drawn_outside_the_parts(scale, header):
    """Draw the panel with every bar at full length, every decision word and the widest
    clock: each pixel that is not the background lies inside a part."""
    ov = overlay(scale, NAMES[0])
    lay = ov.layout
    surf = pygame.Surface((lay.panel.width, lay.panel.bottom))
    for u, words in ((np.array([1.0, -1.0]), DECISIONS[:2]), (np.array([-1.0, 1.0]),
                                                              DECISIONS[1:])):
        surf.fill((0, 0, 0))
        ov.panel(surf, u_user=u, u_opt=-u, u_applied=u, decisions=words, header=header,
                 timer=9999.94)
        panel = pygame.surfarray.array3d(surf)[:, lay.panel.top:]
        inside = np.zeros(panel.shape[:2], bool)
        for rect in lay.parts().values():
            inside[rect.left:rect.right, rect.top - lay.panel.top:rect.bottom - lay.panel.top] = 1
        drawn = (panel != BG).any(axis=2)
        assert drawn[inside].any()
        stray = np.argwhere(drawn & ~inside)
        assert not len(stray), f"drawn outside every part at (x, y) {stray[:5].tolist()}"


@pytest.mark.parametrize("scale", SCALES)
def test_text_is_readable_and_the_clock_fits(scale):
    ov = overlay(scale, NAMES[0])
    assert ov.small.get_height() >= 16 * scale  # px: the panel's text, t and trial
    assert ov.big.get_height() >= 36 * scale  # px: the outcome
    lay = ov.layout
    assert ov.small.size(CLOCK_WIDEST)[0] <= lay.clock.width
    title = fit_text(ov.small, HEADERS[2], lay.title.width)
    assert title.endswith("...") and ov.small.size(title)[0] <= lay.title.width
    assert fit_text(ov.small, HEADERS[0], lay.title.width) == HEADERS[0]


@pytest.mark.parametrize("scale", SCALES)
def test_the_outcome_stays_over_the_scene(scale):
    """The result box (large outcome, hint under it) lies inside the scene, above the panel."""
    ov = overlay(scale, NAMES[0])
    surf = pygame.Surface((ov.w, ov.h + ov.height))
    surf.fill((0, 0, 0))
    ov.outcome(surf, "out_of_bounds", "R: fly again   Esc: quit")
    drawn = (pygame.surfarray.array3d(surf) != 0).any(axis=2)
    cols, rows = np.nonzero(drawn)
    assert rows.max() < ov.h and cols.min() > 0 and cols.max() < ov.w - 1
